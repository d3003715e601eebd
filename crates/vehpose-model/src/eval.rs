//! The paper's evaluation protocol (§4.3, SPEC §7) on a sample set — the model's JPE, APE
//! and FDE at the horizon frames, always beside the zero- and constant-velocity baselines on
//! the same samples — and forecasting for observed windows given by other programs.

use burn::prelude::*;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use vehpose_data::geometry::CORNER_VALUES;
use vehpose_data::metrics::{
    MetricAccumulator, MetricReport, RegisteredMetric, constant_velocity, zero_velocity,
};
use vehpose_data::samples::SampleSet;
use vehpose_data::skeleton::{NUM_JOINTS, POSE_VALUES, ROOT};

use crate::batch::Batch;
use crate::encoding::IdentityRule;
use crate::error::{Error, Result};
use crate::model::{VehPoseModel, mpjpe_displacement_loss};
use crate::train::SplitWindows;

/// A model's metrics and the two baselines' on the same samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Samples evaluated.
    pub samples: usize,
    /// Mean MPJPE of the predicted displacements (the training loss), metres.
    pub loss: f64,
    /// The network.
    pub model: MetricReport,
    /// Repeat the last observed pose.
    pub zero_velocity: MetricReport,
    /// Carry the last observed displacement on.
    pub constant_velocity: MetricReport,
    /// The pedestrian–vehicle risk flag of the network's and constant velocity's forecasts
    /// against the truth's (samples with vehicles only; absent in reports written before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub risk: Option<vehpose_data::risk::RiskEvaluation>,
}

/// Refuses poses of another skeleton than the network's: its body parts and facing joints
/// would be other joints, and the forecasts silently wrong.
pub(crate) fn check_skeleton(
    cfg: &crate::config::ModelConfig,
    skeleton: vehpose_data::Skeleton,
    source: &std::path::Path,
) -> Result<()> {
    if skeleton == cfg.skeleton {
        return Ok(());
    }
    Err(Error::config(
        source,
        format!(
            "its poses are in the {skeleton} skeleton, but the network was trained on the {} \
             skeleton (one run reads one skeleton; train a run on samples of this one)",
            cfg.skeleton
        ),
    ))
}

/// Runs `model` (on a device without autodiff, e.g. `model.valid()`) over the samples at
/// `indices` of `set` in batches of `batch_size`, with identities in input order, and scores
/// its forecasts and the baselines at the 1-based `horizons` of the set's protocol.
pub fn evaluate(
    model: &VehPoseModel,
    set: &SampleSet,
    indices: &[usize],
    horizons: &[usize],
    batch_size: usize,
    device: &Device,
) -> Result<Evaluation> {
    evaluate_with(model, set, indices, horizons, batch_size, &[], device)
}

/// [`evaluate`] scoring the registered `metrics` too, for the network and both baselines
/// (their means land in each [`MetricReport`]'s `extra`).
pub fn evaluate_with(
    model: &VehPoseModel,
    set: &SampleSet,
    indices: &[usize],
    horizons: &[usize],
    batch_size: usize,
    metrics: &[RegisteredMetric],
    device: &Device,
) -> Result<Evaluation> {
    let mut quiet = |_: usize| {};
    evaluate_with_progress(
        model, set, indices, horizons, batch_size, metrics, device, &mut quiet,
    )
}

