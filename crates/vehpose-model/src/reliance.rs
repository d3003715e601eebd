//! Vehicle reliance: does a network use its vehicles? The proof that an input is used is a
//! counterfactual — change it and see the forecasts move. Every evaluation reports, beside
//! the metrics, what happens to the forecasts when the vehicles of each sample are
//! - **swapped** for another sample's (a fixed derangement of the evaluated samples; the
//!   other sample's vehicles keep where they were relative to its own pedestrians, because
//!   both samples are normalised to their group's mean root at the last observed frame),
//! - **removed** (the network sees K = 0 and skips its vehicle branch),
//! - **moved away**: every vehicle translated horizontally by [`MOVE_AWAY_M`] along the
//!   direction from the group's origin to its center at the last observed frame, beyond
//!   the segmentation's 15 m selection radius, its motion kept.
//!
//! For each, per subset of [`vehpose_data::subsets::Subset`]: the metrics under the
//! counterfactual and how far the forecasts moved (mean over persons, forecast frames and
//! joints of ‖forecast′ − forecast‖, and the same at the last horizon). A network that
//! ignores its vehicles moves by nothing; `tbiformer` moves by exactly 0.

use burn::prelude::*;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use vehpose_data::geometry::CORNER_VALUES;
use vehpose_data::metrics::{MetricAccumulator, MetricReport, constant_velocity, sample_errors};
use vehpose_data::samples::SampleSet;
use vehpose_data::skeleton::POSE_VALUES;
use vehpose_data::subsets::{SampleFlags, Subset, sample_flags};

use crate::error::{Error, Result};
use crate::eval::forecast_windows;
use crate::model::VehPoseModel;
use crate::train::SplitWindows;

/// How far the moved-away counterfactual moves every vehicle (m).
pub const MOVE_AWAY_M: f64 = 42.0;
/// Seed of the derangement that pairs each sample with the one whose vehicles it gets.
const SWAP_SEED: u64 = 0x5eed_5a4f;
/// Below this mean forecast change (mm) under swapped vehicles, a network is reported as
/// ignoring its vehicles.
pub const IGNORES_VEHICLES_MM: f64 = 1.0;

/// A change of the vehicles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Counterfactual {
    /// Another sample's vehicles, kept where they were relative to its pedestrians.
    Swapped,
    /// No vehicle at all.
    Removed,
    /// Every vehicle [`MOVE_AWAY_M`] farther away.
    MovedAway,
}

impl Counterfactual {
    /// All, in report order.
    pub const ALL: [Counterfactual; 3] = [
        Counterfactual::Swapped,
        Counterfactual::Removed,
        Counterfactual::MovedAway,
    ];

    /// Kebab-case name.
    pub fn name(self) -> &'static str {
        match self {
            Counterfactual::Swapped => "swapped",
            Counterfactual::Removed => "removed",
            Counterfactual::MovedAway => "moved-away",
        }
    }

    /// Column heading of reports.
    pub fn heading(self) -> String {
        match self {
            Counterfactual::Swapped => "vehicles swapped".into(),
            Counterfactual::Removed => "vehicles removed".into(),
            Counterfactual::MovedAway => format!("vehicles {MOVE_AWAY_M:.0} m away"),
        }
    }
}

/// One sample under one counterfactual.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CounterfactualSample {
    /// (JPE, APE, FDE) in metres at each horizon.
    pub errors: Vec<[f64; 3]>,
    /// Mean over persons, forecast frames and joints of ‖forecast′ − forecast‖ (m).
    pub change: f64,
    /// The same at the last horizon frame only (m).
    pub change_last: f64,
}

/// Everything measured of one sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// Index in the sample set.
    pub index: usize,
    /// The scene the sample comes from (for scene-level resampling).
    pub scene: String,
    pub flags: SampleFlags,
    /// The network's (JPE, APE, FDE) in metres at each horizon.
    pub errors: Vec<[f64; 3]>,
    /// Constant velocity's.
    pub constant_velocity: Vec<[f64; 3]>,
    /// Under each counterfactual of [`SampleRecords::counterfactuals`], in that order.
    pub counterfactuals: Vec<CounterfactualSample>,
    /// The network's predicted vehicle effect against the true one (samples of sets that
    /// know their effects, evaluated with the removed counterfactual).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effect: Option<EffectRecord>,
}

