//! Forecast metrics of the paper's evaluation (§4.3, SPEC §7) and the two baselines that
//! are always reported beside the models.
//!
//! At each horizon frame `h` (1-based: frame 5 is the fifth predicted frame, 0.2 s at
//! 25 fps, compared with the fifth ground-truth future frame; the reference script compared
//! it with the fourth), in millimetres:
//! - **JPE** (MPJPE): mean over the 15 joints of ‖p̂ − p‖;
//! - **APE**: the same after subtracting each pose's own root joint (the root then adds 0,
//!   and the mean is still over 15 joints, as in the MRT/TBIFormer code, so numbers compare);
//! - **FDE**: ‖r̂ − r‖ of the root joint.
//!
//! Each is averaged over the persons of a sample, then over samples with equal weight per
//! sample (never per batch, so a short last batch does not count more); "overall" is the
//! mean over the horizon frames. Accumulators start at zero.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

const J: usize = crate::skeleton::NUM_JOINTS;
const POSE: usize = J * 3;

/// Metrics at one horizon frame, millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HorizonMetrics {
    /// 1-based future frame.
    pub frame: usize,
    /// Seconds after the last observed frame.
    pub seconds: f64,
    pub jpe: f64,
    pub ape: f64,
    pub fde: f64,
}

/// Mean errors over the horizon frames, millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OverallMetrics {
    pub jpe: f64,
    pub ape: f64,
    pub fde: f64,
}

/// The result of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricReport {
    pub samples: usize,
    pub horizons: Vec<HorizonMetrics>,
    /// Mean over the horizon frames.
    pub overall: OverallMetrics,
    /// The metrics registered beside JPE/APE/FDE ([`MetricAccumulator::with_metric`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra: Vec<ExtraMetricReport>,
}

/// One registered metric's means, millimetres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtraMetricReport {
    /// [`PoseMetric::name`].
    pub name: String,
    /// One value per horizon frame, in the order of [`MetricReport::horizons`].
    pub horizons: Vec<f64>,
    /// Mean over the horizon frames.
    pub overall: f64,
}

/// A forecast metric beyond JPE, APE and FDE: its error for one person's predicted pose
/// against the true one at a horizon frame (metres). Registered with
/// [`MetricAccumulator::with_metric`] (and `vehpose_model::experiments::EvalOptions::metrics`),
/// it is averaged like the built-in ones (over persons, then samples with equal weight) and
/// reported in millimetres beside them.
pub trait PoseMetric: Send + Sync {
    /// Short name, as reports and JSON show it (e.g. `head-error`).
    fn name(&self) -> &str;
    /// The error of one pose `[15][3]` (metres) against the truth `[15][3]`, in metres.
    fn pose_error(&self, pred: &[f32], truth: &[f32]) -> f64;
}

/// A registered [`PoseMetric`], shared by the accumulators of an evaluation.
#[derive(Clone)]
pub struct RegisteredMetric(pub Arc<dyn PoseMetric>);

impl RegisteredMetric {
    /// Registers `metric`.
    pub fn new(metric: impl PoseMetric + 'static) -> Self {
        RegisteredMetric(Arc::new(metric))
    }
}

impl std::fmt::Debug for RegisteredMetric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RegisteredMetric({})", self.0.name())
    }
}

impl PartialEq for RegisteredMetric {
    fn eq(&self, other: &Self) -> bool {
        self.0.name() == other.0.name()
    }
}

/// Sums of the metrics over samples, at the horizon frames of a protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricAccumulator {
    horizons: Vec<usize>,
    fps: f64,
    t_out: usize,
    /// [horizon][jpe, ape, fde] sums in metres.
    sums: Vec<[f64; 3]>,
    /// Registered metrics and their sums [metric][horizon] in metres.
    extra: Vec<(RegisteredMetric, Vec<f64>)>,
    weight: f64,
    samples: usize,
}

