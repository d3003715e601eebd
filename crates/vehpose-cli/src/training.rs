//! `vehpose train`, `eval`, `grid`, `ablate` and `predict`: thin commands over
//! `vehpose_model::{run, eval}` — argument parsing, progress display, reports on disk.

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vehpose_data::metrics::MetricReport;
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::Split;
use vehpose_data::staging::write_file_atomic;
use vehpose_model::reliance::{RelianceReport, evaluate_reliance};
use vehpose_model::run::{
    BatchProgress, EpochRecord, Preset, RunSpec, RunState, SessionOptions, SpecOverrides,
    TrainObserver, create_run, load_run_model, read_metrics, train_run,
};
use vehpose_model::scene_forecast::{Pick, WindowSource, forecast_scenes, scene_windows};
use vehpose_model::{Evaluation, Variant, evaluate};

use vehpose_model::{inference_device as eval_device, training_device as train_device};

pub fn parse_condition(s: &str) -> Result<Condition> {
    Condition::parse(s).with_context(|| format!("--condition takes N_p,K (e.g. 2,3), got {s:?}"))
}

pub fn parse_variant(s: &str) -> Result<Variant> {
    Variant::from_name(s).with_context(|| {
        format!(
            "unknown variant {s:?}: use one of {}",
            Variant::ALL.map(Variant::name).join(", ")
        )
    })
}

pub fn parse_preset(s: &str) -> Result<Preset> {
    match s {
        "paper" => Ok(Preset::Paper),
        "small" => Ok(Preset::Small),
        "tiny" => Ok(Preset::Tiny),
        _ => bail!("unknown preset {s:?}: use paper, small or tiny"),
    }
}

fn parse_groups(g: usize) -> Result<vehpose_data::CornerGrouping> {
    vehpose_data::CornerGrouping::from_count(g)
        .with_context(|| format!("--groups must be 1, 2, 4, 6, 8 or 12, got {g}"))
}

/// What every training command shares: the configuration and its overrides.
#[derive(Args, Debug, Clone, Default)]
pub struct RunConfigArgs {
    /// A TOML configuration: `preset = "paper"|"small"|"tiny"`, a `[model]` and a `[train]`
    /// table with any field to change (see the README).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Network preset (overrides the file's): paper, small or tiny.
    #[arg(long)]
    pub preset: Option<String>,
    /// Epochs (overrides the file's).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed of the run (overrides the file's).
    #[arg(long)]
    pub seed: Option<u64>,
}

impl RunConfigArgs {
    pub fn overrides(&self, groups: Option<usize>) -> Result<SpecOverrides> {
        Ok(SpecOverrides {
            preset: self.preset.as_deref().map(parse_preset).transpose()?,
            epochs: self.epochs,
            seed: self.seed,
            grouping: groups.map(parse_groups).transpose()?,
        })
    }
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Sample folder written by `vehpose segment` (not needed with --resume).
    #[arg(long, required_unless_present = "resume")]
    pub samples: Option<PathBuf>,
    /// Condition N_p,K, e.g. 2,3.
    #[arg(long, required_unless_present = "resume")]
    pub condition: Option<String>,
    /// Variant: tbiformer, vehicle-center, no-trpe or full.
    #[arg(long, default_value = "full")]
    pub variant: String,
    /// Vehicle corner groups B_V: 1, 2, 4, 6, 8 or 12 (default 12).
    #[arg(long)]
    pub groups: Option<usize>,
    #[command(flatten)]
    pub cfg: RunConfigArgs,
    /// Run folder (configuration, checkpoints, metrics log, loss curve).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its last checkpoint (--epochs may extend it).
    #[arg(long)]
    pub resume: bool,
    /// Replace an existing run folder.
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Stop after this many epochs of this invocation (resume later with --resume).
    #[arg(long)]
    pub stop_after: Option<usize>,
}

/// Progress bar per epoch (epoch, batch, loss, samples/s, ETA), one summary line per epoch,
/// and the loss curve redrawn after each epoch.
pub struct Progress {
    run: PathBuf,
    label: String,
    bar: Option<ProgressBar>,
    quiet: bool,
}

impl Progress {
    pub fn new(run: &Path, label: &str, quiet: bool) -> Self {
        Self {
            run: run.to_path_buf(),
            label: label.to_string(),
            bar: None,
            quiet,
        }
    }
}