/// Counterfactual accuracy of one sample (issue 30): the predicted effect is the pelvis
/// forecast with the vehicles minus the forecast with them removed; the true effect is the
/// true pelvis minus the pelvis of the generator's replay without them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectRecord {
    /// Mean over persons and forecast frames of ‖predicted − true effect‖ (m).
    pub error: f64,
    /// The same at the last forecast frame (m).
    pub error_last: f64,
    /// Mean over persons and forecast frames of ‖true effect‖ (m): the error of a network
    /// that predicts no effect (`tbiformer`).
    pub zero_error: f64,
    /// The same at the last forecast frame (m).
    pub zero_error_last: f64,
    /// Per person at the last forecast frame: the true and the predicted effect (m).
    pub true_last: Vec<[f64; 3]>,
    pub predicted_last: Vec<[f64; 3]>,
}

/// Counterfactual accuracy over a subset (mm): the mean error of the predicted vehicle
/// effect, that of predicting none (`tbiformer`'s), and how the two go together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectAccuracy {
    pub samples: usize,
    /// Mean ‖predicted − true effect‖ over persons and forecast frames (mm).
    pub error_mm: f64,
    /// The same at the last forecast frame (mm).
    pub error_last_mm: f64,
    /// Mean ‖true effect‖: the error of predicting no effect (mm).
    pub zero_error_mm: f64,
    pub zero_error_last_mm: f64,
    /// Pearson correlation of the predicted and true effects' horizontal components (x and
    /// y pooled) at the last forecast frame; `None` when either does not vary (a network that
    /// predicts no effect).
    pub correlation_last: Option<f64>,
}

impl EffectAccuracy {
    /// Over `records`; `None` when there is none.
    pub fn of<'a>(records: impl Iterator<Item = &'a EffectRecord>) -> Option<Self> {
        let r: Vec<&EffectRecord> = records.collect();
        if r.is_empty() {
            return None;
        }
        let n = r.len() as f64;
        let mean =
            |f: &dyn Fn(&EffectRecord) -> f64| 1000.0 * r.iter().map(|e| f(e)).sum::<f64>() / n;
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for e in &r {
            for (t, p) in e.true_last.iter().zip(&e.predicted_last) {
                for a in 0..2 {
                    xs.push(p[a]);
                    ys.push(t[a]);
                }
            }
        }
        Some(EffectAccuracy {
            samples: r.len(),
            error_mm: mean(&|e| e.error),
            error_last_mm: mean(&|e| e.error_last),
            zero_error_mm: mean(&|e| e.zero_error),
            zero_error_last_mm: mean(&|e| e.zero_error_last),
            correlation_last: pearson(&xs, &ys),
        })
    }
}

/// Pearson's correlation of `x` and `y`; `None` with fewer than 3 pairs or no variance.
pub fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len() as f64;
    if x.len() < 3 {
        return None;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    (sxx > 1e-18 && syy > 1e-18).then(|| sxy / (sxx * syy).sqrt())
}

