//! Training hyper-parameters (paper §4.1, SPEC §6), the Adam step on the MPJPE displacement
//! loss, and what a step needs from a sample batch: splitting each window into its observed
//! and future parts and the rotation about z used as augmentation.

use std::path::Path;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use rand::Rng;
use serde::{Deserialize, Serialize};
use vehpose_data::geometry::CORNER_VALUES;
use vehpose_data::skeleton::POSE_VALUES;

use crate::batch::Batch;
use crate::error::{ConfigError, Error, Result};
use crate::model::{VehPoseModel, mean_squared_joint_distance, mpjpe_displacement_loss};

/// Training hyper-parameters; every field has the paper's default and can be set in the
/// `[train]` table of a run's TOML configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Adam learning rate (paper: 2e-5).
    pub learning_rate: f64,
    /// Samples per optimisation step (paper: 32).
    pub batch_size: usize,
    /// Epochs (paper: 50).
    pub epochs: usize,
    /// Seed of the initial weights, the shuffling, the augmentation, the training identity
    /// permutations and dropout; the same seed gives the same run.
    pub seed: u64,
    /// Rotate every training sample about the vertical axis by a uniform random angle.
    pub rotate: bool,
    /// Stop when the validation JPE has not improved for this many epochs (`None`: never).
    pub patience: Option<usize>,
    /// At most this many batches per epoch (`None`: the whole training split), for quick runs.
    pub max_batches: Option<usize>,
    /// Validate on at most this many validation samples (a fixed subset), for quick runs.
    pub max_validation: Option<usize>,
    /// Batch size of validation and evaluation (no gradients, so it can be larger).
    pub eval_batch_size: usize,
    /// How the learning rate changes over the run (paper: constant).
    pub lr_schedule: LrSchedule,
    /// What the loss compares (paper: the displacements).
    pub loss: LossTarget,
    /// In a turned input frame (`model.frame` `facing` or `travel`), turn each training
    /// sample's frame by a further uniform random angle within ± this many degrees (0: the
    /// exact frame). The network then sees its canonical direction only roughly, so it
    /// cannot lean on the synthetic street's exact geometry (issue 29); evaluation always
    /// uses the exact frame.
    pub frame_jitter_deg: f64,
    /// Share of training batches that see no vehicles (K = 0), so that forecasting without
    /// them — the removed counterfactual, which counterfactual accuracy asks — is something
    /// the vehicle-conditioned network was trained on (issue 30; 0: the paper's training).
    pub vehicle_dropout: f64,
}

/// The learning rate over a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LrSchedule {
    /// `learning_rate` throughout (the paper).
    #[default]
    Constant,
    /// Half a cosine from `learning_rate` at the first batch down to 5 % of it at the last
    /// batch of the last epoch: a short schedule ends settled instead of oscillating.
    Cosine,
}

/// Final fraction of the learning rate of [`LrSchedule::Cosine`].
const COSINE_FLOOR: f64 = 0.05;

impl LrSchedule {
    /// The learning rate at `progress` ∈ [0, 1] of the run.
    pub fn rate(self, base: f64, progress: f64) -> f64 {
        match self {
            LrSchedule::Constant => base,
            LrSchedule::Cosine => {
                let c = 0.5 * (1.0 + (std::f64::consts::PI * progress.clamp(0.0, 1.0)).cos());
                base * (COSINE_FLOOR + (1.0 - COSINE_FLOOR) * c)
            }
        }
    }
}