/// [`evaluate_with`], calling `progress` with the number of samples of each batch done.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_with_progress(
    model: &VehPoseModel,
    set: &SampleSet,
    indices: &[usize],
    horizons: &[usize],
    batch_size: usize,
    metrics: &[RegisteredMetric],
    device: &Device,
    progress: &mut dyn FnMut(usize),
) -> Result<Evaluation> {
    let cfg = model.config();
    check_skeleton(cfg, set.skeleton(), set.dir())?;
    let protocol = &set.index().protocol;
    let (t_in, t_out) = (cfg.t_in, cfg.t_out);
    if protocol.t_in != t_in || protocol.t_out != t_out {
        return Err(Error::config(
            set.dir(),
            format!(
                "the samples are {} → {} frames but the model was built for {t_in} → {t_out}",
                protocol.t_in, protocol.t_out
            ),
        ));
    }
    let new_acc = || {
        metrics.iter().try_fold(
            MetricAccumulator::new(horizons, t_out, protocol.fps)?,
            |acc, m| acc.with_metric(m.clone()),
        )
    };
    let (mut acc, mut zero, mut cv) = (new_acc()?, new_acc()?, new_acc()?);
    let mut loss_sum = 0.0;
    let per_track = t_out * NUM_JOINTS * 3;
    let mut risk = vehpose_data::risk::RiskEvaluation {
        margin_m: vehpose_data::risk::MARGIN_M,
        ..Default::default()
    };
    for chunk in indices.chunks(batch_size.max(1)) {
        let sample_batch = set.batch(chunk)?;
        let windows = SplitWindows::from_batch(&sample_batch, t_in, t_out);
        let p = windows.persons;
        let batch = Batch::prepare::<ChaCha8Rng>(
            cfg,
            &windows.raw(true),
            &mut IdentityRule::Ordered,
            device,
        );
        let pred = model.forward(&batch);
        let target = batch.target_displacements.clone().expect("future given");
        let loss: f32 = mpjpe_displacement_loss(pred.displacements, target).into_scalar();
        loss_sum += loss as f64 * chunk.len() as f64;
        let positions: Vec<f32> = pred
            .positions
            .into_data()
            .try_into_vec::<f32>()
            .map_err(|e| Error::weights(set.dir(), format!("prediction: {e:?}")))?;
        let obs_len = p * t_in * NUM_JOINTS * 3;
        for s in 0..chunk.len() {
            let truth = &windows.future[s * p * per_track..(s + 1) * p * per_track];
            let observed = &windows.observed[s * obs_len..(s + 1) * obs_len];
            let record = |e: vehpose_data::Error| {
                Error::input(set.dir(), format!("sample {}", chunk[s]), format!("{e}"))
            };
            acc.add(
                &positions[s * p * per_track..(s + 1) * p * per_track],
                truth,
                p,
            )
            .map_err(record)?;
            zero.add(&zero_velocity(observed, p, t_in, t_out), truth, p)
                .map_err(record)?;
            let cv_forecast = constant_velocity(observed, p, t_in, t_out);
            cv.add(&cv_forecast, truth, p).map_err(record)?;
            let k = sample_batch.condition.k;
            let corners = &sample_batch.corners[s * k * (t_in + t_out) * CORNER_VALUES..]
                [..k * (t_in + t_out) * CORNER_VALUES];
            let model_forecast = &positions[s * p * per_track..(s + 1) * p * per_track];
            add_risk(
                &mut risk,
                corners,
                truth,
                model_forecast,
                &cv_forecast,
                p,
                t_in,
                t_out,
                protocol.fps,
            );
        }
        progress(chunk.len());
    }
    let n = indices.len();
    Ok(Evaluation {
        samples: n,
        loss: if n > 0 { loss_sum / n as f64 } else { 0.0 },
        model: acc.report(),
        zero_velocity: zero.report(),
        constant_velocity: cv.report(),
        risk: (risk.pairs > 0).then_some(risk),
    })
}

/// Adds one sample's (vehicle) pairs to `risk`: the truth's least body–box distance over the
/// future against the model's and constant velocity's, whose boxes are extrapolated from the
/// last two observed frames. Flat buffers: `corners` `[K][T_in + T_out][8][3]`, the poses
/// `[P][T_out][15][3]`.
#[allow(clippy::too_many_arguments)]
fn add_risk(
    risk: &mut vehpose_data::risk::RiskEvaluation,
    corners: &[f32],
    truth: &[f32],
    model: &[f32],
    cv: &[f32],
    p: usize,
    t_in: usize,
    t_out: usize,
    fps: f64,
) {
    use vehpose_data::risk::{box_from_corners, closest_approach, extrapolate};
    let t = t_in + t_out;
    let poses = |flat: &[f32]| -> Vec<Vec<vehpose_data::Pose>> {
        flat.chunks_exact(t_out * NUM_JOINTS * 3)
            .take(p)
            .map(|track| {
                track
                    .chunks_exact(NUM_JOINTS * 3)
                    .map(|q| std::array::from_fn(|j| std::array::from_fn(|a| q[3 * j + a] as f64)))
                    .collect()
            })
            .collect()
    };
    let (truth, model, cv) = (poses(truth), poses(model), poses(cv));
    let least = |bodies: &[Vec<vehpose_data::Pose>], boxes: &[vehpose_data::VehicleBox]| {
        bodies
            .iter()
            .filter_map(|b| closest_approach(b, boxes))
            .map(|a| a.distance_m)
            .fold(f64::INFINITY, f64::min)
    };
    for track in corners.chunks_exact(t * CORNER_VALUES) {
        let boxes: Vec<vehpose_data::VehicleBox> = track
            .chunks_exact(CORNER_VALUES)
            .map(|c| {
                box_from_corners(&std::array::from_fn(|k| {
                    std::array::from_fn(|a| c[3 * k + a] as f64)
                }))
            })
            .collect();
        let (prev, last) = (boxes[t_in - 2], boxes[t_in - 1]);
        let ahead: Vec<vehpose_data::VehicleBox> = (1..=t_out)
            .map(|f| extrapolate(&prev, &last, 1.0 / fps, f as f64 / fps))
            .collect();
        let flagged = least(&truth, &boxes[t_in..]) < risk.margin_m;
        risk.pairs += 1;
        risk.truth_flagged += usize::from(flagged);
        risk.model
            .add(least(&model, &ahead) < risk.margin_m, flagged);
        risk.constant_velocity
            .add(least(&cv, &ahead) < risk.margin_m, flagged);
    }
}