/// The counterfactual accuracy of one sample from the pelvis of the forecast `pred`, of the
/// forecast without vehicles `removed` (`[P][t_out][15][3]` each) and the true `effect`
/// (`[P][t_out][3]`).
pub fn effect_record(
    pred: &[f32],
    removed: &[f32],
    effect: &[f32],
    persons: usize,
    t_out: usize,
) -> EffectRecord {
    let (mut err, mut zero) = (0.0, 0.0);
    let (mut err_last, mut zero_last) = (0.0, 0.0);
    let (mut true_last, mut predicted_last) = (Vec::new(), Vec::new());
    for p in 0..persons {
        for h in 0..t_out {
            let at = (p * t_out + h) * POSE_VALUES; // the root joint comes first
            let predicted: [f64; 3] =
                std::array::from_fn(|a| (pred[at + a] - removed[at + a]) as f64);
            let truth: [f64; 3] = std::array::from_fn(|a| effect[(p * t_out + h) * 3 + a] as f64);
            let e = (0..3)
                .map(|a| (predicted[a] - truth[a]).powi(2))
                .sum::<f64>()
                .sqrt();
            let z = (0..3).map(|a| truth[a].powi(2)).sum::<f64>().sqrt();
            err += e;
            zero += z;
            if h + 1 == t_out {
                err_last += e;
                zero_last += z;
                true_last.push(truth);
                predicted_last.push(predicted);
            }
        }
    }
    let n = (persons * t_out).max(1) as f64;
    let np = persons.max(1) as f64;
    EffectRecord {
        error: err / n,
        error_last: err_last / np,
        zero_error: zero / n,
        zero_error_last: zero_last / np,
        true_last,
        predicted_last,
    }
}

/// Per-sample results of a reliance evaluation: what reports and paired comparisons are
/// computed from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecords {
    pub horizons: Vec<usize>,
    pub t_out: usize,
    pub fps: f64,
    pub counterfactuals: Vec<Counterfactual>,
    pub samples: Vec<SampleRecord>,
}

/// `index` → the evaluated sample whose vehicles it gets: a seeded derangement (a random
/// cyclic order), so no sample keeps its own.
fn partners(indices: &[usize]) -> Vec<usize> {
    let n = indices.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(SWAP_SEED));
    let mut out = vec![0; n];
    for (pos, &i) in order.iter().enumerate() {
        out[i] = indices[order[(pos + 1) % n]];
    }
    out
}

/// Moves every vehicle of `corners` (`[B, K, T_in, 8, 3]`) by `distance` metres
/// horizontally, away from the sample origin along the direction of its center at the last
/// observed frame (+x when it is at the origin).
pub fn move_away(corners: &mut [f32], t_in: usize, distance: f64) {
    let per_vehicle = t_in * 24;
    for veh in corners.chunks_exact_mut(per_vehicle) {
        let last = &veh[(t_in - 1) * 24..];
        let (mut cx, mut cy) = (0.0f64, 0.0f64);
        for c in last.chunks_exact(3) {
            cx += c[0] as f64 / 8.0;
            cy += c[1] as f64 / 8.0;
        }
        let n = cx.hypot(cy);
        let (ux, uy) = if n > 1e-9 {
            (cx / n, cy / n)
        } else {
            (1.0, 0.0)
        };
        for c in veh.chunks_exact_mut(3) {
            c[0] = (c[0] as f64 + ux * distance) as f32;
            c[1] = (c[1] as f64 + uy * distance) as f32;
        }
    }
}

/// The windows `w` with their vehicles changed by `kind`. For [`Counterfactual::Swapped`],
/// sample `s` gets the vehicles of sample `s` of `partners` as they are stored, i.e.
/// relative to the partner's own group origin, so each vehicle keeps where it was relative
/// to the pedestrians it was observed with.
///
/// # Panics
/// If `kind` is `Swapped` and `partners` is `None` or has another batch size or K.
pub fn counterfactual(
    kind: Counterfactual,
    w: &SplitWindows,
    partners: Option<&SplitWindows>,
) -> SplitWindows {
    let mut cf = w.clone();
    let t_in = w.observed.len() / (w.batch * w.persons * POSE_VALUES).max(1);
    match kind {
        Counterfactual::Swapped => {
            let p = partners.expect("swapping needs the partner windows");
            assert_eq!(
                (p.batch, p.vehicles),
                (w.batch, w.vehicles),
                "same batch and K"
            );
            cf.corners = p.corners.clone();
        }
        Counterfactual::Removed => {
            cf.vehicles = 0;
            cf.corners.clear();
        }
        Counterfactual::MovedAway => move_away(&mut cf.corners, t_in, MOVE_AWAY_M),
    }
    cf
}

