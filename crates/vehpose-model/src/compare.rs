//! Comparisons that survive noise (issue 13): train several network configurations
//! ("arms") over several seeds on the same samples, evaluate every run on the same test
//! samples with the vehicle-reliance counterfactuals ([`crate::reliance`]), and report per
//! subset the mean ± standard deviation over seeds of each metric and, against the first
//! arm (the baseline), a paired comparison on the same samples:
//! - the per-sample error of each arm averaged over its seeds, the difference to the
//!   baseline's, and its 95 % confidence interval from a bootstrap that resamples whole
//!   **scenes** (the windows of one scene overlap and share its traffic, so resampling
//!   samples would understate the spread);
//! - the difference of every seed pair (seed s of the arm against seed s of the baseline),
//!   which shows the training noise the bootstrap over samples does not.
//!
//! A one-seed difference of 1–2 % is noise on the demo's data (two seeds swapped the
//! winner); a claim needs the interval to exclude zero and the seeds to agree.
//!
//! Layout of `OUT/`: `runs/{label}/seed-{seed}/` (an ordinary run folder, resumed when
//! interrupted, plus `records-test.json`, the per-sample records of its evaluation), and
//! `compare.json` / `compare.md`, rewritten when every run is done. Finished runs are
//! kept, so the command can be stopped and started again.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::Split;
use vehpose_data::staging::write_file_atomic;
use vehpose_data::subsets::Subset;

use crate::config::Variant;
use crate::error::{Error, Result};
use crate::experiments::create_or_check_run;
use crate::reliance::{Counterfactual, SampleRecord, SampleRecords, evaluate_reliance};
use crate::run::{
    RunSpec, SessionOptions, SpecOverrides, TrainObserver, load_run_model, train_run,
};

/// File of a run's per-sample test records.
pub const RECORDS_FILE: &str = "records-test.json";
/// Files of a run's per-sample records on a real set (`--real-samples`), one per set:
/// `records-real-<digest>.json`, 16 hex digits of the SHA-256 of the set's content digest, so
/// records of another or a re-segmented set are never taken for these.
pub const REAL_RECORDS_FILES: &str = "records-real-*.json";
/// Bootstrap resamples of the confidence intervals.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// One configuration under comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arm {
    /// Name in reports and the run folder (`runs/{label}/`).
    pub label: String,
    pub variant: Variant,
    /// The run configuration file (`preset`, `[model]`, `[train]`), if any.
    pub config: Option<PathBuf>,
}

impl Arm {
    /// Parses `LABEL=VARIANT[:CONFIG]` (or `VARIANT[:CONFIG]`, labelled by the variant).
    pub fn parse(s: &str) -> std::result::Result<Arm, String> {
        let (label, rest) = match s.split_once('=') {
            Some((l, r)) => (Some(l.to_string()), r),
            None => (None, s),
        };
        let (variant, config) = match rest.split_once(':') {
            Some((v, c)) => (v, Some(PathBuf::from(c))),
            None => (rest, None),
        };
        let variant = Variant::from_name(variant).ok_or_else(|| {
            format!(
                "{s:?}: unknown variant {variant:?} (use {})",
                Variant::ALL.map(Variant::name).join(", ")
            )
        })?;
        let label = label.unwrap_or_else(|| variant.name().to_string());
        if label.is_empty()
            || !label
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            || label.starts_with('.')
        {
            return Err(format!(
                "{s:?}: a label is letters, digits, '-', '_' and '.' (it names a folder)"
            ));
        }
        Ok(Arm {
            label,
            variant,
            config,
        })
    }
}

/// What to compare.
#[derive(Debug, Clone)]
pub struct CompareSpec {
    pub samples: PathBuf,
    pub condition: Condition,
    /// Training seeds; every arm is trained once per seed.
    pub seeds: Vec<u64>,
    /// The arms; the first is the baseline of the paired comparisons.
    pub arms: Vec<Arm>,
    /// Epochs and preset applied to every arm (the seed is set per run).
    pub overrides: SpecOverrides,
    /// Evaluation batch size.
    pub batch_size: usize,
    /// A real sample set (`vehpose real-set`; its test split, never trained on) on which
    /// every run is also evaluated: the report's real-data rows.
    pub real_samples: Option<PathBuf>,
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSd {
    pub mean: f64,
    pub sd: f64,
}

impl MeanSd {
    /// Of `values` (sd 0 for fewer than two).
    pub fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n.max(1.0);
        let sd = if values.len() > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Self { mean, sd }
    }
}

impl std::fmt::Display for MeanSd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.1} ± {:.1}", self.mean, self.sd)
    }
}