impl TrainObserver for Progress {
    fn started(&mut self, spec: &RunSpec, state: &RunState, train: usize, val: usize) {
        if self.quiet {
            return;
        }
        let params = vehpose_model::parameter_count(&spec.model);
        println!(
            "training {} ({} parameters) on {} {}: {train} training and {val} validation samples, \
             batch {}, lr {:e}, {} epochs{}",
            spec.model.variant.name(),
            params,
            spec.samples.display(),
            spec.condition,
            spec.train.batch_size,
            spec.train.learning_rate,
            spec.train.epochs,
            if state.epoch > 0 {
                format!(", resuming after epoch {}", state.epoch)
            } else {
                String::new()
            }
        );
    }

    fn epoch_started(&mut self, epoch: usize, epochs: usize, batches: usize) {
        if self.quiet {
            return;
        }
        let bar = ProgressBar::new(batches as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:28}] {pos}/{len} batches · {msg} · ETA {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(format!("{} epoch {epoch}/{epochs}", self.label));
        self.bar = Some(bar);
    }

    fn batch_done(&mut self, p: &BatchProgress) {
        if let Some(bar) = &self.bar {
            bar.set_position(p.batch as u64);
            bar.set_message(format!(
                "loss {:.1} mm · {:.1} samples/s",
                p.loss * 1000.0,
                p.samples_per_second
            ));
        }
    }

    fn validating(&mut self, _epoch: usize) {
        if let Some(bar) = &self.bar {
            bar.set_message("validating");
        }
    }

    fn epoch_done(&mut self, r: &EpochRecord, history: &[EpochRecord]) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        if !self.quiet {
            println!(
                "{} epoch {}: train loss {:.2} mm, validation loss {:.2} mm, validation JPE {:.1} mm{} · {:.1} s, {:.1} samples/s",
                self.label,
                r.epoch,
                r.train_loss * 1000.0,
                r.validation_loss * 1000.0,
                r.validation_jpe,
                if r.best { " (best)" } else { "" },
                r.seconds,
                r.samples_per_second
            );
        }
        if let Err(e) = draw_loss_curve(&self.run, &self.label, history) {
            tracing::warn!("loss curve not drawn: {e:#}");
        }
    }
}

/// The learning curves of a run's history.
pub fn loss_curve(label: &str, history: &[EpochRecord]) -> vehpose_viz::LossCurve {
    let pts = |f: &dyn Fn(&EpochRecord) -> f64| -> Vec<(f64, f64)> {
        history.iter().map(|r| (r.epoch as f64, f(r))).collect()
    };
    vehpose_viz::LossCurve {
        label: label.to_string(),
        train_loss: pts(&|r| r.train_loss * 1000.0),
        validation_loss: pts(&|r| r.validation_loss * 1000.0),
        validation_jpe: pts(&|r| r.validation_jpe),
    }
}

fn draw_loss_curve(run: &Path, label: &str, history: &[EpochRecord]) -> Result<()> {
    vehpose_viz::loss_curves(
        &[loss_curve(label, history)],
        &format!("{label}: training of {}", run.display()),
        &run.join("loss.png"),
    )?;
    Ok(())
}

/// `vehpose train`.
pub fn train(a: &TrainArgs) -> Result<()> {
    let run = &a.out;
    if a.resume {
        if !run.join(vehpose_model::run::RUN_FILE).is_file() {
            bail!(
                "{}: no run to resume (no {}); start it without --resume",
                run.display(),
                vehpose_model::run::RUN_FILE
            );
        }
        if let Some(e) = a.cfg.epochs {
            let mut spec = RunSpec::load(run)?;
            if spec.train.epochs != e {
                spec.train.epochs = e;
                write_file_atomic(
                    &run.join(vehpose_model::run::RUN_FILE),
                    spec.to_toml()?.as_bytes(),
                )?;
            }
        }
    } else {
        let samples = a.samples.as_ref().expect("required by clap");
        let condition = parse_condition(a.condition.as_deref().expect("required by clap"))?;
        let variant = parse_variant(&a.variant)?;
        let spec = RunSpec::resolve(
            samples,
            condition,
            variant,
            a.cfg.config.as_deref(),
            &a.cfg.overrides(a.groups)?,
        )?;
        // An earlier run at `run` is replaced only by a new one whose session ended
        // without error: the new run trains in a staging folder beside it, published at
        // the end (a failed `--overwrite` left only the new run.toml, the old run gone).
        let replacing = a.overwrite && std::fs::read_dir(run).is_ok_and(|mut d| d.next().is_some());
        if replacing {
            let staged =
                vehpose_data::staging::StagedDir::create(run, true, &vehpose_model::run::RUN)?;
            create_run(staged.path(), &spec, false)?;
            let outcome = train_session(a, staged.path()).with_context(|| {
                format!(
                    "the new run failed; the earlier run at {} is unchanged",
                    run.display()
                )
            })?;
            staged.publish()?;
            return report_session(&outcome, run);
        }
        create_run(run, &spec, a.overwrite)?;
        // A new run that fails before its first checkpoint leaves nothing behind, so the
        // same command can be run again (a later failure keeps the run for --resume).
        return match train_session(a, run) {
            Ok(outcome) => report_session(&outcome, run),
            Err(e) if !run.join(vehpose_model::run::CHECKPOINT_DIR).exists() => {
                let _ = std::fs::remove_dir_all(run);
                Err(e.context(format!(
                    "no epoch finished, so {} was not kept: fix the cause and run the same \
                     command again",
                    run.display()
                )))
            }
            Err(e) => Err(e),
        };
    }
    let outcome = train_session(a, run)?;
    report_session(&outcome, run)
}