/// What the training loss compares: MPJPE (mean over joints and frames of the L2 norm) of
/// the displacements or the positions, or the mean squared joint distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LossTarget {
    /// The predicted against the true future displacements (the paper, §3.5).
    #[default]
    Displacements,
    /// The predicted against the true future positions, which the metrics score: an error
    /// early in the forecast counts at every later frame, as it does in JPE and FDE.
    Positions,
    /// The mean over joints and frames of the squared distance between the predicted and
    /// the true future positions. MPJPE's gradient has the same size for every sample
    /// whatever its error, so it is minimised by a median-like forecast that keeps walking
    /// as most pedestrians do; the squared distance weighs each sample by its error, so the
    /// rare windows where a pedestrian stops or starts (those a vehicle explains) steer the
    /// training, and its minimiser is the conditional mean. The recorded training loss is
    /// its root (metres), comparable in size with MPJPE.
    PositionsSquared,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            learning_rate: 2e-5,
            batch_size: 32,
            epochs: 50,
            seed: 0,
            rotate: true,
            patience: None,
            max_batches: None,
            max_validation: None,
            eval_batch_size: 64,
            lr_schedule: LrSchedule::Constant,
            loss: LossTarget::Displacements,
            frame_jitter_deg: 0.0,
            vehicle_dropout: 0.0,
        }
    }
}

impl TrainConfig {
    /// Checks the invariants (positive sizes, a finite positive learning rate).
    pub fn validate(&self) -> std::result::Result<(), ConfigError> {
        let bad = |field, message: String| Err(ConfigError::new(field, message));
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                format!("must be positive, not {}", self.learning_rate),
            );
        }
        for (field, v) in [
            ("batch_size", Some(self.batch_size)),
            ("eval_batch_size", Some(self.eval_batch_size)),
            ("epochs", Some(self.epochs)),
            ("max_batches", self.max_batches),
            ("max_validation", self.max_validation),
            // 0 would stop every run after its first epoch, improving or not.
            ("patience", self.patience),
        ] {
            if v == Some(0) {
                return bad(field, "must be at least 1".into());
            }
        }
        if !(0.0..1.0).contains(&self.vehicle_dropout) {
            return bad(
                "vehicle_dropout",
                format!("must be a share in [0, 1), not {}", self.vehicle_dropout),
            );
        }
        if !(0.0..=180.0).contains(&self.frame_jitter_deg) {
            return bad(
                "frame_jitter_deg",
                format!("must be in 0–180°, not {}", self.frame_jitter_deg),
            );
        }
        Ok(())
    }
}

/// Adam (the paper's optimiser) over a [`VehPoseModel`] on an autodiff device.
pub struct Trainer {
    optimizer: ModuleOptimizer,
    /// Learning rate (paper: 2e-5).
    pub lr: f64,
}

impl Trainer {
    /// Adam with default betas.
    pub fn new(lr: f64) -> Self {
        Self {
            optimizer: AdamConfig::new().init(),
            lr,
        }
    }

    /// Forward, backward and update on a batch with targets, the loss on the displacements
    /// (the paper's); returns the loss before the step. A non-finite loss is returned
    /// without updating the model (the caller stops the run).
    pub fn step(&mut self, model: VehPoseModel, batch: &Batch) -> (VehPoseModel, f32) {
        self.step_on(model, batch, LossTarget::Displacements)
    }

    /// [`Trainer::step`] with the loss on `target`.
    pub fn step_on(
        &mut self,
        model: VehPoseModel,
        batch: &Batch,
        target: LossTarget,
    ) -> (VehPoseModel, f32) {
        let pred = model.forward(batch);
        let loss = match target {
            LossTarget::Displacements => mpjpe_displacement_loss(
                pred.displacements,
                batch
                    .target_displacements
                    .clone()
                    .expect("training batch needs the future"),
            ),
            LossTarget::Positions => mpjpe_displacement_loss(
                pred.positions,
                batch
                    .target_positions
                    .clone()
                    .expect("training batch needs the future"),
            ),
            LossTarget::PositionsSquared => mean_squared_joint_distance(
                pred.positions,
                batch
                    .target_positions
                    .clone()
                    .expect("training batch needs the future"),
            ),
        };
        let mut value = loss.clone().into_scalar::<f32>();
        if target == LossTarget::PositionsSquared {
            value = value.sqrt();
        }
        if !value.is_finite() {
            return (model, value);
        }
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let model = self.optimizer.step(self.lr, model, grads);
        (model, value)
    }