/// The metrics of one arm over its seeds, on one subset (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubsetSummary {
    pub subset: Subset,
    pub samples: usize,
    /// JPE at each horizon.
    pub jpe: Vec<MeanSd>,
    /// JPE averaged over the horizons.
    pub jpe_overall: MeanSd,
    /// APE and FDE at the last horizon (FDE there is the root's, i.e. the pelvis's, error).
    pub ape_last: MeanSd,
    pub fde_last: MeanSd,
    /// Mean forecast change (mm) under each counterfactual, in [`Counterfactual::ALL`]
    /// order of those measured.
    pub reliance: Vec<(Counterfactual, MeanSd)>,
    /// Counterfactual accuracy over the seeds (mm, and the correlation), where the samples
    /// know their vehicle effects.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effect: Option<EffectSummary>,
}

/// Counterfactual accuracy of an arm over its seeds ([`crate::reliance::EffectAccuracy`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectSummary {
    pub error_last_mm: MeanSd,
    pub zero_error_last_mm: f64,
    /// Over the seeds whose correlation is defined (none for a network without vehicles).
    pub correlation_last: Option<MeanSd>,
}

/// One arm over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmSummary {
    pub label: String,
    pub variant: Variant,
    pub seeds: Vec<u64>,
    pub subsets: Vec<SubsetSummary>,
}

/// A paired comparison of an arm against the baseline on one subset, on the JPE at the last
/// horizon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedDifference {
    pub arm: String,
    pub baseline: String,
    pub subset: Subset,
    pub samples: usize,
    pub scenes: usize,
    /// Seed-averaged JPE at the last horizon of the arm and of the baseline (mm).
    pub arm_mm: f64,
    pub baseline_mm: f64,
    /// Arm − baseline (mm), and its 95 % scene-bootstrap interval.
    pub difference_mm: f64,
    pub interval_mm: [f64; 2],
    /// (arm / baseline − 1) in %, and its 95 % scene-bootstrap interval.
    pub relative_pct: f64,
    pub interval_pct: [f64; 2],
    /// The relative difference of each seed pair (%).
    pub per_seed_pct: Vec<f64>,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompareReport {
    pub samples: PathBuf,
    pub condition: Condition,
    pub seeds: Vec<u64>,
    /// Horizon times (s).
    pub horizons: Vec<f64>,
    pub arms: Vec<ArmSummary>,
    /// Constant velocity on the same samples and subsets (one value: sd 0).
    #[serde(default)]
    pub constant_velocity: Vec<SubsetSummary>,
    pub paired: Vec<PairedDifference>,
    /// The same comparison on the real set (`CompareSpec::real_samples`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub real: Option<Box<CompareReport>>,
}

/// The run folder of an arm and seed.
pub fn run_dir(out: &Path, label: &str, seed: u64) -> PathBuf {
    out.join("runs").join(label).join(format!("seed-{seed}"))
}

/// Trains (or resumes, or keeps) the run of `arm` and `seed` and returns its per-sample
/// test records and, with a real set, its records there, evaluating it once on each.
fn ensure_run(
    spec: &CompareSpec,
    arm: &Arm,
    seed: u64,
    out: &Path,
    device: &Device,
    observer: &mut dyn TrainObserver,
) -> Result<(SampleRecords, Option<SampleRecords>)> {
    let test = ensure_test_records(spec, arm, seed, out, device, observer)?;
    let Some(real) = &spec.real_samples else {
        return Ok((test, None));
    };
    let run = run_dir(out, &arm.label, seed);
    let set = SampleSet::open(real, spec.condition, Split::Test)?;
    let file = set.content_digest().map(|d| {
        use sha2::Digest as _;
        let hex: String = sha2::Sha256::digest(d.as_bytes())[..8]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        run.join(REAL_RECORDS_FILES.replace('*', &hex))
    });
    if let Some(f) = file.as_ref().filter(|f| f.is_file()) {
        return Ok((test, Some(read_records(f)?)));
    }
    let recs = records_on(&run, &set, spec.batch_size, device)?;
    if let Some(f) = file {
        write_file_atomic(&f, &serde_json::to_vec(&recs).expect("records serialise"))?;
    }
    Ok((test, Some(recs)))
}

/// The per-sample records of the best model of `run` on every sample of `set`, on the
/// inference form of the training `device`.
fn records_on(
    run: &Path,
    set: &SampleSet,
    batch_size: usize,
    device: &Device,
) -> Result<SampleRecords> {
    let eval_device = device.clone().inner();
    let model = load_run_model(run, false, &eval_device)?;
    let indices: Vec<usize> = (0..set.len()).collect();
    let rs = RunSpec::load(run)?;
    evaluate_reliance(
        &model,
        set,
        &indices,
        &rs.protocol.horizons,
        batch_size,
        &eval_device,
    )
}