/// Trains the run at `run` for one session (until finished, or `--stop-after`).
fn train_session(a: &TrainArgs, run: &Path) -> Result<(vehpose_model::run::TrainOutcome, f64)> {
    let spec = RunSpec::load(run)?;
    let label = spec.model.variant.name().to_string();
    let t0 = Instant::now();
    let outcome = train_run(
        run,
        &train_device(),
        &SessionOptions {
            stop_after: a.stop_after,
        },
        &mut Progress::new(run, &label, false),
    )?;
    Ok((outcome, t0.elapsed().as_secs_f64()))
}

/// Prints how a training session of `seconds` ended.
fn report_session(
    (outcome, seconds): &(vehpose_model::run::TrainOutcome, f64),
    run: &Path,
) -> Result<()> {
    let s = &outcome.state;
    println!(
        "{} after epoch {} in {:.1} s; best epoch {} (validation JPE {:.1} mm) in {}",
        if outcome.finished {
            if s.stopped_early {
                "stopped early"
            } else {
                "finished"
            }
        } else {
            "paused"
        },
        s.epoch,
        seconds,
        s.best_epoch.map_or("-".into(), |e| e.to_string()),
        s.best_validation_jpe.unwrap_or(f64::NAN),
        run.join(vehpose_model::run::BEST_DIR).display()
    );
    Ok(())
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Run folder written by `vehpose train`.
    #[arg(long)]
    pub run: PathBuf,
    /// Split to evaluate: test, validation or train.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Evaluate the last checkpoint instead of the best one on validation.
    #[arg(long)]
    pub last: bool,
    /// Horizon frames (1-based) instead of the protocol's, e.g. 5,10,15,20,25.
    #[arg(long, value_delimiter = ',')]
    pub horizons: Option<Vec<usize>>,
    /// Batch size.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// Skip the vehicle-reliance counterfactuals (three more forward passes).
    #[arg(long)]
    pub no_reliance: bool,
}

/// The report of `vehpose eval`, written as `RUN/eval-{split}.json`.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct EvalFile {
    pub run: PathBuf,
    pub variant: String,
    pub condition: Condition,
    pub split: Split,
    pub protocol: String,
    pub checkpoint: String,
    pub evaluation: Evaluation,
    /// Vehicle reliance: metrics per subset and under counterfactual vehicles.
    #[serde(default)]
    pub reliance: Option<RelianceReport>,
}

impl EvalFile {
    /// Rows for the Markdown table: the model and the two baselines.
    pub fn rows(&self) -> Vec<(&str, &MetricReport)> {
        vec![
            (self.variant.as_str(), &self.evaluation.model),
            ("zero velocity", &self.evaluation.zero_velocity),
            ("constant velocity", &self.evaluation.constant_velocity),
        ]
    }

    pub fn markdown(&self) -> String {
        let mut out = self.metrics_markdown();
        if let Some(r) = &self.reliance {
            out.push('\n');
            out.push_str(&r.markdown(&format!(
                "Vehicle reliance of {} ({} split): JPE in mm per subset, and under changed vehicles",
                self.variant, self.split
            )));
        }
        out
    }

    /// The metrics table alone.
    pub fn metrics_markdown(&self) -> String {
        vehpose_model::eval::evaluation_markdown(
            &format!(
                "{} on {} {} ({} samples, {} protocol, {} checkpoint), errors in mm",
                self.variant,
                self.condition,
                self.split,
                self.evaluation.samples,
                self.protocol,
                self.checkpoint
            ),
            &self.rows(),
        )
    }
}