impl MetricAccumulator {
    /// An empty accumulator for forecasts of `t_out` frames at `fps`, evaluated at the
    /// 1-based `horizons` (each in 1..=t_out).
    pub fn new(horizons: &[usize], t_out: usize, fps: f64) -> crate::Result<Self> {
        if let Some(h) = horizons.iter().find(|&&h| h == 0 || h > t_out) {
            return Err(crate::Error::Invalid(format!(
                "horizon frame {h} is outside the {t_out} predicted frames"
            )));
        }
        if horizons.is_empty() {
            return Err(crate::Error::Invalid("no horizon frame to evaluate".into()));
        }
        // "Overall" is the mean over the horizons: a repeated one would count twice.
        if horizons.windows(2).any(|w| w[0] >= w[1]) {
            return Err(crate::Error::Invalid(format!(
                "horizon frames must be given once each, in increasing order; got {horizons:?}"
            )));
        }
        Ok(Self {
            horizons: horizons.to_vec(),
            fps,
            t_out,
            sums: vec![[0.0; 3]; horizons.len()],
            extra: Vec::new(),
            weight: 0.0,
            samples: 0,
        })
    }

    /// The same accumulator scoring `metric` too (an error if one of that name is there).
    pub fn with_metric(mut self, metric: RegisteredMetric) -> crate::Result<Self> {
        if self.extra.iter().any(|(m, _)| *m == metric) {
            return Err(crate::Error::Invalid(format!(
                "the metric {} is registered twice",
                metric.0.name()
            )));
        }
        let n = self.horizons.len();
        self.extra.push((metric, vec![0.0; n]));
        Ok(self)
    }

    /// Adds one sample: `pred` and `truth` are `[P][t_out][15][3]` in metres.
    pub fn add(&mut self, pred: &[f32], truth: &[f32], persons: usize) -> crate::Result<()> {
        let n = persons * self.t_out * POSE;
        if persons == 0 || pred.len() != n || truth.len() != n {
            return Err(crate::Error::Invalid(format!(
                "a forecast of {persons} persons × {} frames needs {n} values, got {} predicted and {} true",
                self.t_out,
                pred.len(),
                truth.len()
            )));
        }
        if let Some(i) = pred.iter().chain(truth).position(|v| !v.is_finite()) {
            let which = if i < n { "prediction" } else { "ground truth" };
            return Err(crate::Error::Invalid(format!(
                "the {which} holds a non-finite value at position {}",
                i % n
            )));
        }
        for (metric, sums) in &mut self.extra {
            for (sum, &h) in sums.iter_mut().zip(&self.horizons) {
                let per_person: f64 = (0..persons)
                    .map(|p| {
                        let at = (p * self.t_out + h - 1) * POSE;
                        metric
                            .0
                            .pose_error(&pred[at..at + POSE], &truth[at..at + POSE])
                    })
                    .sum();
                *sum += per_person / persons as f64;
            }
        }
        self.add_sums(&sample_errors(
            pred,
            truth,
            persons,
            self.t_out,
            &self.horizons,
        ));
        Ok(())
    }

    /// Adds one sample given by its (JPE, APE, FDE) in metres at each horizon, as
    /// [`sample_errors`] computes them.
    /// Registered metrics need the poses: an accumulator with any is fed with [`Self::add`].
    pub fn add_errors(&mut self, errors: &[[f64; 3]]) {
        assert!(
            self.extra.is_empty(),
            "registered metrics need the poses: use add"
        );
        self.add_sums(errors);
    }

    fn add_sums(&mut self, errors: &[[f64; 3]]) {
        assert_eq!(errors.len(), self.horizons.len(), "one entry per horizon");
        for (sum, e) in self.sums.iter_mut().zip(errors) {
            for (a, b) in sum.iter_mut().zip(e) {
                *a += b;
            }
        }
        self.weight += 1.0;
        self.samples += 1;
    }