/// Per-sample records written by [`ensure_run`].
fn read_records(path: &Path) -> Result<SampleRecords> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::config(path, e.to_string()))
}

/// The test records of [`ensure_run`]: training the run first unless it was kept.
fn ensure_test_records(
    spec: &CompareSpec,
    arm: &Arm,
    seed: u64,
    out: &Path,
    device: &Device,
    observer: &mut dyn TrainObserver,
) -> Result<SampleRecords> {
    let run = run_dir(out, &arm.label, seed);
    let records = run.join(RECORDS_FILE);
    let wanted = RunSpec::resolve(
        &spec.samples,
        spec.condition,
        arm.variant,
        arm.config.as_deref(),
        &SpecOverrides {
            seed: Some(seed),
            ..spec.overrides.clone()
        },
    )?;
    create_or_check_run(&run, &wanted, &format!("arm {:?}", arm.label))?;
    if records.is_file() {
        observer.kept(&run);
        return read_records(&records);
    }
    train_run(&run, device, &SessionOptions::default(), observer)?;
    let rs = RunSpec::load(&run)?;
    let test = SampleSet::open(&rs.samples, rs.condition, Split::Test)?;
    let recs = records_on(&run, &test, spec.batch_size, device)?;
    let json = serde_json::to_vec(&recs).expect("records serialise");
    write_file_atomic(&records, &json)?;
    Ok(recs)
}

/// Runs the comparison into `out` (training on `device`, an autodiff device), calling
/// `observer(label, seed)` for the observer of each training. Returns the report and
/// writes `compare.json` and `compare.md`.
pub fn compare(
    spec: &CompareSpec,
    out: &Path,
    device: &Device,
    observer: &mut dyn FnMut(&str, u64, &Path) -> Box<dyn TrainObserver>,
) -> Result<CompareReport> {
    if spec.arms.is_empty() || spec.seeds.is_empty() {
        return Err(Error::config(
            out,
            "a comparison needs at least one arm and one seed",
        ));
    }
    crate::experiments::refuse_repeats("seed", &spec.seeds, out)?;
    let mut labels: Vec<&str> = spec.arms.iter().map(|a| a.label.as_str()).collect();
    labels.sort_unstable();
    if labels.windows(2).any(|w| w[0] == w[1]) {
        return Err(Error::config(out, "two arms have the same label"));
    }
    let test = SampleSet::open(&spec.samples, spec.condition, Split::Test)?;
    if test.len() < 2 {
        return Err(Error::config(
            test.dir(),
            format!(
                "{} test samples: a comparison needs at least two",
                test.len()
            ),
        ));
    }
    if let Some(real) = &spec.real_samples {
        let set = SampleSet::open(real, spec.condition, Split::Test)?;
        if set.len() < 2 {
            return Err(Error::config(
                set.dir(),
                format!(
                    "{} real test samples: a comparison needs at least two",
                    set.len()
                ),
            ));
        }
    }
    let mut records: Vec<Vec<SampleRecords>> = Vec::new();
    let mut real_records: Vec<Vec<SampleRecords>> = Vec::new();
    for arm in &spec.arms {
        let (mut per_seed, mut real_per_seed) = (Vec::new(), Vec::new());
        for &seed in &spec.seeds {
            let run = run_dir(out, &arm.label, seed);
            let mut obs = observer(&arm.label, seed, &run);
            let (test, real) = ensure_run(spec, arm, seed, out, device, obs.as_mut())?;
            per_seed.push(test);
            real_per_seed.extend(real);
        }
        records.push(per_seed);
        real_records.push(real_per_seed);
    }
    let mut report = summarise(spec, &records)?;
    if let Some(real) = &spec.real_samples {
        let real_spec = CompareSpec {
            samples: real.clone(),
            real_samples: None,
            ..spec.clone()
        };
        report.real = Some(Box::new(summarise(&real_spec, &real_records)?));
    }
    write_file_atomic(
        &out.join("compare.json"),
        serde_json::to_string_pretty(&report)
            .expect("report serialises")
            .as_bytes(),
    )?;
    write_file_atomic(&out.join("compare.md"), report.markdown().as_bytes())?;
    Ok(report)
}