    /// Saves the optimizer state (Adam moments and step counts, keyed by parameter id) as a
    /// burnpack file.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.optimizer
            .save(path)
            .map_err(|e| Error::weights(path, format!("{e:?}")))
    }

    /// Loads the optimizer state written by [`Trainer::save`]. The model must have been
    /// loaded from the same checkpoint (burnpack keeps the parameter ids the state is keyed by).
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let optimizer = std::mem::replace(&mut self.optimizer, AdamConfig::new().init());
        self.optimizer = optimizer
            .load(path)
            .map_err(|e| Error::weights(path, format!("{e:?}")))?;
        Ok(())
    }
}

/// One batch of windows split into what the network sees and what it must predict.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitWindows {
    pub batch: usize,
    pub persons: usize,
    pub vehicles: usize,
    /// `[B, P, T_in, 15, 3]`.
    pub observed: Vec<f32>,
    /// `[B, K, T_in, 8, 3]`.
    pub corners: Vec<f32>,
    /// `[B, P, T_out, 15, 3]`.
    pub future: Vec<f32>,
    /// Per sample, the extra turn of its input frame (radians; empty: none), drawn by
    /// [`SplitWindows::jitter_frame`].
    pub frame_jitter: Vec<f64>,
}

impl SplitWindows {
    /// Splits a sample batch whose windows are `T_in + T_out` frames long; the vehicles' future
    /// is dropped (the network only sees the past).
    pub fn from_batch(b: &vehpose_data::samples::Batch, t_in: usize, t_out: usize) -> Self {
        let (n, p, k, t) = (b.size, b.condition.np, b.condition.k, b.frames);
        assert_eq!(t, t_in + t_out, "window length");
        let (pose, corner) = (POSE_VALUES, CORNER_VALUES);
        let mut observed = Vec::with_capacity(n * p * t_in * pose);
        let mut future = Vec::with_capacity(n * p * t_out * pose);
        for track in b.poses.chunks_exact(t * pose) {
            observed.extend_from_slice(&track[..t_in * pose]);
            future.extend_from_slice(&track[t_in * pose..]);
        }
        let mut corners = Vec::with_capacity(n * k * t_in * corner);
        for track in b.corners.chunks_exact(t * corner) {
            corners.extend_from_slice(&track[..t_in * corner]);
        }
        Self {
            batch: n,
            persons: p,
            vehicles: k,
            observed,
            corners,
            future,
            frame_jitter: Vec::new(),
        }
    }

    /// Draws every sample's frame jitter, uniform within ± `deg` degrees (none for 0).
    pub fn jitter_frame<R: Rng>(&mut self, deg: f64, rng: &mut R) {
        self.frame_jitter = if deg > 0.0 {
            let r = deg.to_radians();
            (0..self.batch).map(|_| rng.random_range(-r..=r)).collect()
        } else {
            Vec::new()
        };
    }

    /// Rotates every sample about the vertical axis through its origin (the group's mean root
    /// at the last observed frame) by its own uniform random angle — poses, future and corners
    /// alike, so the scene stays consistent (SPEC §4, augmentation).
    pub fn rotate_random<R: Rng>(&mut self, rng: &mut R) {
        let per = |v: &Vec<f32>| v.len() / self.batch.max(1);
        let (po, pc, pf) = (per(&self.observed), per(&self.corners), per(&self.future));
        for s in 0..self.batch {
            let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let (sin, cos) = angle.sin_cos();
            for part in [
                &mut self.observed[s * po..(s + 1) * po],
                &mut self.corners[s * pc..(s + 1) * pc],
                &mut self.future[s * pf..(s + 1) * pf],
            ] {
                for xyz in part.chunks_exact_mut(3) {
                    let (x, y) = (xyz[0] as f64, xyz[1] as f64);
                    xyz[0] = (cos * x - sin * y) as f32;
                    xyz[1] = (sin * x + cos * y) as f32;
                }
            }
        }
    }