/// Mean distance (m) between two `[P][T_out][15][3]` forecasts over every joint, and at
/// forecast frame `last` (1-based) only.
fn forecast_change(a: &[f32], b: &[f32], t_out: usize, last: usize) -> (f64, f64) {
    let dist = |i: usize| {
        let d: f64 = (0..3)
            .map(|k| (a[i * 3 + k] as f64 - b[i * 3 + k] as f64).powi(2))
            .sum();
        d.sqrt()
    };
    let joints = a.len() / 3;
    let all = (0..joints).map(dist).sum::<f64>() / joints as f64;
    let per_frame = 15;
    let persons = joints / (t_out * per_frame);
    let mut at = 0.0;
    for p in 0..persons {
        let first = (p * t_out + last - 1) * per_frame;
        at += (first..first + per_frame).map(dist).sum::<f64>();
    }
    (all, at / (persons * per_frame) as f64)
}

/// Evaluates `model` on the samples at `indices` of `set`, factually and under each
/// counterfactual, at the 1-based `horizons`, in batches of `batch_size` on `device` (no
/// autodiff). The swap needs at least two samples; with one it is left out.
pub fn evaluate_reliance(
    model: &VehPoseModel,
    set: &SampleSet,
    indices: &[usize],
    horizons: &[usize],
    batch_size: usize,
    device: &Device,
) -> Result<SampleRecords> {
    let mut quiet = |_: usize| {};
    evaluate_reliance_with_progress(
        model, set, indices, horizons, batch_size, device, &mut quiet,
    )
}

/// [`evaluate_reliance`], calling `progress` with the number of samples of each batch done.
pub fn evaluate_reliance_with_progress(
    model: &VehPoseModel,
    set: &SampleSet,
    indices: &[usize],
    horizons: &[usize],
    batch_size: usize,
    device: &Device,
    progress: &mut dyn FnMut(usize),
) -> Result<SampleRecords> {
    let cfg = model.config();
    let protocol = &set.index().protocol;
    let (t_in, t_out, fps) = (cfg.t_in, cfg.t_out, protocol.fps);
    MetricAccumulator::new(horizons, t_out, fps)?; // checks the horizons
    let kinds: Vec<Counterfactual> = Counterfactual::ALL
        .into_iter()
        .filter(|&c| c != Counterfactual::Swapped || indices.len() >= 2)
        .collect();
    let partner = partners(indices);
    let position: std::collections::HashMap<usize, usize> =
        indices.iter().enumerate().map(|(p, &i)| (i, p)).collect();
    let last = *horizons.last().expect("checked: not empty");
    let mut samples = Vec::with_capacity(indices.len());
    for chunk in indices.chunks(batch_size.max(1)) {
        let w = SplitWindows::from_batch(&set.batch(chunk)?, t_in, t_out);
        let p = w.persons;
        let factual = forecast_windows(model, &w, device, set.dir())?;
        let mut changed = Vec::with_capacity(kinds.len());
        let swapped_with = if kinds.contains(&Counterfactual::Swapped) {
            let others: Vec<usize> = chunk.iter().map(|i| partner[position[i]]).collect();
            Some(SplitWindows::from_batch(&set.batch(&others)?, t_in, t_out))
        } else {
            None
        };
        for &kind in &kinds {
            let cf = counterfactual(kind, &w, swapped_with.as_ref());
            changed.push(forecast_windows(model, &cf, device, set.dir())?);
        }
        let per_track = t_out * POSE_VALUES;
        let (po, pc) = (p * t_in * POSE_VALUES, w.vehicles * t_in * CORNER_VALUES);
        for (s, &index) in chunk.iter().enumerate() {
            let truth = &w.future[s * p * per_track..(s + 1) * p * per_track];
            let observed = &w.observed[s * po..(s + 1) * po];
            let pred = &factual[s * p * per_track..(s + 1) * p * per_track];
            if let Some(bad) = pred.iter().position(|v| !v.is_finite()) {
                return Err(Error::input(
                    set.dir(),
                    format!("sample {index}"),
                    format!("the forecast holds a non-finite value at position {bad}"),
                ));
            }
            let cv = constant_velocity(observed, p, t_in, t_out);
            let counterfactuals = changed
                .iter()
                .map(|f| {
                    let alt = &f[s * p * per_track..(s + 1) * p * per_track];
                    let (change, change_last) = forecast_change(alt, pred, t_out, last);
                    CounterfactualSample {
                        errors: sample_errors(alt, truth, p, t_out, horizons),
                        change,
                        change_last,
                    }
                })
                .collect();
            let known = set
                .vehicle_effect(index)?
                .filter(|_| set.effect_frames() == t_out);
            let removed = kinds.iter().position(|&k| k == Counterfactual::Removed);
            let effect = match (&known, removed) {
                (Some(e), Some(k)) => Some(effect_record(
                    pred,
                    &changed[k][s * p * per_track..(s + 1) * p * per_track],
                    e,
                    p,
                    t_out,
                )),
                _ => None,
            };
            samples.push(SampleRecord {
                index,
                scene: set.key(index)?.scene,
                flags: sample_flags(
                    observed,
                    truth,
                    &w.corners[s * pc..(s + 1) * pc],
                    known.as_deref(),
                    p,
                    t_in,
                    t_out,
                    fps,
                ),
                effect,
                errors: sample_errors(pred, truth, p, t_out, horizons),
                constant_velocity: sample_errors(&cv, truth, p, t_out, horizons),
                counterfactuals,
            });
        }
        progress(chunk.len());
    }
    Ok(SampleRecords {
        horizons: horizons.to_vec(),
        t_out,
        fps,
        counterfactuals: kinds,
        samples,
    })
}