/// The report of finished runs: `records[arm][seed]`.
pub fn summarise(spec: &CompareSpec, records: &[Vec<SampleRecords>]) -> Result<CompareReport> {
    let first = &records[0][0];
    let n = first.samples.len();
    for (a, per_seed) in records.iter().enumerate() {
        for (s, r) in per_seed.iter().enumerate() {
            let same = r.samples.len() == n
                && r.horizons == first.horizons
                && r.samples
                    .iter()
                    .zip(&first.samples)
                    .all(|(x, y)| x.index == y.index);
            if !same {
                return Err(Error::config(
                    &run_dir(Path::new(""), &spec.arms[a].label, spec.seeds[s]),
                    "was evaluated on other test samples or horizons than the first run: \
                     paired comparisons need the same samples",
                ));
            }
        }
    }
    let last = first.horizons.len() - 1;
    let members = |subset: Subset| -> Vec<usize> {
        (0..n)
            .filter(|&i| subset.contains(&first.samples[i].flags))
            .collect()
    };
    let jpe_mm = |r: &SampleRecord, h: usize| 1000.0 * r.errors[h][0];
    let arms: Vec<ArmSummary> = spec
        .arms
        .iter()
        .zip(records)
        .map(|(arm, per_seed)| {
            let subsets = Subset::ALL
                .into_iter()
                .filter_map(|subset| {
                    let m = members(subset);
                    if m.is_empty() {
                        return None;
                    }
                    let seed_mean = |f: &dyn Fn(&SampleRecord) -> f64| -> MeanSd {
                        let v: Vec<f64> = per_seed
                            .iter()
                            .map(|r| {
                                m.iter().map(|&i| f(&r.samples[i])).sum::<f64>() / m.len() as f64
                            })
                            .collect();
                        MeanSd::of(&v)
                    };
                    let hn = first.horizons.len();
                    let reliance = per_seed[0]
                        .counterfactuals
                        .iter()
                        .enumerate()
                        .map(|(k, &c)| (c, seed_mean(&|r| 1000.0 * r.counterfactuals[k].change)))
                        .collect();
                    let accuracy: Vec<crate::reliance::EffectAccuracy> = per_seed
                        .iter()
                        .filter_map(|r| {
                            crate::reliance::EffectAccuracy::of(
                                m.iter().filter_map(|&i| r.samples[i].effect.as_ref()),
                            )
                        })
                        .collect();
                    let effect = (accuracy.len() == per_seed.len()).then(|| {
                        let corr: Vec<f64> =
                            accuracy.iter().filter_map(|a| a.correlation_last).collect();
                        EffectSummary {
                            error_last_mm: MeanSd::of(
                                &accuracy.iter().map(|a| a.error_last_mm).collect::<Vec<_>>(),
                            ),
                            zero_error_last_mm: accuracy[0].zero_error_last_mm,
                            correlation_last: (corr.len() == accuracy.len())
                                .then(|| MeanSd::of(&corr)),
                        }
                    });
                    Some(SubsetSummary {
                        effect,
                        subset,
                        samples: m.len(),
                        jpe: (0..hn).map(|h| seed_mean(&|r| jpe_mm(r, h))).collect(),
                        jpe_overall: seed_mean(&|r| {
                            (0..hn).map(|h| jpe_mm(r, h)).sum::<f64>() / hn as f64
                        }),
                        ape_last: seed_mean(&|r| 1000.0 * r.errors[last][1]),
                        fde_last: seed_mean(&|r| 1000.0 * r.errors[last][2]),
                        reliance,
                    })
                })
                .collect();
            ArmSummary {
                label: arm.label.clone(),
                variant: arm.variant,
                seeds: spec.seeds.clone(),
                subsets,
            }
        })
        .collect();
    // Constant velocity is the same for every run: the first run's records.
    let constant_velocity = Subset::ALL
        .into_iter()
        .filter_map(|subset| {
            let m = members(subset);
            let mean = |f: &dyn Fn(&SampleRecord) -> f64| {
                MeanSd::of(&[m.iter().map(|&i| f(&first.samples[i])).sum::<f64>() / m.len() as f64])
            };
            let cv = |r: &SampleRecord, h: usize, k: usize| 1000.0 * r.constant_velocity[h][k];
            let hn = first.horizons.len();
            (!m.is_empty()).then(|| SubsetSummary {
                subset,
                samples: m.len(),
                jpe: (0..hn).map(|h| mean(&|r| cv(r, h, 0))).collect(),
                jpe_overall: mean(&|r| (0..hn).map(|h| cv(r, h, 0)).sum::<f64>() / hn as f64),
                ape_last: mean(&|r| cv(r, last, 1)),
                fde_last: mean(&|r| cv(r, last, 2)),
                reliance: Vec::new(),
                effect: None,
            })
        })
        .collect();
    let mut paired = Vec::new();
    for (a, arm) in spec.arms.iter().enumerate().skip(1) {
        for subset in Subset::ALL {
            let m = members(subset);
            if m.is_empty() {
                continue;
            }
            paired.push(paired_difference(
                &arm.label,
                &spec.arms[0].label,
                subset,
                &m,
                &records[a],
                &records[0],
                last,
            ));
        }
    }
    Ok(CompareReport {
        samples: spec.samples.clone(),
        condition: spec.condition,
        seeds: spec.seeds.clone(),
        horizons: first
            .horizons
            .iter()
            .map(|&h| h as f64 / first.fps)
            .collect(),
        arms,
        constant_velocity,
        paired,
        real: None,
    })
}

