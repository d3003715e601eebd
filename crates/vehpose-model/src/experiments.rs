//! The paper's experiments as library calls: the evaluation report of a run
//! (`eval-{split}.json`), Table 2 (both networks over a grid of conditions N_p × K, paper
//! §4.2) and Table 3 (the ablation of the vehicle branch and its corner groupings, §4.3).
//! Each table trains the runs it lacks, resumes interrupted ones and keeps finished ones,
//! so a long table can be stopped and run again; a kept run made with another
//! configuration than the one asked for now is refused rather than reported.

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use vehpose_data::CornerGrouping;
use vehpose_data::metrics::{MetricReport, RegisteredMetric};
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::Split;
use vehpose_data::staging::write_file_atomic;

use crate::Variant;
use crate::error::{Error, Result};
use crate::eval::{
    Evaluation, evaluate_with_progress, evaluation_markdown, every_fifth_of_a_second,
};
use crate::model::VehPoseModel;
use crate::reliance::{RelianceReport, evaluate_reliance_with_progress};
use crate::run::{
    RUN_FILE, RunSpec, SessionOptions, SpecOverrides, TrainObserver, create_run, load_run_model,
    train_run,
};

/// The report of an evaluation, written as `RUN/eval-{split}.json` (and `.md`).
#[derive(Debug, Clone, Serialize, Deserialize)]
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

    /// The metrics table, then the reliance table when there is one.
    pub fn markdown(&self) -> String {
        let mut out = self.metrics_markdown();
        if let Some(r) = &self.evaluation.risk {
            out.push('\n');
            out.push_str(&r.markdown());
        }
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
        evaluation_markdown(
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

    /// Reads an evaluation report written by [`eval_run`].
    pub fn read(path: &Path) -> Result<EvalFile> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| Error::config(path, format!("not an evaluation report: {e}")))
    }
}

/// What to evaluate in [`eval_run`].
#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    pub split: Split,
    /// Another sample folder to evaluate on (e.g. the real set of `vehpose real-set`,
    /// never trained on) instead of the run's own; its `split`
    /// of the run's condition. Give it a `tag` so that its report does not replace the
    /// run's own.
    pub samples: Option<PathBuf>,
    /// The last checkpoint instead of the best on validation.
    pub last: bool,
    /// Horizon frames (1-based); the protocol's when `None`.
    pub horizons: Option<Vec<usize>>,
    pub batch_size: usize,
    /// With the vehicle-reliance counterfactuals (three more forward passes).
    pub reliance: bool,
    /// Appended to the report's file name: `eval-{split}{tag}.json`.
    pub tag: String,
    /// Metrics scored beside JPE/APE/FDE ([`vehpose_data::metrics::PoseMetric`]).
    pub metrics: Vec<RegisteredMetric>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            split: Split::Test,
            samples: None,
            last: false,
            horizons: None,
            batch_size: 64,
            reliance: true,
            tag: String::new(),
            metrics: Vec::new(),
        }
    }
}

impl EvalOptions {
    /// The report's path inside `run`.
    pub fn report_path(&self, run: &Path) -> PathBuf {
        run.join(format!("eval-{}{}.json", self.split, self.tag))
    }
}

/// Evaluates a run on the inference device (paper §4.1 metrics beside the baselines, and the
/// vehicle-reliance counterfactuals when asked) and writes its report as JSON and Markdown.
/// `device` is an inference device (no autodiff), e.g. [`crate::Backend::inference_device`].
pub fn eval_run(run: &Path, opts: &EvalOptions, device: &Device) -> Result<EvalFile> {
    let spec = RunSpec::load(run)?;
    let model = load_run_model(run, opts.last, device)?;
    let set = SampleSet::open(
        opts.samples.as_deref().unwrap_or(&spec.samples),
        spec.condition,
        opts.split,
    )?;
    // Another set is not the run's own: its sample digest is of those.
    if opts.samples.is_none()
        && let Some(why) = spec.changed_samples(&set)
    {
        tracing::warn!(
            "{}: {why}; the numbers are of the samples there now",
            set.dir().display()
        );
    }
    let file = evaluate_set(run, &spec, &model, &set, opts, device, &mut |_, _| {})?;
    let json = opts.report_path(run);
    let text = serde_json::to_string_pretty(&file).expect("evaluation report serialises");
    write_file_atomic(&json, text.as_bytes())?;
    write_file_atomic(&json.with_extension("md"), file.markdown().as_bytes())?;
    Ok(file)
}