/// One counterfactual over one subset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CounterfactualReport {
    pub counterfactual: Counterfactual,
    /// The network's metrics with the changed vehicles.
    pub metrics: MetricReport,
    /// Mean forecast change over every joint and frame (mm).
    pub change_mm: f64,
    /// Mean forecast change at the last horizon (mm).
    pub change_last_mm: f64,
}

/// One subset of a reliance report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubsetReport {
    pub subset: Subset,
    pub samples: usize,
    /// How many of them are also in the speed-change subset.
    #[serde(default)]
    pub speed_change: usize,
    pub model: MetricReport,
    pub constant_velocity: MetricReport,
    pub counterfactuals: Vec<CounterfactualReport>,
    /// Counterfactual accuracy, where the samples know their vehicle effects.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effect: Option<EffectAccuracy>,
}

/// The reliance report of one evaluation: per subset, the metrics and each counterfactual.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelianceReport {
    pub subsets: Vec<SubsetReport>,
}

/// A metric report of per-sample errors (metres) at `horizons`.
pub fn report_of<'a>(
    errors: impl Iterator<Item = &'a [[f64; 3]]>,
    horizons: &[usize],
    t_out: usize,
    fps: f64,
) -> MetricReport {
    let mut acc = MetricAccumulator::new(horizons, t_out, fps).expect("horizons checked");
    for e in errors {
        acc.add_errors(e);
    }
    acc.report()
}

impl SampleRecords {
    /// The reliance report: every subset of [`Subset::ALL`] that holds a sample.
    pub fn report(&self) -> RelianceReport {
        let subsets = Subset::ALL
            .into_iter()
            .filter_map(|subset| {
                let members: Vec<&SampleRecord> = self
                    .samples
                    .iter()
                    .filter(|r| subset.contains(&r.flags))
                    .collect();
                if members.is_empty() {
                    return None;
                }
                let n = members.len() as f64;
                let rep = |e: &dyn Fn(&SampleRecord) -> &[[f64; 3]]| {
                    report_of(
                        members.iter().map(|r| e(r)),
                        &self.horizons,
                        self.t_out,
                        self.fps,
                    )
                };
                let counterfactuals = self
                    .counterfactuals
                    .iter()
                    .enumerate()
                    .map(|(k, &counterfactual)| CounterfactualReport {
                        counterfactual,
                        metrics: rep(&|r| &r.counterfactuals[k].errors),
                        change_mm: 1000.0
                            * members
                                .iter()
                                .map(|r| r.counterfactuals[k].change)
                                .sum::<f64>()
                            / n,
                        change_last_mm: 1000.0
                            * members
                                .iter()
                                .map(|r| r.counterfactuals[k].change_last)
                                .sum::<f64>()
                            / n,
                    })
                    .collect();
                Some(SubsetReport {
                    subset,
                    samples: members.len(),
                    speed_change: members.iter().filter(|r| r.flags.speed_change).count(),
                    model: rep(&|r| &r.errors),
                    constant_velocity: rep(&|r| &r.constant_velocity),
                    counterfactuals,
                    effect: EffectAccuracy::of(members.iter().filter_map(|r| r.effect.as_ref())),
                })
            })
            .collect();
        RelianceReport { subsets }
    }
}