/// The paired comparison of `arm` against `base` on the samples `m`, at horizon `h`.
fn paired_difference(
    arm: &str,
    base: &str,
    subset: Subset,
    m: &[usize],
    arm_runs: &[SampleRecords],
    base_runs: &[SampleRecords],
    h: usize,
) -> PairedDifference {
    let seed_avg = |runs: &[SampleRecords], i: usize| {
        runs.iter().map(|r| r.samples[i].errors[h][0]).sum::<f64>() / runs.len() as f64 * 1000.0
    };
    // Per scene: sums of the arm's and the baseline's seed-averaged errors.
    let mut scenes: BTreeMap<&str, (f64, f64, usize)> = BTreeMap::new();
    for &i in m {
        let e = scenes
            .entry(base_runs[0].samples[i].scene.as_str())
            .or_insert((0.0, 0.0, 0));
        e.0 += seed_avg(arm_runs, i);
        e.1 += seed_avg(base_runs, i);
        e.2 += 1;
    }
    let sums: Vec<(f64, f64, usize)> = scenes.into_values().collect();
    let stat = |pick: &mut dyn FnMut() -> usize| {
        let (mut a, mut b, mut n) = (0.0, 0.0, 0usize);
        for _ in 0..sums.len() {
            let s = sums[pick()];
            a += s.0;
            b += s.1;
            n += s.2;
        }
        let nf = n.max(1) as f64;
        ((a - b) / nf, 100.0 * (a / b - 1.0))
    };
    let mut k = 0;
    let (diff, rel) = stat(&mut || {
        k += 1;
        k - 1
    });
    let mut rng = ChaCha8Rng::seed_from_u64(0xB007_5742);
    let (mut ds, mut rs) = (Vec::new(), Vec::new());
    for _ in 0..BOOTSTRAP_RESAMPLES {
        let (d, r) = stat(&mut || rng.random_range(0..sums.len()));
        ds.push(d);
        rs.push(r);
    }
    let interval = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        [at(0.025), at(0.975)]
    };
    let per_seed_pct = arm_runs
        .iter()
        .zip(base_runs)
        .map(|(ra, rb)| {
            let a: f64 = m.iter().map(|&i| ra.samples[i].errors[h][0]).sum();
            let b: f64 = m.iter().map(|&i| rb.samples[i].errors[h][0]).sum();
            100.0 * (a / b - 1.0)
        })
        .collect();
    let avg =
        |runs: &[SampleRecords]| m.iter().map(|&i| seed_avg(runs, i)).sum::<f64>() / m.len() as f64;
    PairedDifference {
        arm: arm.to_string(),
        baseline: base.to_string(),
        subset,
        samples: m.len(),
        scenes: sums.len(),
        arm_mm: avg(arm_runs),
        baseline_mm: avg(base_runs),
        difference_mm: diff,
        interval_mm: interval(ds),
        relative_pct: rel,
        interval_pct: interval(rs),
        per_seed_pct,
    }
}