/// The model's forecasts `[B, P, T_out, 15, 3]` (flat) of one batch of observed windows
/// (the future, if any, is ignored), identities in input order. `source` names the input in
/// errors.
pub fn forecast_windows(
    model: &VehPoseModel,
    windows: &SplitWindows,
    device: &Device,
    source: &std::path::Path,
) -> Result<Vec<f32>> {
    let batch = Batch::prepare::<ChaCha8Rng>(
        model.config(),
        &windows.raw(false),
        &mut IdentityRule::Ordered,
        device,
    );
    model
        .forward(&batch)
        .positions
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| Error::weights(source, format!("prediction: {e:?}")))
}

/// The model's forecasts of the samples at `indices` (normalised sample coordinates):
/// one `[P][T_out][15][3]` vector per sample, with identities in input order.
pub fn forecast_samples(
    model: &VehPoseModel,
    set: &SampleSet,
    indices: &[usize],
    batch_size: usize,
    device: &Device,
) -> Result<Vec<Vec<f32>>> {
    let cfg = model.config();
    let mut out = Vec::with_capacity(indices.len());
    for chunk in indices.chunks(batch_size.max(1)) {
        let windows = SplitWindows::from_batch(&set.batch(chunk)?, cfg.t_in, cfg.t_out);
        let positions = forecast_windows(model, &windows, device, set.dir())?;
        let per = positions.len() / chunk.len();
        out.extend(positions.chunks_exact(per).map(<[f32]>::to_vec));
    }
    Ok(out)
}

/// Horizon frames every 0.2 s up to 1.0 s (or the end of the forecast) at `fps`: the
/// horizons Table 3 of the paper averages over.
pub fn every_fifth_of_a_second(fps: f64, t_out: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (1..=5)
        .map(|i| ((i as f64 * 0.2 * fps).round() as usize).clamp(1, t_out))
        .collect();
    v.dedup();
    v
}

/// Markdown table of an evaluation: one row per method, JPE / APE / FDE (mm) at each horizon
/// and overall; the best value of each column in bold.
pub fn evaluation_markdown(title: &str, rows: &[(&str, &MetricReport)]) -> String {
    let Some((_, first)) = rows.first() else {
        return String::new();
    };
    let mut head = vec!["method".to_string()];
    let mut cols: Vec<Vec<f64>> = Vec::new();
    for (i, h) in first.horizons.iter().enumerate() {
        for (m, name) in ["JPE", "APE", "FDE"].iter().enumerate() {
            head.push(format!("{name} {:.1}s", h.seconds));
            cols.push(
                rows.iter()
                    .map(|(_, r)| {
                        let x = &r.horizons[i];
                        [x.jpe, x.ape, x.fde][m]
                    })
                    .collect(),
            );
        }
    }
    for (m, name) in ["JPE", "APE", "FDE"].iter().enumerate() {
        head.push(format!("{name} overall"));
        cols.push(
            rows.iter()
                .map(|(_, r)| [r.overall.jpe, r.overall.ape, r.overall.fde][m])
                .collect(),
        );
    }
    for e in &first.extra {
        let value =
            |r: &MetricReport, at: &dyn Fn(&vehpose_data::metrics::ExtraMetricReport) -> f64| {
                r.extra
                    .iter()
                    .find(|x| x.name == e.name)
                    .map_or(f64::NAN, at)
            };
        for (i, h) in first.horizons.iter().enumerate() {
            head.push(format!("{} {:.1}s", e.name, h.seconds));
            cols.push(
                rows.iter()
                    .map(|(_, r)| value(r, &|x| x.horizons[i]))
                    .collect(),
            );
        }
        head.push(format!("{} overall", e.name));
        cols.push(rows.iter().map(|(_, r)| value(r, &|x| x.overall)).collect());
    }
    let mut out = format!(
        "### {title}\n\n| {} |\n|{}\n",
        head.join(" | "),
        " --- |".repeat(head.len())
    );
    for (r, (name, _)) in rows.iter().enumerate() {
        out.push_str(&format!("| {name} |"));
        for col in &cols {
            let best = col.iter().cloned().fold(f64::INFINITY, f64::min);
            let v = col[r];
            if v == best {
                out.push_str(&format!(" **{v:.1}** |"));
            } else {
                out.push_str(&format!(" {v:.1} |"));
            }
        }
        out.push('\n');
    }
    out
}