impl RelianceReport {
    /// The mean forecast change (mm) under `kind` over all samples, if measured.
    pub fn change_mm(&self, kind: Counterfactual) -> Option<f64> {
        let all = self.subsets.iter().find(|s| s.subset == Subset::All)?;
        all.counterfactuals
            .iter()
            .find(|c| c.counterfactual == kind)
            .map(|c| c.change_mm)
    }

    /// Whether the forecasts barely move when the vehicles are swapped (or removed, when
    /// there was nothing to swap with).
    pub fn ignores_vehicles(&self) -> bool {
        self.change_mm(Counterfactual::Swapped)
            .or_else(|| self.change_mm(Counterfactual::Removed))
            .is_some_and(|c| c < IGNORES_VEHICLES_MM)
    }

    /// Markdown: one row per subset; the network's JPE at the last horizon, constant
    /// velocity's, and per counterfactual the JPE and how far the forecasts moved; then a
    /// one-line verdict.
    pub fn markdown(&self, title: &str) -> String {
        let Some(first) = self.subsets.first() else {
            return String::new();
        };
        let last = first.model.horizons.last().map_or(0.0, |h| h.seconds);
        let jpe_last = |r: &MetricReport| r.horizons.last().map_or(f64::NAN, |h| h.jpe);
        let mut head = vec![
            "subset".to_string(),
            "samples".into(),
            format!("JPE {last:.1}s"),
            format!("constant velocity JPE {last:.1}s"),
        ];
        for c in &first.counterfactuals {
            head.push(format!("{}: JPE {last:.1}s", c.counterfactual.heading()));
            head.push(format!(
                "{}: forecasts moved (mm)",
                c.counterfactual.heading()
            ));
        }
        let mut out = format!(
            "### {title}\n\n| {} |\n|{}\n",
            head.join(" | "),
            " --- |".repeat(head.len())
        );
        for s in &self.subsets {
            let base = jpe_last(&s.model);
            out.push_str(&format!(
                "| {} | {} | {base:.1} | {:.1} |",
                s.subset.name(),
                s.samples,
                jpe_last(&s.constant_velocity)
            ));
            for c in &s.counterfactuals {
                let v = jpe_last(&c.metrics);
                out.push_str(&format!(
                    " {v:.1} ({:+.1} %) | {:.2} |",
                    100.0 * (v - base) / base,
                    c.change_mm
                ));
            }
            out.push('\n');
        }
        out.push('\n');
        for s in &self.subsets {
            out.push_str(&format!(
                "- {}: {}\n",
                s.subset.name(),
                s.subset.description()
            ));
        }
        if self.subsets.iter().any(|s| s.effect.is_some()) {
            out.push_str(
                "\nCounterfactual accuracy (the network's predicted vehicle effect — its pelvis \
                 forecast with the vehicles minus without — against the generator's true \
                 effect; predicting none is `tbiformer`'s baseline):\n\n| subset | samples | \
                 effect error (mm) | at the last horizon (mm) | no-effect baseline at the \
                 last horizon (mm) | correlation at the last horizon |\n| --- | --- | --- | \
                 --- | --- | --- |\n",
            );
            for s in &self.subsets {
                if let Some(e) = &s.effect {
                    out.push_str(&format!(
                        "| {} | {} | {:.1} | {:.1} | {:.1} | {} |\n",
                        s.subset.name(),
                        e.samples,
                        e.error_mm,
                        e.error_last_mm,
                        e.zero_error_last_mm,
                        e.correlation_last
                            .map_or("–".to_string(), |c| format!("{c:.2}"))
                    ));
                }
            }
        } else {
            out.push_str(
                "\nNo vehicle effects are known for these samples (only synthetic scenes carry \
                 them), so there are no vehicle-caused and vehicle-free subsets and no \
                 counterfactual accuracy.\n",
            );
        }
        match self.change_mm(Counterfactual::Swapped) {
            Some(c) if self.ignores_vehicles() => out.push_str(&format!(
                "\n**This network ignores its vehicles**: its forecasts move by {c:.3} mm on \
                 average when every sample gets another sample's vehicles.\n"
            )),
            Some(c) => out.push_str(&format!(
                "\nThe forecasts move by {c:.1} mm on average when every sample gets another \
                 sample's vehicles.\n"
            )),
            None => {}
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partners_are_a_derangement_of_the_evaluated_samples() {
        let idx: Vec<usize> = (10..30).collect();
        let p = partners(&idx);
        assert_eq!(p.len(), idx.len());
        for (pos, &i) in idx.iter().enumerate() {
            assert_ne!(p[pos], i, "a sample keeps its own vehicles");
            assert!(idx.contains(&p[pos]));
        }
        let mut sorted = p.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, idx, "each sample's vehicles are given exactly once");
        assert_eq!(p, partners(&idx), "deterministic");
    }

    /// The predicted effect is the pelvis forecast with minus without the vehicles; against
    /// the true effect its error, the no-effect baseline and the correlation follow.
    #[test]
    fn counterfactual_accuracy_of_a_network_that_predicts_half_the_effect() {
        let (persons, t_out) = (1, 2);
        let mut pred = vec![0.0f32; persons * t_out * POSE_VALUES];
        let removed = pred.clone();
        let effect = [0.2f32, 0.0, 0.0, 0.4, 0.0, 0.0];
        // The root of each forecast frame: half the true effect along x.
        pred[0] = 0.1;
        pred[POSE_VALUES] = 0.2;
        let r = effect_record(&pred, &removed, &effect, persons, t_out);
        assert!(
            (r.error - 0.15).abs() < 1e-6 && (r.error_last - 0.2).abs() < 1e-6,
            "{r:?}"
        );
        assert!((r.zero_error - 0.3).abs() < 1e-6 && (r.zero_error_last - 0.4).abs() < 1e-6);
        assert!((r.predicted_last[0][0] - 0.2).abs() < 1e-6);
        let acc = EffectAccuracy::of([r.clone(), r].iter()).unwrap();
        assert_eq!(acc.samples, 2);
        assert!((acc.error_last_mm - 200.0).abs() < 1e-3);
        // x and y pooled: (0.2, 0) against (0.4, 0) twice — perfectly correlated.
        assert!((acc.correlation_last.unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(
            pearson(&[0.0; 4], &[1.0, 2.0, 3.0, 4.0]),
            None,
            "no variance"
        );
    }

    #[test]
    fn moving_away_keeps_shape_and_motion() {
        let t_in = 2;
        // One box centred at (3, 4) at the last frame, (2, 4) at the first.
        let mut c = Vec::new();
        for cx in [2.0f32, 3.0] {
            for k in 0..8 {
                c.extend([cx + (k % 2) as f32, 4.0 + (k / 4) as f32 * 0.5, k as f32]);
            }
        }
        let before = c.clone();
        // The center of the last frame is (3.5, 4.25) with this layout.
        let (cx, cy) = (3.5f64, 4.25f64);
        move_away(&mut c, t_in, 10.0);
        let n = cx.hypot(cy);
        for (a, b) in before.chunks(3).zip(c.chunks(3)) {
            assert!(((b[0] - a[0]) as f64 - 10.0 * cx / n).abs() < 1e-4);
            assert!(((b[1] - a[1]) as f64 - 10.0 * cy / n).abs() < 1e-4);
            assert_eq!(a[2], b[2]);
        }
    }
}