/// Evaluates a run (with the vehicle-reliance counterfactuals when `reliance`) and writes
/// `eval-{split}.json` and `.md` into it.
pub fn eval_run(
    run: &Path,
    split: Split,
    last: bool,
    horizons: Option<&[usize]>,
    batch_size: usize,
    reliance: bool,
) -> Result<EvalFile> {
    let spec = RunSpec::load(run)?;
    let device = eval_device();
    let model = load_run_model(run, last, &device)?;
    let set = SampleSet::open(&spec.samples, spec.condition, split)?;
    if set.is_empty() {
        bail!(
            "{}: no {split} samples of {} to evaluate",
            set.dir().display(),
            spec.condition
        );
    }
    let idx: Vec<usize> = (0..set.len()).collect();
    let horizons = horizons.unwrap_or(&spec.protocol.horizons);
    let evaluation = evaluate(&model, &set, &idx, horizons, batch_size, &device)?;
    let reliance = if reliance {
        Some(evaluate_reliance(&model, &set, &idx, horizons, batch_size, &device)?.report())
    } else {
        None
    };
    let file = EvalFile {
        run: run.to_path_buf(),
        variant: spec.model.variant.name().to_string(),
        condition: spec.condition,
        split,
        protocol: spec.protocol.name.clone(),
        checkpoint: if last { "last" } else { "best" }.into(),
        evaluation,
        reliance,
    };
    let stem = format!("eval-{split}");
    write_file_atomic(
        &run.join(format!("{stem}.json")),
        serde_json::to_string_pretty(&file)?.as_bytes(),
    )?;
    write_file_atomic(&run.join(format!("{stem}.md")), file.markdown().as_bytes())?;
    Ok(file)
}

/// `vehpose eval`.
pub fn eval(a: &EvalArgs) -> Result<()> {
    let split = Split::parse(&a.split)
        .with_context(|| format!("unknown split {:?}: use test, validation or train", a.split))?;
    let t0 = Instant::now();
    let file = eval_run(
        &a.run,
        split,
        a.last,
        a.horizons.as_deref(),
        a.batch_size,
        !a.no_reliance,
    )?;
    println!("{}", file.markdown());
    println!(
        "evaluated {} samples in {:.1} s; wrote {}",
        file.evaluation.samples,
        t0.elapsed().as_secs_f64(),
        a.run.join(format!("eval-{split}.json")).display()
    );
    Ok(())
}

/// The metrics history of a run (for reports).
pub fn history(run: &Path) -> Result<Vec<EpochRecord>> {
    Ok(read_metrics(run)?)
}

/// One run of a table: trained (or resumed) if it has no evaluation yet, then evaluated.
/// Finished runs are kept as they are, so a table command can be stopped and run again.
#[allow(clippy::too_many_arguments)]
fn ensure_cell(
    run: &Path,
    samples: &Path,
    condition: Condition,
    variant: Variant,
    groups: Option<usize>,
    cfg: &RunConfigArgs,
    horizons: Option<&[usize]>,
    tag: &str,
) -> Result<Option<EvalFile>> {
    let eval_path = run.join(format!("eval-test{tag}.json"));
    if eval_path.is_file() {
        let text = std::fs::read_to_string(&eval_path)
            .with_context(|| format!("reading {}", eval_path.display()))?;
        let file: EvalFile = serde_json::from_str(&text)
            .with_context(|| format!("{}: not an evaluation report", eval_path.display()))?;
        println!("{}: finished earlier, kept", run.display());
        return Ok(Some(file));
    }
    let test = SampleSet::open(samples, condition, Split::Test)?;
    let train = SampleSet::open(samples, condition, Split::Train)?;
    if test.is_empty() || train.is_empty() {
        println!(
            "{}: skipped, {condition} has {} training and {} test samples",
            run.display(),
            train.len(),
            test.len()
        );
        return Ok(None);
    }
    if !run.join(vehpose_model::run::RUN_FILE).is_file() {
        let spec = RunSpec::resolve(
            samples,
            condition,
            variant,
            cfg.config.as_deref(),
            &cfg.overrides(groups)?,
        )?;
        create_run(run, &spec, false)?;
    }
    let label = format!("{} {}", condition.dir_name(), run_label(variant, groups));
    train_run(
        run,
        &train_device(),
        &SessionOptions::default(),
        &mut Progress::new(run, &label, false),
    )?;
    let file = eval_run_tagged(run, Split::Test, false, horizons, 64, tag)?;
    Ok(Some(file))
}

fn run_label(variant: Variant, groups: Option<usize>) -> String {
    match groups {
        Some(g) => format!("{} ({g} groups)", variant.name()),
        None => variant.name().to_string(),
    }
}