/// The paper's Table 2 pattern over several conditions (issue 30): per condition and
/// subset (all, vehicle-caused, vehicle-free; the real set's all), each arm's JPE at the
/// last horizon (mean ± sd over the seeds) and each arm's paired difference to the
/// baseline with its scene-bootstrap interval.
pub fn table2_markdown(reports: &[CompareReport]) -> String {
    let Some(first) = reports.first() else {
        return String::new();
    };
    let last = first.horizons.last().copied().unwrap_or(0.0);
    let labels: Vec<&str> = first.arms.iter().map(|a| a.label.as_str()).collect();
    let mut head = vec!["N_p, K".to_string(), "subset".into(), "samples".into()];
    head.extend(labels.iter().map(|l| format!("{l} JPE {last:.1}s")));
    head.extend(
        labels
            .iter()
            .skip(1)
            .map(|l| format!("{l} − {} [95 % CI]", labels[0])),
    );
    let mut s = format!(
        "| {} |\n|{}\n",
        head.join(" | "),
        " --- |".repeat(head.len())
    );
    let subsets = [Subset::All, Subset::VehicleCaused, Subset::VehicleFree];
    let rows = |r: &CompareReport, real: bool, s: &mut String| {
        for subset in subsets {
            if real && subset != Subset::All {
                continue;
            }
            let Some(n) = r.arms[0]
                .subsets
                .iter()
                .find(|x| x.subset == subset)
                .map(|x| x.samples)
            else {
                continue;
            };
            let mut row = vec![
                format!("{},{}", r.condition.np, r.condition.k),
                if real {
                    "real: all".to_string()
                } else {
                    subset.name().to_string()
                },
                n.to_string(),
            ];
            for arm in &r.arms {
                row.push(
                    arm.subsets
                        .iter()
                        .find(|x| x.subset == subset)
                        .and_then(|x| x.jpe.last())
                        .map_or("–".into(), MeanSd::to_string),
                );
            }
            for arm in r.arms.iter().skip(1) {
                row.push(
                    r.paired
                        .iter()
                        .find(|p| p.arm == arm.label && p.subset == subset)
                        .map_or("–".into(), |p| {
                            format!(
                                "{:+.1} % [{:+.1}, {:+.1}]",
                                p.relative_pct, p.interval_pct[0], p.interval_pct[1]
                            )
                        }),
                );
            }
            s.push_str(&format!("| {} |\n", row.join(" | ")));
        }
    };
    for r in reports {
        rows(r, false, &mut s);
        if let Some(real) = &r.real {
            rows(real, true, &mut s);
        }
    }
    s
}

impl CompareReport {
    /// Markdown: per arm and subset the metrics over seeds, then the paired comparisons;
    /// then the same on the real set.
    pub fn markdown(&self) -> String {
        let mut s = self.markdown_section("# Comparison on");
        if let Some(real) = &self.real {
            s.push_str(
                &real.markdown_section("\n# Real-data rows (never trained on): the same runs on"),
            );
        }
        s
    }