/// The largest distance (m) of a window's origin from the world origin that `forecast`
/// accepts (Earth-centred coordinates are within 6.4e6 m).
pub const MAX_COORDINATE_M: f64 = 1e7;

/// The largest distance (m) of any joint or corner from its window's origin that
/// `forecast` accepts (the samples' groups span 18 m, their vehicles 15 m more).
pub const MAX_SPREAD_M: f64 = 1e4;

/// Windows forecast in one network pass.
const FORECAST_BATCH: usize = 64;

/// The mean root of a window's pedestrians at its last observed frame.
fn group_origin(w: &ObservedWindow, t_in: usize) -> [f64; 3] {
    let p = w.pedestrians.len() as f64;
    let mut o = [0.0; 3];
    for ped in &w.pedestrians {
        for (a, v) in o.iter_mut().zip(ped[t_in - 1][ROOT]) {
            *a += v / p;
        }
    }
    o
}

/// A forecast of one window: `[P][T_out]` poses in world coordinates.
pub type Forecast = Vec<Vec<[[f64; 3]; NUM_JOINTS]>>;

/// One observed window in world coordinates, as another program gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservedWindow {
    /// `[P][T_in][15][3]`, metres, z up, joints in the run's skeleton's order.
    pub pedestrians: Vec<Vec<[[f64; 3]; NUM_JOINTS]>>,
    /// `[K][T_in][8][3]` box corners in the Waymo order (may be empty).
    #[serde(default)]
    pub vehicles: Vec<Vec<[[f64; 3]; 8]>>,
}

/// Forecasts `[P][T_out][15][3]` (world coordinates) for each window. Each window is
/// normalised as the samples are (the mean root of its pedestrians at the last observed frame
/// moved to the origin), forecast, and moved back. Windows with the same numbers of
/// pedestrians and vehicles are batched together; the order of the output is the input's.
pub fn forecast(
    model: &VehPoseModel,
    windows: &[ObservedWindow],
    source: &std::path::Path,
    device: &Device,
) -> Result<Vec<Forecast>> {
    let cfg = model.config();
    let t_in = cfg.t_in;
    let mut out = vec![Vec::new(); windows.len()];
    let mut by_shape: std::collections::BTreeMap<(usize, usize), Vec<usize>> = Default::default();
    for (i, w) in windows.iter().enumerate() {
        check_window(i, w, t_in, source)?;
        by_shape
            .entry((w.pedestrians.len(), w.vehicles.len()))
            .or_default()
            .push(i);
    }
    // Bounded batches: the network's memory does not grow with the number of windows.
    for (shape, members) in by_shape {
        for chunk in members.chunks(FORECAST_BATCH) {
            forecast_batch(model, windows, shape, chunk, source, device, &mut out)?;
        }
    }
    Ok(out)
}

/// Every joint and corner of a window.
fn window_points(w: &ObservedWindow) -> impl Iterator<Item = &[f64; 3]> {
    let joints = w.pedestrians.iter().flatten().flatten();
    joints.chain(w.vehicles.iter().flatten().flatten())
}