/// [`eval_run`] writing `eval-{split}{tag}.json`.
fn eval_run_tagged(
    run: &Path,
    split: Split,
    last: bool,
    horizons: Option<&[usize]>,
    batch_size: usize,
    tag: &str,
) -> Result<EvalFile> {
    let file = eval_run(run, split, last, horizons, batch_size, true)?;
    if !tag.is_empty() {
        for ext in ["json", "md"] {
            let from = run.join(format!("eval-{split}.{ext}"));
            let to = run.join(format!("eval-{split}{tag}.{ext}"));
            std::fs::rename(&from, &to)
                .with_context(|| format!("renaming {} to {}", from.display(), to.display()))?;
        }
    }
    Ok(file)
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Sample folder written by `vehpose segment`.
    #[arg(long)]
    pub samples: PathBuf,
    /// The condition N_p,K.
    #[arg(long, default_value = "1,2")]
    pub condition: String,
    /// A configuration to train, `LABEL=VARIANT[:CONFIG.toml]` (repeat; the first is the
    /// baseline of the paired comparisons), e.g. `--arm tbiformer=tbiformer:demo.toml
    /// --arm full=full:demo.toml`.
    #[arg(long = "arm", required = true)]
    pub arms: Vec<String>,
    /// Training seeds: every arm is trained once per seed.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 3])]
    pub seeds: Vec<u64>,
    /// Output folder: `runs/LABEL/seed-S/`, `compare.md`, `compare.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// Network preset for every arm (overrides the files').
    #[arg(long)]
    pub preset: Option<String>,
    /// Epochs for every arm (overrides the files').
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Evaluation batch size.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
}

/// `vehpose compare`.
pub fn compare(a: &CompareArgs) -> Result<()> {
    let arms = a
        .arms
        .iter()
        .map(|s| vehpose_model::compare::Arm::parse(s).map_err(anyhow::Error::msg))
        .collect::<Result<Vec<_>>>()?;
    let spec = vehpose_model::compare::CompareSpec {
        samples: a.samples.clone(),
        condition: parse_condition(&a.condition)?,
        seeds: a.seeds.clone(),
        arms,
        overrides: SpecOverrides {
            preset: a.preset.as_deref().map(parse_preset).transpose()?,
            epochs: a.epochs,
            ..SpecOverrides::default()
        },
        batch_size: a.batch_size,
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let report = vehpose_model::compare::compare(
        &spec,
        &a.out,
        &train_device(),
        &mut |label, seed, run| {
            Box::new(Progress::new(run, &format!("{label} seed {seed}"), false))
        },
    )?;
    println!("{}", report.markdown());
    println!("wrote {}", a.out.join("compare.md").display());
    Ok(())
}

#[derive(Args, Debug)]
pub struct GridArgs {
    /// Sample folder written by `vehpose segment`.
    #[arg(long)]
    pub samples: PathBuf,
    /// Output folder: one run per cell and variant, table2.md / .json / .csv.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub cfg: RunConfigArgs,
    /// Pedestrian counts N_p (the paper: 1,2,3).
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 3])]
    pub np: Vec<usize>,
    /// Vehicle counts K (the paper: 1,2,3,4).
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 3, 4])]
    pub k: Vec<usize>,
}

/// One cell of Table 2: both models on one condition.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct GridCell {
    pub condition: Condition,
    pub samples: usize,
    pub tbiformer: MetricReport,
    pub ours: MetricReport,
    pub zero_velocity: MetricReport,
    pub constant_velocity: MetricReport,
}

/// `vehpose grid`: the paper's Table 2.
pub fn grid(a: &GridArgs) -> Result<()> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut cells = Vec::new();
    for &np in &a.np {
        for &k in &a.k {
            let condition = Condition { np, k };
            let base = a.out.join(condition.dir_name());
            let tbi = ensure_cell(
                &base.join("tbiformer"),
                &a.samples,
                condition,
                Variant::Tbiformer,
                None,
                &a.cfg,
                None,
                "",
            )?;
            let ours = ensure_cell(
                &base.join("full"),
                &a.samples,
                condition,
                Variant::Full,
                None,
                &a.cfg,
                None,
                "",
            )?;
            if let (Some(t), Some(o)) = (tbi, ours) {
                cells.push(GridCell {
                    condition,
                    samples: o.evaluation.samples,
                    tbiformer: t.evaluation.model,
                    ours: o.evaluation.model,
                    zero_velocity: o.evaluation.zero_velocity,
                    constant_velocity: o.evaluation.constant_velocity,
                });
            }
        }
    }
    if cells.is_empty() {
        bail!("no condition of the grid has training and test samples");
    }
    let md = table2_markdown(&cells);
    println!("{md}");
    write_file_atomic(&a.out.join("table2.md"), md.as_bytes())?;
    write_file_atomic(
        &a.out.join("table2.json"),
        serde_json::to_string_pretty(&cells)?.as_bytes(),
    )?;
    write_file_atomic(&a.out.join("table2.csv"), table2_csv(&cells).as_bytes())?;
    println!("wrote {}/table2.md, .json and .csv", a.out.display());
    Ok(())
}