    /// One sample set's tables under a heading that starts with `title`.
    fn markdown_section(&self, title: &str) -> String {
        let last = self.horizons.last().copied().unwrap_or(0.0);
        let mut s = format!(
            "{title} {} {} (test split), seeds {}\n\nMean ± standard deviation over \
             the seeds, mm. JPE at each horizon; FDE {last:.1}s is the pelvis's error at the \
             last horizon; \"moved\" is how far the forecasts move (mean over joints and \
             frames) when the vehicles are swapped with another sample's, removed, or moved \
             away.\n\n",
            self.samples.display(),
            self.condition,
            self.seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        );
        let mut head = vec!["arm".to_string(), "subset".into(), "samples".into()];
        head.extend(self.horizons.iter().map(|h| format!("JPE {h:.1}s")));
        head.extend([
            "JPE overall".into(),
            format!("APE {last:.1}s"),
            format!("FDE {last:.1}s"),
        ]);
        let kinds: Vec<Counterfactual> = self
            .arms
            .first()
            .and_then(|a| a.subsets.first())
            .map(|s| s.reliance.iter().map(|(c, _)| *c).collect())
            .unwrap_or_default();
        head.extend(kinds.iter().map(|c| format!("moved, {}", c.heading())));
        s.push_str(&format!(
            "| {} |\n|{}\n",
            head.join(" | "),
            " --- |".repeat(head.len())
        ));
        for arm in &self.arms {
            for sub in &arm.subsets {
                let mut row = vec![
                    arm.label.clone(),
                    sub.subset.name().into(),
                    sub.samples.to_string(),
                ];
                row.extend(sub.jpe.iter().map(MeanSd::to_string));
                row.extend([
                    sub.jpe_overall.to_string(),
                    sub.ape_last.to_string(),
                    sub.fde_last.to_string(),
                ]);
                row.extend(
                    sub.reliance
                        .iter()
                        .map(|(_, m)| format!("{:.2} ± {:.2}", m.mean, m.sd)),
                );
                s.push_str(&format!("| {} |\n", row.join(" | ")));
            }
        }
        for sub in &self.constant_velocity {
            let mut row = vec![
                "constant velocity".to_string(),
                sub.subset.name().into(),
                sub.samples.to_string(),
            ];
            row.extend(sub.jpe.iter().map(|m| format!("{:.1}", m.mean)));
            row.extend(
                [sub.jpe_overall, sub.ape_last, sub.fde_last].map(|m| format!("{:.1}", m.mean)),
            );
            row.extend(kinds.iter().map(|_| "–".to_string()));
            s.push_str(&format!("| {} |\n", row.join(" | ")));
        }
        let with_effect: Vec<(&str, &SubsetSummary)> = self
            .arms
            .iter()
            .flat_map(|a| a.subsets.iter().map(move |s| (a.label.as_str(), s)))
            .filter(|(_, s)| s.effect.is_some())
            .collect();
        if !with_effect.is_empty() {
            s.push_str(&format!(
                "\n## Counterfactual accuracy\n\nThe predicted vehicle effect (the pelvis forecast \
                 with the vehicles minus with them removed) against the true one (the true \
                 pelvis minus the generator's replay without vehicles), at {last:.1}s, mm, mean \
                 ± sd over the seeds; predicting no effect (`tbiformer`) scores the baseline; \
                 the correlation pools the x and y components.\n\n| arm | subset | samples | \
                 effect error (mm) | no-effect baseline (mm) | relative | correlation |\n\
                 | --- | --- | --- | --- | --- | --- | --- |\n"
            ));
            for (label, sub) in with_effect {
                let e = sub.effect.as_ref().expect("filtered");
                s.push_str(&format!(
                    "| {label} | {} | {} | {} | {:.1} | {:+.1} % | {} |\n",
                    sub.subset.name(),
                    sub.samples,
                    e.error_last_mm,
                    e.zero_error_last_mm,
                    100.0 * (e.error_last_mm.mean - e.zero_error_last_mm) / e.zero_error_last_mm,
                    e.correlation_last.map_or("–".to_string(), |c| format!(
                        "{:.2} ± {:.2}",
                        c.mean, c.sd
                    ))
                ));
            }
        }
        if !self.paired.is_empty() {
            s.push_str(&format!(
                "\n## Paired differences in JPE {last:.1}s against the baseline\n\nSeed-averaged \
                 errors of the same test samples; 95 % intervals from {BOOTSTRAP_RESAMPLES} \
                 bootstrap resamples of whole scenes; then the difference of each seed pair.\n\n\
                 | arm | baseline | subset | samples (scenes) | arm (mm) | baseline (mm) | \
                 difference (mm) [95 % CI] | relative [95 % CI] | per seed |\n\
                 | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
            ));
            for p in &self.paired {
                s.push_str(&format!(
                    "| {} | {} | {} | {} ({}) | {:.1} | {:.1} | {:+.1} [{:+.1}, {:+.1}] | {:+.1} % [{:+.1}, {:+.1}] | {} |\n",
                    p.arm,
                    p.baseline,
                    p.subset.name(),
                    p.samples,
                    p.scenes,
                    p.arm_mm,
                    p.baseline_mm,
                    p.difference_mm,
                    p.interval_mm[0],
                    p.interval_mm[1],
                    p.relative_pct,
                    p.interval_pct[0],
                    p.interval_pct[1],
                    p.per_seed_pct
                        .iter()
                        .map(|v| format!("{v:+.1} %"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arms_parse_with_and_without_label_and_config() {
        let a = Arm::parse("ours=full:cfg/rel.toml").unwrap();
        assert_eq!(a.label, "ours");
        assert_eq!(a.variant, Variant::Full);
        assert_eq!(a.config.as_deref(), Some(Path::new("cfg/rel.toml")));
        let b = Arm::parse("tbiformer").unwrap();
        assert_eq!((b.label.as_str(), b.config), ("tbiformer", None));
        assert!(
            Arm::parse("x=nothing")
                .unwrap_err()
                .contains("unknown variant")
        );
        assert!(Arm::parse("../x=full").is_err());
    }

    /// Records of `n` samples over 4 scenes whose JPE is `f(sample, seed)` metres at every
    /// horizon.
    fn records(n: usize, seed: u64, f: impl Fn(usize, u64) -> f64) -> SampleRecords {
        use crate::reliance::CounterfactualSample;
        use vehpose_data::subsets::SampleFlags;
        SampleRecords {
            horizons: vec![2, 10],
            t_out: 10,
            fps: 10.0,
            counterfactuals: vec![Counterfactual::Swapped],
            samples: (0..n)
                .map(|i| {
                    let e = f(i, seed);
                    SampleRecord {
                        index: i,
                        scene: format!("scene-{}", i % 4),
                        flags: SampleFlags {
                            nearest_vehicle_m: i as f64,
                            speed_change_mps: 0.0,
                            near_vehicle: i < 5,
                            speed_change: false,
                            vehicle_effect_m: Some(if i % 5 == 0 { 0.3 } else { 0.0 }),
                            vehicle_caused: i % 5 == 0,
                            vehicle_free: i % 5 != 0,
                        },
                        effect: Some({
                            let truth = if i % 5 == 0 { 0.3 } else { 0.0 };
                            crate::reliance::EffectRecord {
                                error: (e - truth).abs(),
                                error_last: (e - truth).abs(),
                                zero_error: truth,
                                zero_error_last: truth,
                                true_last: vec![[truth, 0.0, 0.0]],
                                predicted_last: vec![[e, 0.0, 0.0]],
                            }
                        }),
                        errors: vec![[e, e, e]; 2],
                        constant_velocity: vec![[1.0; 3]; 2],
                        counterfactuals: vec![CounterfactualSample {
                            errors: vec![[e, e, e]; 2],
                            change: 0.001 * seed as f64,
                            change_last: 0.0,
                        }],
                    }
                })
                .collect(),
        }
    }

    #[test]
    fn paired_difference_of_an_arm_ten_percent_better_on_every_sample() {
        let spec = CompareSpec {
            samples: PathBuf::from("s"),
            condition: Condition { np: 1, k: 1 },
            seeds: vec![1, 2],
            arms: vec![
                Arm::parse("base=tbiformer").unwrap(),
                Arm::parse("ours=full").unwrap(),
            ],
            overrides: SpecOverrides::default(),
            batch_size: 8,
            real_samples: None,
        };
        let base = |i: usize, seed: u64| 0.1 + 0.01 * i as f64 + 0.002 * seed as f64;
        let recs = vec![
            vec![records(20, 1, base), records(20, 2, base)],
            vec![
                records(20, 1, |i, s| 0.9 * base(i, s)),
                records(20, 2, |i, s| 0.9 * base(i, s)),
            ],
        ];
        let r = summarise(&spec, &recs).unwrap();
        let all = r.paired.iter().find(|p| p.subset == Subset::All).unwrap();
        assert_eq!((all.samples, all.scenes), (20, 4));
        assert!((all.relative_pct + 10.0).abs() < 1e-9, "{all:?}");
        for v in all.interval_pct.iter().chain(&all.per_seed_pct) {
            assert!(
                (v + 10.0).abs() < 1e-9,
                "every resample is 10 % better: {all:?}"
            );
        }
        assert!(all.interval_mm[0] <= all.difference_mm && all.difference_mm <= all.interval_mm[1]);
        assert!(all.difference_mm < 0.0);
        let near = r
            .paired
            .iter()
            .find(|p| p.subset == Subset::NearVehicle)
            .unwrap();
        assert_eq!(near.samples, 5);
        // Mean ± sd over the seeds: base JPE at the last horizon differs by 2 mm per seed.
        let b = &r.arms[0].subsets[0];
        assert!((b.jpe[1].sd - 2f64.sqrt()).abs() < 1e-9, "{:?}", b.jpe[1]);
        assert_eq!(b.reliance[0].0, Counterfactual::Swapped);
        assert!((b.reliance[0].1.mean - 1.5).abs() < 1e-9);
        assert!(r.markdown().contains("-10.0 %"));
        // The cause subsets: 4 vehicle-caused samples and 16 vehicle-free ones, each with
        // its paired difference and counterfactual accuracy; the Table 2 pattern lists them.
        let caused = r.arms[1]
            .subsets
            .iter()
            .find(|x| x.subset == Subset::VehicleCaused)
            .unwrap();
        assert_eq!(caused.samples, 4);
        let acc = caused.effect.as_ref().unwrap();
        assert!((acc.zero_error_last_mm - 300.0).abs() < 1e-9, "{acc:?}");
        assert!(acc.correlation_last.is_some());
        let table = table2_markdown(std::slice::from_ref(&r));
        for needle in [
            "| 1,1 | vehicle-caused | 4 |",
            "| 1,1 | vehicle-free | 16 |",
            "-10.0 % [",
        ] {
            assert!(table.contains(needle), "{needle} not in\n{table}");
        }
        assert!(r.markdown().contains("## Counterfactual accuracy"));
        // Runs on other samples cannot be paired.
        let mut bad = recs.clone();
        bad[1][1] = records(19, 2, base);
        assert!(summarise(&spec, &bad).is_err());
    }

    #[test]
    fn mean_sd_is_the_sample_standard_deviation() {
        let m = MeanSd::of(&[1.0, 2.0, 3.0]);
        assert_eq!((m.mean, m.sd), (2.0, 1.0));
        assert_eq!(MeanSd::of(&[5.0]).sd, 0.0);
    }
}