    /// The borrowed form [`Batch::prepare`] takes.
    pub fn raw(&self, with_future: bool) -> crate::batch::RawBatch<'_> {
        crate::batch::RawBatch {
            batch: self.batch,
            persons: self.persons,
            vehicles: self.vehicles,
            pedestrians: &self.observed,
            boxes: &self.corners,
            future: with_future.then_some(&self.future[..]),
            frame_jitter: &self.frame_jitter,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use vehpose_data::samples::{Batch as SampleBatch, Condition};

    fn sample_batch() -> SampleBatch {
        let (n, p, k, t) = (2, 1, 1, 3);
        SampleBatch {
            size: n,
            condition: Condition { np: p, k },
            frames: t,
            poses: (0..n * p * t * 45).map(|i| i as f32).collect(),
            corners: (0..n * k * t * 24).map(|i| -(i as f32)).collect(),
            offsets: vec![0.0; n * 3],
        }
    }

    #[test]
    fn split_keeps_observed_then_future_per_track() {
        let s = SplitWindows::from_batch(&sample_batch(), 2, 1);
        assert_eq!(s.observed.len(), 2 * 2 * 45);
        assert_eq!(s.future.len(), 2 * 45);
        // Second sample's first observed value is its window's first value.
        assert_eq!(s.observed[90], 135.0);
        assert_eq!(s.future[0], 90.0);
        assert_eq!(s.future[45], 225.0);
        assert_eq!(s.corners.len(), 2 * 2 * 24);
        assert_eq!(s.corners[48], -72.0);
    }

    #[test]
    fn rotation_keeps_distances_heights_and_is_per_sample() {
        let mut s = SplitWindows::from_batch(&sample_batch(), 2, 1);
        let before = s.clone();
        s.rotate_random(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        let norm = |v: &[f32]| ((v[0] as f64).powi(2) + (v[1] as f64).powi(2)).sqrt();
        for (a, b) in before.observed.chunks(3).zip(s.observed.chunks(3)) {
            assert!((norm(a) - norm(b)).abs() < 1e-3 * norm(a).max(1.0));
            assert_eq!(a[2], b[2]);
        }
        // Different angles for the two samples.
        let angle = |a: &[f32], b: &[f32]| {
            (b[1] as f64).atan2(b[0] as f64) - (a[1] as f64).atan2(a[0] as f64)
        };
        let a0 = angle(&before.future[3..6], &s.future[3..6]);
        let a1 = angle(&before.future[48..51], &s.future[48..51]);
        assert!((a0 - a1).rem_euclid(std::f64::consts::TAU) > 1e-3);
    }

    #[test]
    fn config_defaults_are_the_papers_and_bad_values_are_refused() {
        let c = TrainConfig::default();
        assert_eq!((c.learning_rate, c.batch_size, c.epochs), (2e-5, 32, 50));
        assert!(c.validate().is_ok());
        let bad = TrainConfig {
            learning_rate: f64::NAN,
            ..c.clone()
        };
        assert!(bad.validate().is_err());
        let bad = TrainConfig {
            batch_size: 0,
            ..c.clone()
        };
        assert!(bad.validate().is_err());
        let bad = TrainConfig {
            patience: Some(0),
            ..c.clone()
        };
        assert_eq!(bad.validate().unwrap_err().field, "patience");
        let ok = TrainConfig {
            patience: Some(1),
            ..c
        };
        assert!(ok.validate().is_ok());
    }

    #[test]
    fn cosine_schedule_starts_at_the_rate_ends_at_its_floor_and_only_falls() {
        let base = 1e-3;
        assert_eq!(LrSchedule::Constant.rate(base, 0.7), base);
        let r = |p: f64| LrSchedule::Cosine.rate(base, p);
        assert!((r(0.0) - base).abs() < 1e-15);
        assert!((r(1.0) - COSINE_FLOOR * base).abs() < 1e-15);
        assert!((r(0.5) - 0.5 * (1.0 + COSINE_FLOOR) * base).abs() < 1e-15);
        let steps: Vec<f64> = (0..=20).map(|i| r(i as f64 / 20.0)).collect();
        assert!(steps.windows(2).all(|w| w[1] < w[0]));
        // Out-of-range progress is clamped.
        assert_eq!((r(-1.0), r(2.0)), (r(0.0), r(1.0)));
        assert_eq!(TrainConfig::default().lr_schedule, LrSchedule::Constant);
        assert_eq!(TrainConfig::default().loss, LossTarget::Displacements);
    }
}