const METRICS: [&str; 3] = ["MPJPE", "APE", "FDE"];

fn metric(r: &MetricReport, h: usize, m: usize) -> f64 {
    let x = &r.horizons[h];
    [x.jpe, x.ape, x.fde][m]
}

/// Table 2 in the paper's layout: a row per (K, metric), for each N_p the TBIFormer
/// (pedestrians only) and our columns at each horizon, the better value in bold; then the
/// relative change of ours against TBIFormer per cell (negative is better).
pub fn table2_markdown(cells: &[GridCell]) -> String {
    let mut nps: Vec<usize> = cells.iter().map(|c| c.condition.np).collect();
    nps.sort_unstable();
    nps.dedup();
    let mut ks: Vec<usize> = cells.iter().map(|c| c.condition.k).collect();
    ks.sort_unstable();
    ks.dedup();
    let horizons: Vec<String> = cells[0]
        .ours
        .horizons
        .iter()
        .map(|h| format!("{:.1}s", h.seconds))
        .collect();
    let find = |np: usize, k: usize| cells.iter().find(|c| c.condition == Condition { np, k });
    let mut head = vec!["K".to_string(), "metric".to_string()];
    for &np in &nps {
        for who in ["TBIFormer", "ours"] {
            for h in &horizons {
                head.push(format!("{np}P {who} {h}"));
            }
        }
    }
    let mut out = String::from(
        "### Table 2: errors (mm) at the horizons, TBIFormer (pedestrians only) vs ours\n\n",
    );
    out.push_str(&format!(
        "| {} |\n|{}\n",
        head.join(" | "),
        " --- |".repeat(head.len())
    ));
    let mut rel =
        String::from("\n### Relative change of ours against TBIFormer (%, negative is better)\n\n");
    let mut rel_head = vec!["K".to_string(), "metric".to_string()];
    for &np in &nps {
        for h in &horizons {
            rel_head.push(format!("{np}P {h}"));
        }
    }
    rel.push_str(&format!(
        "| {} |\n|{}\n",
        rel_head.join(" | "),
        " --- |".repeat(rel_head.len())
    ));
    for &k in &ks {
        for (m, name) in METRICS.iter().enumerate() {
            out.push_str(&format!("| {k} | {name} |"));
            rel.push_str(&format!("| {k} | {name} |"));
            for &np in &nps {
                match find(np, k) {
                    Some(c) => {
                        let n = c.ours.horizons.len();
                        let (t, o): (Vec<f64>, Vec<f64>) = (0..n)
                            .map(|h| (metric(&c.tbiformer, h, m), metric(&c.ours, h, m)))
                            .unzip();
                        for (i, v) in t.iter().enumerate() {
                            out.push_str(&bold_if(*v, v <= &o[i]));
                        }
                        for (i, v) in o.iter().enumerate() {
                            out.push_str(&bold_if(*v, v <= &t[i]));
                        }
                        for i in 0..n {
                            rel.push_str(&format!(" {:+.1} |", 100.0 * (o[i] - t[i]) / t[i]));
                        }
                    }
                    None => {
                        out.push_str(&" – |".repeat(2 * horizons.len()));
                        rel.push_str(&" – |".repeat(horizons.len()));
                    }
                }
            }
            out.push('\n');
            rel.push('\n');
        }
    }
    out + &rel
}

fn bold_if(v: f64, bold: bool) -> String {
    if bold {
        format!(" **{v:.0}** |")
    } else {
        format!(" {v:.0} |")
    }
}

fn table2_csv(cells: &[GridCell]) -> String {
    let mut s = String::from("np,k,method,horizon_s,jpe_mm,ape_mm,fde_mm\n");
    for c in cells {
        for (name, r) in [
            ("tbiformer", &c.tbiformer),
            ("ours", &c.ours),
            ("zero_velocity", &c.zero_velocity),
            ("constant_velocity", &c.constant_velocity),
        ] {
            for h in &r.horizons {
                s.push_str(&format!(
                    "{},{},{name},{},{:.3},{:.3},{:.3}\n",
                    c.condition.np, c.condition.k, h.seconds, h.jpe, h.ape, h.fde
                ));
            }
        }
    }
    s
}

#[derive(Args, Debug)]
pub struct AblateArgs {
    /// Sample folder written by `vehpose segment`.
    #[arg(long)]
    pub samples: PathBuf,
    /// Condition N_p,K (the paper: 2,3).
    #[arg(long, default_value = "2,3")]
    pub condition: String,
    /// Output folder: one run per row, table3.md / .json.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub cfg: RunConfigArgs,
    /// Corner groupings of the full model's rows.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 4, 6, 8, 12])]
    pub groups: Vec<usize>,
}

