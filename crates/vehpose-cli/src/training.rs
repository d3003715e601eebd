//! `vehpose train`, `eval`, `compare`, `grid`, `ablate`, `predict` and `viz`: thin commands
//! over `vehpose_model::{run, experiments, compare, scene_forecast}` — argument parsing,
//! progress display and printing.

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;
use vehpose_data::samples::Condition;
use vehpose_data::scene::Split;
use vehpose_data::staging::write_file_atomic;
use vehpose_model::Variant;

use crate::options::{self, PresetArg, SplitArg, VariantArg};
use vehpose_model::experiments::{self, AblateSpec, EvalOptions, GridSpec, TableConfig, eval_run};
use vehpose_model::run::{
    BatchProgress, EpochRecord, Preset, RunSpec, RunState, SessionOptions, SpecOverrides,
    TrainObserver, read_metrics, set_run_epochs, train_new_run, train_run,
};
use vehpose_model::scene_forecast::{Pick, forecast_scenes};

use vehpose_model::Backend;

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
    /// Network preset (overrides the file's).
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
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
            preset: self.preset.map(Preset::from),
            epochs: self.epochs,
            seed: self.seed,
            grouping: groups.map(parse_groups).transpose()?,
        })
    }

    /// The configuration of every run of a table.
    pub fn table_config(&self, groups: Option<usize>) -> Result<TableConfig> {
        Ok(TableConfig {
            config: self.config.clone(),
            overrides: self.overrides(groups)?,
        })
    }
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Sample folder written by `vehpose segment` (not needed with --resume).
    #[arg(long, required_unless_present = "resume")]
    pub samples: Option<PathBuf>,
    /// Condition N_p,K, e.g. 2,3.
    #[arg(long, required_unless_present = "resume", value_parser = options::condition)]
    pub condition: Option<Condition>,
    /// The network.
    #[arg(long, value_enum, default_value = "full")]
    pub variant: VariantArg,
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
/// and the loss curve redrawn after each epoch in the folder being trained.
pub struct Progress {
    run: PathBuf,
    label: String,
    bar: Option<ProgressBar>,
    quiet: bool,
}

impl Progress {
    pub fn new(label: &str, quiet: bool) -> Self {
        Self {
            run: PathBuf::new(),
            label: label.to_string(),
            bar: None,
            quiet,
        }
    }
}