/// Refuses window `i` when it cannot be forecast: no pedestrian, a track of another length
/// than `t_in`, a non-finite coordinate, or coordinates no street holds.
fn check_window(i: usize, w: &ObservedWindow, t_in: usize, source: &std::path::Path) -> Result<()> {
    let bad = |m: String| Err(Error::input(source, format!("window {i}"), m));
    if w.pedestrians.is_empty() {
        return bad("has no pedestrian".into());
    }
    if let Some(p) = w.pedestrians.iter().position(|p| p.len() != t_in) {
        return bad(format!(
            "pedestrian {p} has {} frames, the model observes {t_in}",
            w.pedestrians[p].len()
        ));
    }
    if let Some(k) = w.vehicles.iter().position(|v| v.len() != t_in) {
        return bad(format!(
            "vehicle {k} has {} frames, the model observes {t_in}",
            w.vehicles[k].len()
        ));
    }
    let finite = window_points(w).flatten().all(|v| v.is_finite());
    if !finite {
        return bad("holds a NaN or infinite coordinate".into());
    }
    // Coordinates a street can hold: the origin within MAX_COORDINATE_M, everything
    // within MAX_SPREAD_M of the group (1e200 gave forecasts of `null` with exit 0).
    let o = group_origin(w, t_in);
    if let Some(v) = o.iter().find(|v| v.abs() > MAX_COORDINATE_M) {
        return bad(format!(
            "its pedestrians are {v} m from the origin; coordinates beyond \
             {MAX_COORDINATE_M} m are not a street's"
        ));
    }
    let spread = window_points(w)
        .flat_map(|c| (0..3).map(move |a| (c[a] - o[a]).abs()))
        .fold(0.0f64, f64::max);
    if spread > MAX_SPREAD_M {
        return bad(format!(
            "a joint or corner lies {spread:.0} m from its pedestrians' mean root; a \
             window spans at most {MAX_SPREAD_M} m"
        ));
    }
    Ok(())
}

/// Forecasts the windows `members` (all of `p` pedestrians and `k` vehicles) as one batch,
/// each normalised to its group origin and moved back, into `out`.
fn forecast_batch(
    model: &VehPoseModel,
    windows: &[ObservedWindow],
    (p, k): (usize, usize),
    members: &[usize],
    source: &std::path::Path,
    device: &Device,
    out: &mut [Forecast],
) -> Result<()> {
    let cfg = model.config();
    let (t_in, t_out) = (cfg.t_in, cfg.t_out);
    let mut observed = Vec::with_capacity(members.len() * p * t_in * POSE_VALUES);
    let mut corners = Vec::with_capacity(members.len() * k * t_in * 24);
    let mut offsets = Vec::with_capacity(members.len());
    for &i in members {
        let w = &windows[i];
        let o = group_origin(w, t_in);
        offsets.push(o);
        for ped in &w.pedestrians {
            observed.extend(
                ped.iter()
                    .flatten()
                    .flat_map(|j| (0..3).map(move |a| (j[a] - o[a]) as f32)),
            );
        }
        for veh in &w.vehicles {
            corners.extend(
                veh.iter()
                    .flatten()
                    .flat_map(|c| (0..3).map(move |a| (c[a] - o[a]) as f32)),
            );
        }
    }
    let raw = crate::batch::RawBatch {
        batch: members.len(),
        persons: p,
        vehicles: k,
        pedestrians: &observed,
        boxes: &corners,
        future: None,
        frame_jitter: &[],
    };
    let batch = Batch::prepare::<ChaCha8Rng>(cfg, &raw, &mut IdentityRule::Ordered, device);
    let positions: Vec<f32> = model
        .forward(&batch)
        .positions
        .into_data()
        .try_into_vec::<f32>()
        .map_err(|e| Error::weights(source, format!("prediction: {e:?}")))?;
    let per_window = p * t_out * POSE_VALUES;
    for (s, &i) in members.iter().enumerate() {
        let o = offsets[s];
        let v = &positions[s * per_window..(s + 1) * per_window];
        if !v.iter().all(|x| x.is_finite()) {
            return Err(Error::input(
                source,
                format!("window {i}"),
                "its forecast is not finite (a NaN or infinity in the network's output)",
            ));
        }
        out[i] = (0..p)
            .map(|pp| {
                (0..t_out)
                    .map(|t| {
                        std::array::from_fn(|j| {
                            std::array::from_fn(|a| {
                                v[((pp * t_out + t) * NUM_JOINTS + j) * 3 + a] as f64 + o[a]
                            })
                        })
                    })
                    .collect()
            })
            .collect();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table3_horizons_are_every_fifth_of_a_second() {
        assert_eq!(every_fifth_of_a_second(25.0, 25), vec![5, 10, 15, 20, 25]);
        assert_eq!(every_fifth_of_a_second(10.0, 10), vec![2, 4, 6, 8, 10]);
    }
}