/// One row of Table 3.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct AblationRow {
    pub method: String,
    pub run: PathBuf,
    /// Means over the horizons every 0.2 s up to 1.0 s, mm.
    pub jpe: f64,
    pub ape: f64,
    pub fde: f64,
}

/// `vehpose ablate`: the paper's Table 3.
pub fn ablate(a: &AblateArgs) -> Result<()> {
    let condition = parse_condition(&a.condition)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let train = SampleSet::open(&a.samples, condition, Split::Train)?;
    let p = &train.index().protocol;
    let horizons = vehpose_model::eval::every_fifth_of_a_second(p.fps, p.t_out);
    let mut plan: Vec<(String, String, Variant, Option<usize>)> = vec![
        (
            "TBIFormer".into(),
            "tbiformer".into(),
            Variant::Tbiformer,
            None,
        ),
        (
            "+ vehicle center".into(),
            "vehicle-center".into(),
            Variant::VehicleCenter,
            None,
        ),
        (
            "+ vehicle branch w/o TRPE".into(),
            "no-trpe".into(),
            Variant::NoTrpe,
            None,
        ),
    ];
    for &g in &a.groups {
        parse_groups(g)?;
        plan.push((
            format!(
                "+ vehicle branch w/ TRPE, {g} group{}",
                if g == 1 { "" } else { "s" }
            ),
            format!("full-g{g}"),
            Variant::Full,
            Some(g),
        ));
    }
    let mut rows = Vec::new();
    for (method, dir, variant, groups) in plan {
        let run = a.out.join(&dir);
        let Some(file) = ensure_cell(
            &run,
            &a.samples,
            condition,
            variant,
            groups,
            &a.cfg,
            Some(&horizons),
            "-table3",
        )?
        else {
            bail!(
                "{condition} has no training or test samples in {}",
                a.samples.display()
            );
        };
        let o = file.evaluation.model.overall;
        rows.push(AblationRow {
            method,
            run,
            jpe: o.jpe,
            ape: o.ape,
            fde: o.fde,
        });
    }
    let md = table3_markdown(condition, &horizons, p.fps, &rows);
    println!("{md}");
    write_file_atomic(&a.out.join("table3.md"), md.as_bytes())?;
    write_file_atomic(
        &a.out.join("table3.json"),
        serde_json::to_string_pretty(&rows)?.as_bytes(),
    )?;
    println!("wrote {}/table3.md and .json", a.out.display());
    Ok(())
}

/// Table 3 in the paper's layout: one row per method, errors averaged over the horizons,
/// the best of each column in bold.
pub fn table3_markdown(
    condition: Condition,
    horizons: &[usize],
    fps: f64,
    rows: &[AblationRow],
) -> String {
    let secs: Vec<String> = horizons
        .iter()
        .map(|&h| format!("{:.1}s", h as f64 / fps))
        .collect();
    let mut out = format!(
        "### Table 3: ablation on {condition} (mm, averaged over {})\n\n| method | MPJPE | APE | FDE |\n| --- | --- | --- | --- |\n",
        secs.join(", ")
    );
    let best = |f: &dyn Fn(&AblationRow) -> f64| rows.iter().map(f).fold(f64::INFINITY, f64::min);
    let (bj, ba, bf) = (best(&|r| r.jpe), best(&|r| r.ape), best(&|r| r.fde));
    let cell = |v: f64, b: f64| {
        if v == b {
            format!("**{v:.1}**")
        } else {
            format!("{v:.1}")
        }
    };
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            r.method,
            cell(r.jpe, bj),
            cell(r.ape, ba),
            cell(r.fde, bf)
        ));
    }
    out
}

#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Run folder written by `vehpose train`.
    #[arg(long)]
    pub run: PathBuf,
    /// Observed windows: a JSON file (`{"windows": [{"pedestrians": [P][T_in][15][3],
    /// "vehicles": [K][T_in][8][3]}, ...]}`, world coordinates), or a scene set in the native
    /// format (every group of the run's N_p pedestrians with its K nearest vehicles, observed
    /// over the T_in frames that end at --frame).
    #[arg(long)]
    pub input: PathBuf,
    /// With a scene set: the last observed frame of each scene (default: its last frame;
    /// negative counts from the end).
    #[arg(long, allow_hyphen_values = true)]
    pub frame: Option<i64>,
    /// Output JSON file with one forecast `[P][T_out][15][3]` per window.
    #[arg(long)]
    pub out: PathBuf,
    /// Use the last checkpoint instead of the best on validation.
    #[arg(long)]
    pub last: bool,
}