impl TrainObserver for Progress {
    fn started(&mut self, run: &Path, spec: &RunSpec, state: &RunState, train: usize, val: usize) {
        self.run = run.to_path_buf();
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

    fn kept(&mut self, run: &Path) {
        if !self.quiet {
            println!("{}: finished earlier, kept", run.display());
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
pub fn train(a: &TrainArgs, backend: Backend) -> Result<()> {
    let run = &a.out;
    let opts = SessionOptions {
        stop_after: a.stop_after,
    };
    let t0 = Instant::now();
    let outcome = if a.resume {
        if !run.join(vehpose_model::run::RUN_FILE).is_file() {
            bail!(
                "{}: no run to resume (no {}); start it without --resume",
                run.display(),
                vehpose_model::run::RUN_FILE
            );
        }
        if let Some(e) = a.cfg.epochs {
            set_run_epochs(run, e)?;
        }
        let label = RunSpec::load(run)?.model.variant.name().to_string();
        train_run(
            run,
            &backend.training_device()?,
            &opts,
            &mut Progress::new(&label, false),
        )?
    } else {
        let spec = RunSpec::resolve(
            a.samples.as_ref().expect("required by clap"),
            a.condition.expect("required by clap"),
            Variant::from(a.variant),
            a.cfg.config.as_deref(),
            &a.cfg.overrides(a.groups)?,
        )?;
        let mut progress = Progress::new(spec.model.variant.name(), false);
        train_new_run(
            run,
            &spec,
            a.overwrite,
            &backend.training_device()?,
            &opts,
            &mut progress,
        )?
    };
    report_session(&(outcome, t0.elapsed().as_secs_f64()), run)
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
    #[arg(long, value_enum, default_value = "test")]
    pub split: SplitArg,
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
    /// Evaluate on another sample folder's split (e.g. the real set of `vehpose real-set`)
    /// instead of the run's own samples; the report is `eval-SPLIT-TAG.json`.
    #[arg(long)]
    pub samples: Option<PathBuf>,
    /// The report's tag with --samples (default: `other`).
    #[arg(long, requires = "samples", value_parser = options::tag)]
    pub tag: Option<String>,
}

/// `vehpose eval`.
pub fn eval(a: &EvalArgs, backend: Backend) -> Result<()> {
    let split = Split::from(a.split);
    let t0 = Instant::now();
    let opts = EvalOptions {
        split,
        last: a.last,
        horizons: a.horizons.clone(),
        batch_size: a.batch_size,
        reliance: !a.no_reliance,
        samples: a.samples.clone(),
        tag: match (&a.samples, &a.tag) {
            (None, _) => String::new(),
            (Some(_), tag) => format!("-{}", tag.as_deref().unwrap_or("other")),
        },
        ..EvalOptions::default()
    };
    let file = eval_run(&a.run, &opts, &backend.inference_device()?)?;
    println!("{}", file.markdown());
    println!(
        "evaluated {} samples in {:.1} s; wrote {}",
        file.evaluation.samples,
        t0.elapsed().as_secs_f64(),
        opts.report_path(&a.run).display()
    );
    Ok(())
}

/// The metrics history of a run (for reports).
pub fn history(run: &Path) -> Result<Vec<EpochRecord>> {
    Ok(read_metrics(run)?)
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Sample folder written by `vehpose segment`.
    #[arg(long)]
    pub samples: PathBuf,
    /// The condition N_p,K; repeat it (e.g. `--condition 1,2 --condition 2,2 --condition
    /// 3,2`) to compare at each into `OUT/np{N}_k{K}/` and write the paper's Table 2
    /// pattern over them, with paired intervals, to `OUT/table2.md`.
    #[arg(long = "condition", default_value = "1,2", value_parser = options::condition)]
    pub conditions: Vec<Condition>,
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
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
    /// Epochs for every arm (overrides the files').
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Evaluation batch size.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// A real sample set (`vehpose real-set --out DIR` writes `DIR/samples`): every run is
    /// also evaluated on its test split, and the report gets its real-data rows.
    #[arg(long)]
    pub real_samples: Option<PathBuf>,
}

/// `vehpose compare`.
pub fn compare(a: &CompareArgs, backend: Backend) -> Result<()> {
    let arms = a
        .arms
        .iter()
        .map(|s| vehpose_model::compare::Arm::parse(s).map_err(anyhow::Error::msg))
        .collect::<Result<Vec<_>>>()?;
    let several = a.conditions.len() > 1;
    let mut reports = Vec::new();
    for &condition in &a.conditions {
        let spec = vehpose_model::compare::CompareSpec {
            samples: a.samples.clone(),
            condition,
            seeds: a.seeds.clone(),
            arms: arms.clone(),
            overrides: SpecOverrides {
                preset: a.preset.map(Preset::from),
                epochs: a.epochs,
                ..SpecOverrides::default()
            },
            batch_size: a.batch_size,
            real_samples: a.real_samples.clone(),
        };
        let out = if several {
            a.out.join(condition.dir_name())
        } else {
            a.out.clone()
        };
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let report = vehpose_model::compare::compare(
            &spec,
            &out,
            &backend.training_device()?,
            &mut |label, seed, _run| {
                Box::new(Progress::new(&format!("{label} seed {seed}"), false))
            },
        )?;
        println!("{}", report.markdown());
        println!("wrote {}", out.join("compare.md").display());
        reports.push(report);
    }
    if several {
        let table = format!(
            "# Table 2 pattern: {} against {} over N_p (seeds {})\n\nJPE at the last horizon, \
             mm, mean ± sd over the seeds; paired differences of the seed-averaged errors of \
             the same test samples with 95 % scene-bootstrap intervals. Per condition: \
             `np{{N}}_k{{K}}/compare.md`.\n\n{}",
            arms.iter()
                .skip(1)
                .map(|a| a.label.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            arms[0].label,
            a.seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", "),
            vehpose_model::compare::table2_markdown(&reports)
        );
        let path = a.out.join("table2.md");
        vehpose_data::staging::write_file_atomic(&path, table.as_bytes())?;
        println!("{table}\nwrote {}", path.display());
    }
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
    /// A real sample set (`vehpose real-set --out DIR` writes `DIR/samples`): every cell's
    /// runs are also evaluated there, into `table2-real.md`, `.json`, `.csv`.
    #[arg(long)]
    pub real_samples: Option<PathBuf>,
}

/// `vehpose grid`: the paper's Table 2.
pub fn grid(a: &GridArgs, backend: Backend) -> Result<()> {
    let spec = GridSpec {
        samples: a.samples.clone(),
        np: a.np.clone(),
        k: a.k.clone(),
        config: a.cfg.table_config(None)?,
        real_samples: a.real_samples.clone(),
    };
    let cells = experiments::grid(
        &spec,
        &a.out,
        &backend.training_device()?,
        &mut table_progress,
    )?;
    println!("{}", experiments::table2_markdown(&cells));
    println!("wrote {}/table2.md, .json and .csv", a.out.display());
    if a.real_samples.is_some() {
        let real = a.out.join("table2-real.md");
        let md = std::fs::read_to_string(&real)
            .with_context(|| format!("reading {}", real.display()))?;
        println!("\n{md}");
        println!("wrote {}, .json and .csv", real.display());
    }
    Ok(())
}

/// The progress output of one training of a table.
fn table_progress(label: &str, _run: &Path) -> Box<dyn TrainObserver> {
    Box::new(Progress::new(label, false))
}

#[derive(Args, Debug)]
pub struct AblateArgs {
    /// Sample folder written by `vehpose segment`.
    #[arg(long)]
    pub samples: PathBuf,
    /// Condition N_p,K (the paper: 2,3).
    #[arg(long, default_value = "2,3", value_parser = options::condition)]
    pub condition: Condition,
    /// Output folder: one run per row, table3.md / .json.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub cfg: RunConfigArgs,
    /// Corner groupings of the full model's rows.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 4, 6, 8, 12])]
    pub groups: Vec<usize>,
}

/// `vehpose ablate`: the paper's Table 3.
pub fn ablate(a: &AblateArgs, backend: Backend) -> Result<()> {
    let spec = AblateSpec {
        samples: a.samples.clone(),
        condition: a.condition,
        groupings: a
            .groups
            .iter()
            .map(|&g| parse_groups(g))
            .collect::<Result<_>>()?,
        config: a.cfg.table_config(None)?,
    };
    let (_, md) = experiments::ablate(
        &spec,
        &a.out,
        &backend.training_device()?,
        &mut table_progress,
    )?;
    println!("{md}");
    println!("wrote {}/table3.md and .json", a.out.display());
    Ok(())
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
    /// negative counts from the end), at the run's rate (a scene at another rate is
    /// resampled to it first).
    #[arg(long, allow_hyphen_values = true)]
    pub frame: Option<i64>,
    /// Output JSON file with one forecast `[P][T_out][15][3]` per window.
    #[arg(long)]
    pub out: PathBuf,
    /// Use the last checkpoint instead of the best on validation.
    #[arg(long)]
    pub last: bool,
}

/// `vehpose predict`.
pub fn predict(a: &PredictArgs, backend: Backend) -> Result<()> {
    let t0 = Instant::now();
    let (out, skipped) = vehpose_model::predict::predict(
        &a.run,
        &a.input,
        a.frame,
        a.last,
        &backend.inference_device()?,
    )?;
    for line in &skipped {
        println!("{line}");
    }
    write_file_atomic(&a.out, serde_json::to_string(&out)?.as_bytes())?;
    println!(
        "forecast {} windows in {:.2} s; wrote {}",
        out.forecasts.len(),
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
    #[arg(long, conflicts_with = "sample", requires = "baseline", value_parser = options::sample_count)]
    pub most_different: Option<usize>,
    /// Split the samples come from.
    #[arg(long, value_enum, default_value = "test")]
    pub split: SplitArg,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
}

/// `vehpose viz`: the paper's Figure 5 for one sample, or a grid of several.
pub fn viz(a: &VizArgs, backend: Backend) -> Result<()> {
    let split = Split::from(a.split);
    let pick = match a.most_different {
        Some(n) => Pick::MostDifferent(n),
        None => Pick::Samples(a.sample.clone()),
    };
    let device = backend.inference_device()?;
    let (_, scenes) = forecast_scenes(&a.run, a.baseline.as_deref(), split, &pick, &device)?;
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