/// Evaluates the network `model` of the run at `run` (made from `spec`) on every sample of
/// `set`, without writing anything: what [`eval_run`] reports, for a set the caller opened
/// (the Python bindings' `Run.evaluate`). `opts.split` is ignored; the set's own is reported.
/// `progress(done, total)` is called after each batch, counting samples over the metrics'
/// pass and, with `opts.reliance`, the counterfactuals' pass.
pub fn evaluate_set(
    run: &Path,
    spec: &RunSpec,
    model: &VehPoseModel,
    set: &SampleSet,
    opts: &EvalOptions,
    device: &Device,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<EvalFile> {
    let split = set.index().split;
    if opts.batch_size == 0 {
        return Err(Error::config(
            run,
            "the evaluation batch size must be at least 1",
        ));
    }
    if set.is_empty() {
        return Err(Error::input(
            set.dir(),
            format!("{split} split"),
            format!("no samples of {} to evaluate", set.index().condition),
        ));
    }
    let idx: Vec<usize> = (0..set.len()).collect();
    let horizons = opts.horizons.as_deref().unwrap_or(&spec.protocol.horizons);
    let total = idx.len() * if opts.reliance { 2 } else { 1 };
    let mut done = 0;
    let mut step = |n: usize| {
        done += n;
        progress(done, total);
    };
    let evaluation = evaluate_with_progress(
        model,
        set,
        &idx,
        horizons,
        opts.batch_size,
        &opts.metrics,
        device,
        &mut step,
    )?;
    let reliance = if opts.reliance {
        let b = opts.batch_size;
        let r = evaluate_reliance_with_progress(model, set, &idx, horizons, b, device, &mut step)?;
        Some(r.report())
    } else {
        None
    };
    Ok(EvalFile {
        run: run.to_path_buf(),
        variant: spec.model.variant.name().to_string(),
        condition: set.index().condition,
        split,
        protocol: set.index().protocol.name.clone(),
        checkpoint: if opts.last { "last" } else { "best" }.into(),
        evaluation,
        reliance,
    })
}

/// Creates the run `run` for `wanted`, or checks that the run already there was made with
/// the same network, training and condition (a changed configuration would otherwise be
/// reported under its old results).
pub(crate) fn create_or_check_run(run: &Path, wanted: &RunSpec, what: &str) -> Result<()> {
    if run.join(RUN_FILE).is_file() {
        let kept = RunSpec::load(run)?;
        let samples_changed = !kept.samples_digest.is_empty()
            && !wanted.samples_digest.is_empty()
            && kept.samples_digest != wanted.samples_digest;
        if kept.model != wanted.model
            || kept.train != wanted.train
            || kept.condition != wanted.condition
            || samples_changed
        {
            return Err(Error::config(
                &run.join(RUN_FILE),
                format!(
                    "was made with another configuration{} than {what} asks for now; remove \
                     the folder (or write to another output folder) to train it anew",
                    if samples_changed {
                        " (or other samples)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        return Ok(());
    }
    if let Some(parent) = run.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    create_run(run, wanted, false)
}

/// Refuses a list that names a value twice (a seed, a condition, a grouping): each would be
/// counted again as if it were another, and a mean ± sd over repeats understates the spread.
pub(crate) fn refuse_repeats<T: Ord + std::fmt::Display>(
    what: &str,
    values: &[T],
    out: &Path,
) -> Result<()> {
    let mut sorted: Vec<&T> = values.iter().collect();
    sorted.sort_unstable();
    match sorted.windows(2).find(|w| w[0] == w[1]) {
        Some(w) => Err(Error::config(
            out,
            format!("{what} {} is given twice; give each once", w[0]),
        )),
        None => Ok(()),
    }
}

/// The configuration every run of a table is made from: a TOML file and overrides.
#[derive(Debug, Clone, Default)]
pub struct TableConfig {
    pub config: Option<PathBuf>,
    pub overrides: SpecOverrides,
}

/// Makes the observer of a table's training of `run`, labelled for progress output.
pub type ObserverFactory<'a> = dyn FnMut(&str, &Path) -> Box<dyn TrainObserver> + 'a;

/// One run of a table: kept if evaluated before, else trained (or resumed) on `device` and
/// evaluated with `eval`. `None` when the condition has no training or test samples.
#[allow(clippy::too_many_arguments)]
fn ensure_cell(
    run: &Path,
    samples: &Path,
    condition: Condition,
    variant: Variant,
    grouping: Option<CornerGrouping>,
    cfg: &TableConfig,
    eval: &EvalOptions,
    device: &Device,
    observer: &mut ObserverFactory,
) -> Result<Option<EvalFile>> {
    let report = eval.report_path(run);
    let test = SampleSet::open(samples, condition, Split::Test)?;
    let train = SampleSet::open(samples, condition, Split::Train)?;
    if test.is_empty() || train.is_empty() {
        tracing::warn!(
            "{}: skipped, {condition} has {} training and {} test samples",
            run.display(),
            train.len(),
            test.len()
        );
        return Ok(None);
    }
    let wanted = RunSpec::resolve(
        samples,
        condition,
        variant,
        cfg.config.as_deref(),
        &SpecOverrides {
            grouping: grouping.or(cfg.overrides.grouping),
            ..cfg.overrides.clone()
        },
    )?;
    create_or_check_run(run, &wanted, "this table")?;
    let label = match grouping {
        Some(g) => format!(
            "{} {} ({} groups)",
            condition.dir_name(),
            variant.name(),
            g.count()
        ),
        None => format!("{} {}", condition.dir_name(), variant.name()),
    };
    let mut obs = observer(&label, run);
    if report.is_file() {
        obs.kept(run);
        return EvalFile::read(&report).map(Some);
    }
    train_run(run, device, &SessionOptions::default(), obs.as_mut())?;
    eval_run(run, eval, &device.clone().inner()).map(Some)
}

/// The conditions of Table 2 and how its runs are made.
#[derive(Debug, Clone)]
pub struct GridSpec {
    pub samples: PathBuf,
    /// Pedestrian counts N_p (the paper: 1, 2, 3).
    pub np: Vec<usize>,
    /// Vehicle counts K (the paper: 1, 2, 3, 4).
    pub k: Vec<usize>,
    pub config: TableConfig,
    /// A real sample set (`vehpose real-set`, never trained on): every cell's runs are
    /// also evaluated on its test split of the cell's condition (`eval-test-real.json`),
    /// and `table2-real.md`, `.json` and `.csv` hold Table 2 there.
    pub real_samples: Option<PathBuf>,
}

/// One cell of Table 2: both networks on one condition.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GridCell {
    pub condition: Condition,
    pub samples: usize,
    pub tbiformer: MetricReport,
    pub ours: MetricReport,
    pub zero_velocity: MetricReport,
    pub constant_velocity: MetricReport,
}

/// The paper's Table 2 into `out`: `NP{n}_K{k}/{tbiformer,full}` runs (trained on `device`,
/// an autodiff device) and `table2.md`, `.json` and `.csv`. Conditions without samples are
/// left out; none at all is an error.
pub fn grid(
    spec: &GridSpec,
    out: &Path,
    device: &Device,
    observer: &mut ObserverFactory,
) -> Result<Vec<GridCell>> {
    refuse_repeats("N_p", &spec.np, out)?;
    refuse_repeats("K", &spec.k, out)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let eval = EvalOptions::default();
    let (mut cells, mut real_cells) = (Vec::new(), Vec::new());
    for &np in &spec.np {
        for &k in &spec.k {
            let condition = Condition { np, k };
            let base = out.join(condition.dir_name());
            let cell = |variant: Variant, observer: &mut ObserverFactory| {
                ensure_cell(
                    &base.join(variant.name()),
                    &spec.samples,
                    condition,
                    variant,
                    None,
                    &spec.config,
                    &eval,
                    device,
                    observer,
                )
            };
            let tbi = cell(Variant::Tbiformer, observer)?;
            let ours = cell(Variant::Full, observer)?;
            if let (Some(t), Some(o)) = (tbi, ours) {
                if let Some(real) = &spec.real_samples
                    && SampleSet::open(real, condition, Split::Test).is_ok_and(|s| !s.is_empty())
                {
                    let opts = EvalOptions {
                        samples: Some(real.clone()),
                        tag: "-real".into(),
                        reliance: false,
                        ..EvalOptions::default()
                    };
                    let eval_device = device.clone().inner();
                    let [t, o] = [Variant::Tbiformer, Variant::Full]
                        .map(|v| eval_run(&base.join(v.name()), &opts, &eval_device));
                    real_cells.push(GridCell::of(condition, t?, o?));
                }
                cells.push(GridCell::of(condition, t, o));
            }
        }
    }
    if cells.is_empty() {
        return Err(Error::config(
            &spec.samples,
            "no condition of the grid has training and test samples",
        ));
    }
    write_file_atomic(&out.join("table2.md"), table2_markdown(&cells).as_bytes())?;
    let json = serde_json::to_string_pretty(&cells).expect("table 2 serialises");
    write_file_atomic(&out.join("table2.json"), json.as_bytes())?;
    write_file_atomic(&out.join("table2.csv"), table2_csv(&cells).as_bytes())?;
    if let Some(real) = &spec.real_samples {
        let md = format!(
            "## Real-data rows: the same runs on {} (never trained on)\n\n{}",
            real.display(),
            table2_markdown(&real_cells)
        );
        write_file_atomic(&out.join("table2-real.md"), md.as_bytes())?;
        let json = serde_json::to_string_pretty(&real_cells).expect("table 2 serialises");
        write_file_atomic(&out.join("table2-real.json"), json.as_bytes())?;
        write_file_atomic(
            &out.join("table2-real.csv"),
            table2_csv(&real_cells).as_bytes(),
        )?;
    }
    Ok(cells)
}

impl GridCell {
    /// The cell of `condition` from both networks' evaluations on the same samples.
    fn of(condition: Condition, tbiformer: EvalFile, ours: EvalFile) -> Self {
        GridCell {
            condition,
            samples: ours.evaluation.samples,
            tbiformer: tbiformer.evaluation.model,
            ours: ours.evaluation.model,
            zero_velocity: ours.evaluation.zero_velocity,
            constant_velocity: ours.evaluation.constant_velocity,
        }
    }
}

const METRICS: [&str; 3] = ["MPJPE", "APE", "FDE"];

fn metric(r: &MetricReport, h: usize, m: usize) -> f64 {
    let x = &r.horizons[h];
    [x.jpe, x.ape, x.fde][m]
}

/// A Markdown table head: the cells, then the separator row.
fn table_head(cells: &[String]) -> String {
    format!(
        "| {} |\n|{}\n",
        cells.join(" | "),
        " --- |".repeat(cells.len())
    )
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
    let horizons: Vec<String> = cells
        .first()
        .map(|c| c.ours.horizons.as_slice())
        .unwrap_or_default()
        .iter()
        .map(|h| format!("{:.1}s", h.seconds))
        .collect();
    let find = |np: usize, k: usize| cells.iter().find(|c| c.condition == Condition { np, k });
    let mut head = vec!["K".to_string(), "metric".to_string()];
    let mut rel_head = head.clone();
    for &np in &nps {
        for who in ["TBIFormer", "ours"] {
            head.extend(horizons.iter().map(|h| format!("{np}P {who} {h}")));
        }
        rel_head.extend(horizons.iter().map(|h| format!("{np}P {h}")));
    }
    let mut out = String::from(
        "### Table 2: errors (mm) at the horizons, TBIFormer (pedestrians only) vs ours\n\n",
    );
    out.push_str(&table_head(&head));
    let mut rel =
        String::from("\n### Relative change of ours against TBIFormer (%, negative is better)\n\n");
    rel.push_str(&table_head(&rel_head));
    for &k in &ks {
        for (m, name) in METRICS.iter().enumerate() {
            out.push_str(&format!("| {k} | {name} |"));
            rel.push_str(&format!("| {k} | {name} |"));
            for &np in &nps {
                let Some(c) = find(np, k) else {
                    out.push_str(&" – |".repeat(2 * horizons.len()));
                    rel.push_str(&" – |".repeat(horizons.len()));
                    continue;
                };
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

/// Table 2 as CSV: one line per condition, method and horizon.
pub fn table2_csv(cells: &[GridCell]) -> String {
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

/// The rows of Table 3 and how its runs are made.
#[derive(Debug, Clone)]
pub struct AblateSpec {
    pub samples: PathBuf,
    /// The paper: N_p = 2, K = 3.
    pub condition: Condition,
    /// Corner groupings of the full network's rows (the paper: 1, 2, 4, 6, 8, 12).
    pub groupings: Vec<CornerGrouping>,
    pub config: TableConfig,
}

/// One row of Table 3.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AblationRow {
    pub method: String,
    pub run: PathBuf,
    /// Means over the horizons every 0.2 s up to 1.0 s, mm.
    pub jpe: f64,
    pub ape: f64,
    pub fde: f64,
}

/// The rows of Table 3: (method, run folder, variant, corner grouping).
fn ablation_plan(
    groupings: &[CornerGrouping],
) -> Vec<(String, String, Variant, Option<CornerGrouping>)> {
    let mut plan = vec![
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
    for &g in groupings {
        let n = g.count();
        plan.push((
            format!(
                "+ vehicle branch w/ TRPE, {n} group{}",
                if n == 1 { "" } else { "s" }
            ),
            format!("full-g{n}"),
            Variant::Full,
            Some(g),
        ));
    }
    plan
}

/// The paper's Table 3 into `out`: one run per row (trained on `device`, evaluated at every
/// 0.2 s up to the horizon as `eval-test-table3.json`), `table3.md` and `table3.json`.
pub fn ablate(
    spec: &AblateSpec,
    out: &Path,
    device: &Device,
    observer: &mut ObserverFactory,
) -> Result<(Vec<AblationRow>, String)> {
    let counts: Vec<usize> = spec.groupings.iter().map(|g| g.count()).collect();
    refuse_repeats("corner grouping", &counts, out)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let train = SampleSet::open(&spec.samples, spec.condition, Split::Train)?;
    let p = &train.index().protocol;
    let (fps, horizons) = (p.fps, every_fifth_of_a_second(p.fps, p.t_out));
    let eval = EvalOptions {
        horizons: Some(horizons.clone()),
        tag: "-table3".into(),
        ..EvalOptions::default()
    };
    let mut rows = Vec::new();
    for (method, dir, variant, grouping) in ablation_plan(&spec.groupings) {
        let run = out.join(&dir);
        let Some(file) = ensure_cell(
            &run,
            &spec.samples,
            spec.condition,
            variant,
            grouping,
            &spec.config,
            &eval,
            device,
            observer,
        )?
        else {
            return Err(Error::config(
                &spec.samples,
                format!("{} has no training or test samples", spec.condition),
            ));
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
    let md = table3_markdown(spec.condition, &horizons, fps, &rows);
    write_file_atomic(&out.join("table3.md"), md.as_bytes())?;
    let json = serde_json::to_string_pretty(&rows).expect("table 3 serialises");
    write_file_atomic(&out.join("table3.json"), json.as_bytes())?;
    Ok((rows, md))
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