#[derive(serde::Deserialize)]
#[serde(untagged)]
enum PredictInput {
    Wrapped {
        windows: Vec<vehpose_model::ObservedWindow>,
    },
    Bare(Vec<vehpose_model::ObservedWindow>),
}

/// The output of `vehpose predict`.
#[derive(Debug, Serialize, serde::Deserialize)]
pub struct PredictOutput {
    pub run: PathBuf,
    pub variant: String,
    pub fps: f64,
    /// Forecast frames after the last observed one.
    pub frames: usize,
    /// One forecast per input window: `[P][T_out][15][3]`, world coordinates.
    pub forecasts: Vec<vehpose_model::eval::Forecast>,
    /// With a scene set as input: where each window came from (same order).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<WindowSource>,
}

/// `vehpose predict`.
pub fn predict(a: &PredictArgs) -> Result<()> {
    let spec = RunSpec::load(&a.run)?;
    let (windows, sources) = if a.input.is_dir() {
        let cut = scene_windows(&a.input, &spec, a.frame)?;
        for line in &cut.skipped {
            println!("{line}");
        }
        (cut.windows, cut.sources)
    } else {
        let text = std::fs::read_to_string(&a.input)
            .with_context(|| format!("reading {}", a.input.display()))?;
        match serde_json::from_str::<PredictInput>(&text) {
            Ok(PredictInput::Wrapped { windows }) | Ok(PredictInput::Bare(windows)) => {
                (windows, Vec::new())
            }
            Err(e) => bail!(
                "{}: not a list of observed windows ({e}); each window needs \"pedestrians\" \
                 [P][T_in][15][3] and optional \"vehicles\" [K][T_in][8][3]",
                a.input.display()
            ),
        }
    };
    // The network was trained on groups of N_p pedestrians with K vehicles: other shapes
    // would be forecast without a word, and a window of 1 000 pedestrians filled the memory.
    let c = spec.condition;
    if let Some((i, w)) = windows
        .iter()
        .enumerate()
        .find(|(_, w)| w.pedestrians.len() != c.np || w.vehicles.len() != c.k)
    {
        bail!(
            "{}: window {i} has {} pedestrian(s) and {} vehicle(s); the run {} was trained on \
             N_p = {}, K = {} (use a run of that condition, or give windows of its shape)",
            a.input.display(),
            w.pedestrians.len(),
            w.vehicles.len(),
            a.run.display(),
            c.np,
            c.k
        );
    }
    let device = eval_device();
    let model = load_run_model(&a.run, a.last, &device)?;
    let t0 = Instant::now();
    let forecasts = vehpose_model::forecast(&model, &windows, &a.input, &device)?;
    let out = PredictOutput {
        run: a.run.clone(),
        variant: spec.model.variant.name().into(),
        fps: spec.protocol.fps,
        frames: spec.model.t_out,
        forecasts,
        sources,
    };
    write_file_atomic(&a.out, serde_json::to_string(&out)?.as_bytes())?;
    println!(
        "forecast {} windows in {:.2} s; wrote {}",
        windows.len(),
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}

#[derive(Args, Debug)]
pub struct VizArgs {
    /// The run drawn as "ours" (red).
    #[arg(long)]
    pub run: PathBuf,
    /// A pedestrian-only baseline run drawn in blue (e.g. tbiformer).
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Sample index (in the split) to draw; several, comma-separated, draw a grid.
    #[arg(long, value_delimiter = ',')]
    pub sample: Vec<usize>,
    /// Instead of --sample: the N samples where the two runs' JPE at the last horizon differ
    /// most (either way).
    #[arg(long, conflicts_with = "sample", requires = "baseline")]
    pub most_different: Option<usize>,
    /// Split the samples come from.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
}

/// `vehpose viz`: the paper's Figure 5 for one sample, or a grid of several.
pub fn viz(a: &VizArgs) -> Result<()> {
    let split = Split::parse(&a.split)
        .with_context(|| format!("unknown split {:?}: use test, validation or train", a.split))?;
    let pick = match a.most_different {
        Some(n) => Pick::MostDifferent(n),
        None => Pick::Samples(a.sample.clone()),
    };
    let (_, scenes) = forecast_scenes(&a.run, a.baseline.as_deref(), split, &pick)?;
    if scenes.len() == 1 {
        vehpose_viz::figure5(&scenes[0], &a.out)?;
    } else {
        vehpose_viz::figure5_grid(&scenes, &a.out)?;
    }
    println!(
        "wrote {} ({} sample{})",
        a.out.display(),
        scenes.len(),
        if scenes.len() == 1 { "" } else { "s" }
    );
    Ok(())
}
