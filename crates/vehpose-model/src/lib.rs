//! # vehpose-model
//!
//! TBIFormer and the vehicle-conditioned pedestrian pose forecasting network of the paper
//! (§3), on burn 0.22, written once for every backend (`Tensor<D>` on a run-time
//! [`Device`](burn::tensor::Device); the default is the pure-Rust `flex` CPU backend,
//! `Device::flex()`, with `.autodiff()` for training).
//!
//! Pipeline: raw `[B, P, T_in, 15, 3]` poses and `[B, K, T_in, 8, 3]` box corners →
//! [`Batch::prepare`] (displacements, time DCT, body-part windows, encodings and TRPE buckets,
//! all outside autodiff) → [`VehPoseModel::forward`] → `[B, P, T_out, 15, 3]` poses and the
//! predicted displacements for [`mpjpe_displacement_loss`].
//!
//! Modules: [`dct`] (cached orthonormal DCT), [`trpe`] (soft-DTW, buckets, token expansion),
//! [`encoding`] (temporal / identity codes and the identity rule), [`config`], [`batch`],
//! [`model`], [`train`] (hyper-parameters and the Adam step), [`run`] (run folders,
//! checkpoints, resume, the training loop), [`eval`] (the paper's metrics beside the baselines,
//! forecasting for other programs), [`summary`], [`error`].

pub mod batch;
pub mod compare;
pub mod config;
pub mod dct;
pub mod demo;
pub mod encoding;
pub mod error;
pub mod eval;
pub mod experiments;
pub mod inputs;
pub mod model;
pub mod predict;
pub mod reliance;
pub mod run;
pub mod scene_forecast;
pub mod stream;
pub mod stream_view;
pub mod summary;
pub mod train;
pub mod trpe;

pub use batch::{Batch, RawBatch, RelIndex};
pub use config::{ModelConfig, Variant};
pub use encoding::IdentityRule;
pub use error::Error;
pub use eval::{Evaluation, ObservedWindow, evaluate, forecast};
pub use model::{Prediction, VehPoseModel, mean_squared_joint_distance, mpjpe_displacement_loss};
pub use run::{RunSpec, TrainObserver, create_run, load_run_model, train_run};
pub use summary::summary;

use std::path::Path;

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};

/// File name of the weights inside a model directory.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// File name of the configuration inside a model directory.
pub const CONFIG_FILE: &str = "config.json";

/// Errors of saving and loading a model directory.
#[derive(Debug, thiserror::Error)]
pub enum ModelIoError {
    /// Reading or writing the configuration.
    #[error("config: {0}")]
    Config(#[from] std::io::Error),
    /// Reading or writing the weights.
    #[error("weights: {0}")]
    Weights(String),
    /// The configuration read is not a valid network.
    #[error("config: {0}")]
    Invalid(#[from] error::ConfigError),
}

/// Saves `config.json` and `model.safetensors` into `dir` (created if missing).
pub fn save_model(model: &VehPoseModel, dir: impl AsRef<Path>) -> Result<(), ModelIoError> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir)?;
    model.config().save(dir.join(CONFIG_FILE))?;
    let weights = dir.join(WEIGHTS_FILE);
    let mut store = SafetensorsStore::from_file(&weights);
    model
        .save_into(&mut store)
        .map_err(|e| ModelIoError::Weights(format!("{e:?}")))?;
    // The store writes through a temporary file of mode 0600; give the weights the mode
    // of the configuration written beside them (the user's umask), like every other file.
    let mode = std::fs::metadata(dir.join(CONFIG_FILE))?.permissions();
    std::fs::set_permissions(&weights, mode)?;
    Ok(())
}

