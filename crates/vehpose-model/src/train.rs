//! One optimisation step (Adam on the MPJPE displacement loss).

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};

use crate::batch::Batch;
use crate::model::{VehPoseModel, mpjpe_displacement_loss};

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

    /// Forward, backward and update on a batch with targets; returns the loss before the step.
    pub fn step(&mut self, model: VehPoseModel, batch: &Batch) -> (VehPoseModel, f32) {
        let target = batch
            .target_displacements
            .clone()
            .expect("training batch needs the future");
        let pred = model.forward(batch);
        let loss = mpjpe_displacement_loss(pred.displacements, target);
        let value = loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let model = self.optimizer.step(self.lr, model, grads);
        (model, value)
    }
}