    /// Adds every sample of another accumulator of the same protocol and metrics.
    pub fn merge(&mut self, other: &Self) {
        assert_eq!(self.horizons, other.horizons, "same horizons");
        assert_eq!(self.extra.len(), other.extra.len(), "same metrics");
        for ((ma, a), (mb, b)) in self.extra.iter_mut().zip(&other.extra) {
            assert!(ma == mb, "same metrics");
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        for (a, b) in self.sums.iter_mut().zip(&other.sums) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        self.weight += other.weight;
        self.samples += other.samples;
    }

    /// Number of samples added.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The means in millimetres (zeros when no sample was added).
    pub fn report(&self) -> MetricReport {
        let w = if self.weight > 0.0 { self.weight } else { 1.0 };
        let horizons: Vec<HorizonMetrics> = self
            .horizons
            .iter()
            .zip(&self.sums)
            .map(|(&frame, s)| HorizonMetrics {
                frame,
                seconds: frame as f64 / self.fps,
                jpe: 1000.0 * s[0] / w,
                ape: 1000.0 * s[1] / w,
                fde: 1000.0 * s[2] / w,
            })
            .collect();
        let m = horizons.len() as f64;
        let overall = OverallMetrics {
            jpe: horizons.iter().map(|h| h.jpe).sum::<f64>() / m,
            ape: horizons.iter().map(|h| h.ape).sum::<f64>() / m,
            fde: horizons.iter().map(|h| h.fde).sum::<f64>() / m,
        };
        let extra = self
            .extra
            .iter()
            .map(|(metric, sums)| {
                let horizons: Vec<f64> = sums.iter().map(|s| 1000.0 * s / w).collect();
                ExtraMetricReport {
                    name: metric.0.name().to_string(),
                    overall: horizons.iter().sum::<f64>() / m,
                    horizons,
                }
            })
            .collect();
        MetricReport {
            samples: self.samples,
            horizons,
            overall,
            extra,
        }
    }
}

/// (JPE, APE, FDE) of one pose against the truth, metres.
fn pose_errors(pred: &[f32], truth: &[f32]) -> [f64; 3] {
    let root = crate::skeleton::ROOT * 3;
    let at = |v: &[f32], j: usize, a: usize| v[j * 3 + a] as f64;
    let (mut jpe, mut ape) = (0.0, 0.0);
    for j in 0..J {
        let (mut d, mut da) = (0.0, 0.0);
        for a in 0..3 {
            let e = at(pred, j, a) - at(truth, j, a);
            let ea = e - (pred[root + a] as f64 - truth[root + a] as f64);
            d += e * e;
            da += ea * ea;
        }
        jpe += d.sqrt();
        ape += da.sqrt();
    }
    let fde = (0..3)
        .map(|a| (pred[root + a] as f64 - truth[root + a] as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    [jpe / J as f64, ape / J as f64, fde]
}

/// (JPE, APE, FDE) in metres of one sample at each 1-based horizon frame: the means over its
/// `persons`; `pred` and `truth` are `[P][t_out][15][3]` (shapes unchecked: see
/// [`MetricAccumulator::add`]). The per-sample values paired comparisons are built on.
pub fn sample_errors(
    pred: &[f32],
    truth: &[f32],
    persons: usize,
    t_out: usize,
    horizons: &[usize],
) -> Vec<[f64; 3]> {
    horizons
        .iter()
        .map(|&h| {
            let mut s = [0.0; 3];
            for p in 0..persons {
                let at = (p * t_out + h - 1) * POSE;
                let e = pose_errors(&pred[at..at + POSE], &truth[at..at + POSE]);
                for (a, b) in s.iter_mut().zip(e) {
                    *a += b / persons as f64;
                }
            }
            s
        })
        .collect()
}

/// JPE (metres) of one sample at the 1-based forecast frame `h`: the mean over its persons
/// and joints of ‖p̂ − p‖; `pred` and `truth` are `[P][t_out][15][3]`.
pub fn jpe_at(pred: &[f32], truth: &[f32], t_out: usize, h: usize) -> f64 {
    let persons = truth.len() / (t_out * POSE);
    let sum: f64 = (0..persons)
        .map(|p| {
            let at = (p * t_out + h - 1) * POSE;
            pose_errors(&pred[at..at + POSE], &truth[at..at + POSE])[0]
        })
        .sum();
    sum / persons as f64
}

/// Zero-velocity baseline: every future frame repeats the last observed pose.
/// `observed` is `[P][t_in][15][3]`; returns `[P][t_out][15][3]`.
pub fn zero_velocity(observed: &[f32], persons: usize, t_in: usize, t_out: usize) -> Vec<f32> {
    constant(observed, persons, t_in, t_out, 0.0)
}

/// Constant-velocity baseline: the last observed displacement (per joint, per frame) carried
/// on: frame k after the last observation is `last + k · (last − previous)`.
pub fn constant_velocity(observed: &[f32], persons: usize, t_in: usize, t_out: usize) -> Vec<f32> {
    constant(observed, persons, t_in, t_out, 1.0)
}

fn constant(observed: &[f32], persons: usize, t_in: usize, t_out: usize, v: f64) -> Vec<f32> {
    assert!(
        t_in >= 2 && observed.len() == persons * t_in * POSE,
        "observed shape"
    );
    let mut out = Vec::with_capacity(persons * t_out * POSE);
    for p in 0..persons {
        let last = &observed[(p * t_in + t_in - 1) * POSE..][..POSE];
        let prev = &observed[(p * t_in + t_in - 2) * POSE..][..POSE];
        for k in 1..=t_out {
            out.extend(
                last.iter()
                    .zip(prev)
                    .map(|(&l, &q)| (l as f64 + v * k as f64 * (l as f64 - q as f64)) as f32),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shifted(base: &[f32], frame: usize, joint: usize, d: [f32; 3]) -> Vec<f32> {
        let mut v = base.to_vec();
        for a in 0..3 {
            v[frame * POSE + joint * 3 + a] += d[a];
        }
        v
    }

    #[test]
    fn one_sample_jpe_matches_the_accumulator() {
        let truth = vec![0.0f32; 2 * 3 * POSE];
        // Person 0, frame 2, joint 4 off by 3 m; person 1 exact: (3/15)/2 = 0.1 m.
        let pred = shifted(&truth, 2, 4, [3.0, 0.0, 0.0]);
        assert!((jpe_at(&pred, &truth, 3, 3) - 0.1).abs() < 1e-12);
        assert_eq!(jpe_at(&pred, &truth, 3, 1), 0.0);
        let mut acc = MetricAccumulator::new(&[3], 3, 10.0).unwrap();
        acc.add(&pred, &truth, 2).unwrap();
        assert!((acc.report().horizons[0].jpe - 100.0).abs() < 1e-9);
    }

    #[test]
    fn hand_computed_values() {
        // One person, 3 future frames, all joints at the origin in the truth.
        let truth = vec![0.0f32; 3 * POSE];
        // Prediction: at frame 2 (index 1) every joint is off by (0.03, 0.04, 0) = 5 cm,
        // and the root by 12 cm along z in addition.
        let mut pred = truth.clone();
        for j in 0..J {
            pred[POSE + j * 3] = 0.03;
            pred[POSE + j * 3 + 1] = 0.04;
        }
        pred[POSE + 2] = 0.12; // root z
        let mut acc = MetricAccumulator::new(&[1, 2, 3], 3, 25.0).unwrap();
        acc.add(&pred, &truth, 1).unwrap();
        let r = acc.report();
        assert_eq!(r.samples, 1);
        let h2 = r.horizons[1];
        assert_eq!(h2.frame, 2);
        // JPE: 14 joints at 50 mm and the root at sqrt(30² + 40² + 120²) = 130 mm.
        assert!(
            (h2.jpe - (14.0 * 50.0 + 130.0) / 15.0).abs() < 1e-4,
            "{h2:?}"
        );
        // APE: after subtracting the roots, 14 joints are off by (0, 0, −120) mm.
        assert!((h2.ape - 14.0 * 120.0 / 15.0).abs() < 1e-4, "{h2:?}");
        assert!((h2.fde - 130.0).abs() < 1e-4);
        assert_eq!(r.horizons[0].jpe, 0.0);
        assert_eq!(r.horizons[2].jpe, 0.0);
        assert!((r.overall.jpe - h2.jpe / 3.0).abs() < 1e-9);
        assert!((h2.seconds - 0.08).abs() < 1e-12);
    }

    #[test]
    fn horizon_frame_5_is_compared_with_true_frame_5() {
        let t_out = 25;
        let truth = vec![0.0f32; t_out * POSE];
        // Only the fifth future frame (index 4) differs, by 1 m on the root.
        let pred = shifted(&truth, 4, 0, [1.0, 0.0, 0.0]);
        let mut acc = MetricAccumulator::new(&[4, 5, 6], t_out, 25.0).unwrap();
        acc.add(&pred, &truth, 1).unwrap();
        let r = acc.report();
        assert_eq!(r.horizons[0].fde, 0.0);
        assert!((r.horizons[1].fde - 1000.0).abs() < 1e-6);
        assert_eq!(r.horizons[2].fde, 0.0);
        assert!((r.horizons[1].seconds - 0.2).abs() < 1e-12);
    }

    #[test]
    fn samples_weigh_equally_whatever_the_batches() {
        let t_out = 2;
        let truth = vec![0.0f32; 2 * t_out * POSE];
        // Sample A (2 persons): person 0 off by 10 cm at every joint of frame 1, person 1
        // exact → its JPE at frame 1 is 50 mm. Samples B, C (1 person) exact.
        let mut a = truth.clone();
        for j in 0..J {
            a[j * 3] = 0.1;
        }
        let one = vec![0.0f32; t_out * POSE];
        let mut whole = MetricAccumulator::new(&[1], t_out, 10.0).unwrap();
        whole.add(&a, &truth, 2).unwrap();
        whole.add(&one, &one, 1).unwrap();
        whole.add(&one, &one, 1).unwrap();
        // The mean over 3 samples: 50 / 3 mm.
        assert!((whole.report().horizons[0].jpe - 50.0 / 3.0).abs() < 1e-6);
        // The same samples in batches of 1 and 2, merged: the same numbers (a mean of the
        // batch means would give (50 + 0) / 2).
        let mut b1 = MetricAccumulator::new(&[1], t_out, 10.0).unwrap();
        b1.add(&a, &truth, 2).unwrap();
        let mut b2 = MetricAccumulator::new(&[1], t_out, 10.0).unwrap();
        b2.add(&one, &one, 1).unwrap();
        b2.add(&one, &one, 1).unwrap();
        b1.merge(&b2);
        assert_eq!(b1.report(), whole.report());
    }

    #[test]
    fn baselines_by_hand() {
        // One person, joint values t at observed frame t (2 frames), so velocity 1 per frame.
        let obs: Vec<f32> = (0..2).flat_map(|t| vec![t as f32; POSE]).collect();
        let zv = zero_velocity(&obs, 1, 2, 3);
        assert!(zv.iter().all(|&v| v == 1.0));
        let cv = constant_velocity(&obs, 1, 2, 3);
        for k in 0..3 {
            assert!(
                cv[k * POSE..(k + 1) * POSE]
                    .iter()
                    .all(|&v| v == 2.0 + k as f32)
            );
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(MetricAccumulator::new(&[0], 5, 25.0).is_err());
        assert!(MetricAccumulator::new(&[6], 5, 25.0).is_err());
        // A repeated or out-of-order horizon would weigh the overall mean.
        for bad in [&[2, 2][..], &[4, 2]] {
            let e = MetricAccumulator::new(bad, 5, 25.0)
                .unwrap_err()
                .to_string();
            assert!(e.contains("once each, in increasing order"), "{e}");
        }
        assert!(MetricAccumulator::new(&[1, 3, 5], 5, 25.0).is_ok());
        let mut acc = MetricAccumulator::new(&[1], 1, 25.0).unwrap();
        assert!(acc.add(&[0.0; 10], &[0.0; 10], 1).is_err());
        let mut nan = vec![0.0f32; POSE];
        nan[3] = f32::NAN;
        let e = acc.add(&nan, &[0.0; POSE], 1).unwrap_err().to_string();
        assert!(e.contains("prediction") && e.contains("position 3"), "{e}");
        assert_eq!(acc.samples(), 0, "nothing was added");
    }
}