/// Loads a model directory written by [`save_model`] onto `device`.
pub fn load_model(dir: impl AsRef<Path>, device: &Device) -> Result<VehPoseModel, ModelIoError> {
    let dir = dir.as_ref();
    let config = ModelConfig::load(dir.join(CONFIG_FILE))?;
    let mut model = config.try_init(device)?;
    // Partial loading reports missing tensors in the result, which the check below words
    // for the user (burn's own error is a multi-line table with a hint meant for developers).
    let mut store = SafetensorsStore::from_file(dir.join(WEIGHTS_FILE)).allow_partial(true);
    let result = model.load_from(&mut store).map_err(|e| {
        ModelIoError::Weights(format!(
            "{WEIGHTS_FILE} cannot be read ({e}): the file is damaged or incomplete"
        ))
    })?;
    // Extra tensors mean another network's weights (e.g. full's in a tbiformer folder, whose
    // shared tensors would otherwise load silently).
    if !result.errors.is_empty() || !result.missing.is_empty() || !result.unused.is_empty() {
        let missing: Vec<&str> = result.missing.iter().map(|(p, _)| p.as_str()).collect();
        let errors: Vec<String> = result.errors.iter().map(|e| e.to_string()).collect();
        return Err(ModelIoError::Weights(format!(
            "{WEIGHTS_FILE} does not hold the network of {CONFIG_FILE} ({} tensor(s) missing: \
             {}; {} not in the network: {}; {} not matching: {}): were they saved from \
             different runs?",
            missing.len(),
            missing.join(", "),
            result.unused.len(),
            result.unused.join(", "),
            errors.len(),
            errors.join("; ")
        )));
    }
    Ok(model)
}

/// A compute backend of burn's that this build of vehpose may run on (Cargo features of
/// `vehpose-model` and the CLI: `tch`, `wgpu`, `cuda`; `flex` is always there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// burn's pure-Rust CPU backend (the default; what the tests and CI use).
    Flex,
    /// LibTorch on the CPU (PyPI's torch, SPEC §10).
    Tch,
    /// wgpu's default adapter (Vulkan, Metal or DirectX; Mesa's lavapipe on a CPU).
    Wgpu,
    /// The first CUDA GPU (cubecl).
    Cuda,
}

impl Backend {
    /// Every backend, compiled in or not.
    pub const ALL: [Backend; 4] = [Backend::Flex, Backend::Tch, Backend::Wgpu, Backend::Cuda];

    /// Kebab-case name, as `--backend` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Flex => "flex",
            Backend::Tch => "tch",
            Backend::Wgpu => "wgpu",
            Backend::Cuda => "cuda",
        }
    }

    /// Parses a kebab-case name.
    pub fn from_name(name: &str) -> Option<Backend> {
        Self::ALL.into_iter().find(|b| b.name() == name)
    }

    /// Whether this build has the backend (its Cargo feature).
    pub fn compiled(self) -> bool {
        match self {
            Backend::Flex => true,
            Backend::Tch => cfg!(feature = "tch"),
            Backend::Wgpu => cfg!(feature = "wgpu"),
            Backend::Cuda => cfg!(feature = "cuda"),
        }
    }

    /// The backends this build has.
    pub fn compiled_in() -> Vec<Backend> {
        Self::ALL.into_iter().filter(|b| b.compiled()).collect()
    }

    /// The device evaluation and prediction run on (no autodiff); an error naming the
    /// feature when the backend is not compiled in.
    pub fn inference_device(self) -> Result<Device, error::Error> {
        match self {
            Backend::Flex => return Ok(Device::flex()),
            #[cfg(feature = "tch")]
            #[allow(deprecated)]
            // burn 0.22 deprecates burn-tch; SPEC §10 still names it
            Backend::Tch => return Ok(Device::libtorch()),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => return Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[cfg(feature = "cuda")]
            Backend::Cuda => return Ok(Device::cuda(0)),
            #[allow(unreachable_patterns)]
            _ => {}
        }
        Err(error::Error::BackendMissing {
            backend: self.name(),
            compiled: Self::compiled_in()
                .iter()
                .map(|b| b.name())
                .collect::<Vec<_>>()
                .join(", "),
        })
    }

    /// The device training runs on: [`Self::inference_device`] with autodiff.
    pub fn training_device(self) -> Result<Device, error::Error> {
        Ok(self.inference_device()?.autodiff())
    }
}

/// The device training runs on: the pure-Rust `flex` CPU backend with autodiff.
pub fn training_device() -> Device {
    Device::flex().autodiff()
}

/// The device evaluation and prediction run on (`flex`, no autodiff).
pub fn inference_device() -> Device {
    Device::flex()
}

/// Number of trainable parameters of the network `cfg` describes.
pub fn parameter_count(cfg: &ModelConfig) -> usize {
    cfg.init(&inference_device()).num_params()
}
