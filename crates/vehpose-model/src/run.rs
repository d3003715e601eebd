//! A training run (SPEC §6): a folder holding the resolved configuration (`run.toml`), the
//! last checkpoint (model + optimizer + epoch + configuration, replaced atomically after
//! every epoch), the best model on the validation split (`best/`, never chosen on test), and
//! the metrics of every epoch (`metrics.jsonl`). A run stopped anywhere resumes from its last
//! checkpoint and ends with the same weights and metrics as an uninterrupted one: every
//! random stream (shuffling, augmentation, identities, dropout) is seeded by (seed, epoch).
//!
//! Layout of `RUN/`:
//! - `run.toml`: samples folder, condition, protocol, `[model]` and `[train]`;
//! - `checkpoint/`: `model.bpk` and `optimizer.bpk` (burnpack, which keeps the parameter ids
//!   Adam's state is keyed by), `config.json`, `state.json`;
//! - `best/`: `model.safetensors`, `config.json`, `best.json` (epoch and validation metrics);
//! - `metrics.jsonl`: one [`EpochRecord`] per line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use vehpose_data::metrics::MetricReport;
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::Split;
use vehpose_data::segment::Protocol;
use vehpose_data::staging::{OutputKind, StagedDir, write_file_atomic};

use crate::batch::{Batch, accumulate_scale};
use crate::config::{ModelConfig, Variant};
use crate::encoding::IdentityRule;
use crate::error::{Error, Result};
use crate::eval::{Evaluation, evaluate};
use crate::inputs::{InputScale, InputScaleFit};
use crate::model::VehPoseModel;
use crate::train::{SplitWindows, TrainConfig, Trainer};

/// Name of the run configuration file.
pub const RUN_FILE: &str = "run.toml";
/// Folder of the last checkpoint.
pub const CHECKPOINT_DIR: &str = "checkpoint";
/// Folder of the best model on validation.
pub const BEST_DIR: &str = "best";
/// The per-epoch metrics log.
pub const METRICS_FILE: &str = "metrics.jsonl";

/// A run folder: what `train`, `eval` (`eval-<split>[-tag].json/.md`), `plot` and `compare`
/// write there.
pub const RUN: OutputKind = OutputKind {
    name: "run",
    marker: RUN_FILE,
    entries: &[
        RUN_FILE,
        CHECKPOINT_DIR,
        BEST_DIR,
        METRICS_FILE,
        "loss.png",
        "eval-*.json",
        "eval-*.md",
        crate::compare::RECORDS_FILE,
        crate::compare::REAL_RECORDS_FILES,
    ],
};

/// A run's last checkpoint.
const CHECKPOINT: OutputKind = OutputKind {
    name: "checkpoint",
    marker: STATE_FILE,
    entries: &[STATE_FILE, "model.bpk", "optimizer.bpk", crate::CONFIG_FILE],
};

/// A run's best model so far.
const BEST: OutputKind = OutputKind {
    name: "best model",
    marker: "best.json",
    entries: &["best.json", crate::WEIGHTS_FILE, crate::CONFIG_FILE],
};
const STATE_FILE: &str = "state.json";

/// Everything that defines a run, saved as `run.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// The sample folder written by `vehpose segment`.
    pub samples: PathBuf,
    /// The condition (N_p, K) trained on.
    pub condition: Condition,
    /// The protocol of the samples (frame rate, lengths, horizons).
    pub protocol: Protocol,
    /// Training hyper-parameters.
    pub train: TrainConfig,
    /// The network.
    pub model: ModelConfig,
    /// Each split's [`SampleSet::content_digest`] when the run was made: a resumed session
    /// refuses samples segmented again since (they would train on others), and evaluation
    /// says so. Empty for runs made before it was recorded.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub samples_digest: BTreeMap<String, String>,
}

/// Network size presets a configuration file can start from (`preset = "..."`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper's network (D 128, 8 heads, FFN 1024, 2 blocks).
    Paper,
    /// A small network that trains in minutes on a CPU (the demo's).
    Small,
    /// A very small network for tests.
    Tiny,
}

impl Preset {
    /// The network of this preset for `variant`, with the protocol's lengths.
    pub fn model(self, variant: Variant, protocol: &Protocol) -> ModelConfig {
        let base = match self {
            Preset::Paper => ModelConfig::paper(variant),
            Preset::Small => ModelConfig::small(variant),
            Preset::Tiny => ModelConfig::tiny(variant),
        };
        ModelConfig {
            t_in: protocol.t_in,
            t_out: protocol.t_out,
            kernel: base.kernel.min(protocol.t_in - 1),
            ..base
        }
    }
}

/// The TOML configuration file of `vehpose train --config`: a preset, then any field of the
/// network (`[model]`) and of training (`[train]`) to change.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    preset: Option<Preset>,
    #[serde(default)]
    model: toml::Table,
    #[serde(default)]
    train: Option<toml::Table>,
}

/// Options of a run that the configuration file may also set, resolved in this order:
/// preset → file → these overrides.
#[derive(Debug, Clone, Default)]
pub struct SpecOverrides {
    pub preset: Option<Preset>,
    pub epochs: Option<usize>,
    pub seed: Option<u64>,
    pub grouping: Option<vehpose_data::geometry::CornerGrouping>,
}

impl RunSpec {
    /// Resolves a run: the protocol from the sample folder's training split, the network
    /// from the preset (paper by default) with the `[model]` fields of `config` on top, the
    /// training parameters from `[train]`, then `overrides`.
    pub fn resolve(
        samples: &Path,
        condition: Condition,
        variant: Variant,
        config: Option<&Path>,
        overrides: &SpecOverrides,
    ) -> Result<Self> {
        let set = SampleSet::open(samples, condition, Split::Train)?;
        let protocol = set.index().protocol.clone();
        let file: ConfigFile = match config {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
                toml::from_str(&text).map_err(|e| Error::config(path, e.to_string()))?
            }
            None => ConfigFile::default(),
        };
        let cfg_path = config.unwrap_or(Path::new("(no configuration file)"));
        let preset = overrides.preset.or(file.preset).unwrap_or(Preset::Paper);
        let mut model = preset.model(variant, &protocol);
        model.skeleton = set.skeleton();
        if !file.model.is_empty() {
            let mut table = toml::Table::try_from(&model)
                .map_err(|e| Error::config(cfg_path, e.to_string()))?;
            for (key, value) in file.model {
                if key == "variant" {
                    return Err(Error::config(
                        cfg_path,
                        "[model] variant is chosen with --variant, not in the file",
                    ));
                }
                if key == "input_scale" {
                    return Err(Error::config(
                        cfg_path,
                        "[model] input_scale is fitted on the training split (set standardize = true), not written by hand",
                    ));
                }
                if key == "skeleton" {
                    return Err(Error::config(
                        cfg_path,
                        "[model] skeleton is the training samples' (the scene set's), not chosen in the file",
                    ));
                }
                if !table.contains_key(&key) && !matches!(key.as_str(), "dct_in" | "dct_out") {
                    return Err(Error::config(
                        cfg_path,
                        format!("[model] has no field {key:?}"),
                    ));
                }
                table.insert(key, value);
            }
            model = table
                .try_into()
                .map_err(|e: toml::de::Error| Error::config(cfg_path, format!("[model]: {e}")))?;
        }
        if model.t_in != protocol.t_in || model.t_out != protocol.t_out {
            return Err(Error::config(
                cfg_path,
                format!(
                    "[model] t_in/t_out {} → {} differ from the samples' protocol {} ({} → {})",
                    model.t_in, model.t_out, protocol.name, protocol.t_in, protocol.t_out
                ),
            ));
        }
        let mut train: TrainConfig = match file.train {
            Some(t) => t
                .try_into()
                .map_err(|e: toml::de::Error| Error::config(cfg_path, format!("[train]: {e}")))?,
            None => TrainConfig::default(),
        };
        if let Some(e) = overrides.epochs {
            train.epochs = e;
        }
        if let Some(s) = overrides.seed {
            train.seed = s;
        }
        if let Some(g) = overrides.grouping {
            model.grouping = g;
        }
        model
            .validate()
            .map_err(|e| Error::config(cfg_path, e.to_string()))?;
        train
            .validate()
            .map_err(|e| Error::config(cfg_path, e.to_string()))?;
        if model.needs_scale() {
            model.input_scale = Some(fit_input_scale(&model, &set)?);
        }
        let samples_digest = samples_digests(samples, condition, &set);
        let samples = std::fs::canonicalize(samples).map_err(|e| Error::io(samples, e))?;
        Ok(Self {
            samples,
            condition,
            protocol,
            train,
            model,
            samples_digest,
        })
    }

    /// Refuses `set` (a split of this run's samples) when its content is not what the run
    /// was made with (see [`RunSpec::samples_digest`]).
    pub fn check_samples(&self, set: &SampleSet) -> Result<()> {
        match self.changed_samples(set) {
            Some(message) => Err(Error::config(
                set.dir(),
                format!("{message}; train a new run on them, or segment them again as they were"),
            )),
            None => Ok(()),
        }
    }

    /// Why `set` is not the split this run was made with, if it is not.
    pub fn changed_samples(&self, set: &SampleSet) -> Option<String> {
        let split = set.index().split;
        let recorded = self.samples_digest.get(split.as_str())?;
        (set.content_digest().as_ref() != Some(recorded)).then(|| {
            format!(
                "these {split} samples are not the ones the run was made with (their files' \
                 hashes differ from run.toml's: segmented again since?)"
            )
        })
    }

    /// Reads `RUN/run.toml`.
    pub fn load(run: &Path) -> Result<Self> {
        let path = run.join(RUN_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let spec: RunSpec =
            toml::from_str(&text).map_err(|e| Error::config(&path, e.to_string()))?;
        // An edited run file must not reach the network's constructor with a bad value.
        spec.model
            .validate()
            .map_err(|e| Error::config(&path, format!("[model] {e}")))?;
        spec.train
            .validate()
            .map_err(|e| Error::config(&path, format!("[train] {e}")))?;
        Ok(spec)
    }

    /// The TOML text of the spec.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::config(Path::new(RUN_FILE), e.to_string()))
    }
}

/// Each split's content digest, `train`'s from the open `train` set.
fn samples_digests(
    samples: &Path,
    condition: Condition,
    train: &SampleSet,
) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut put = |set: &SampleSet| {
        if let Some(d) = set.content_digest() {
            out.insert(set.index().split.as_str().to_string(), d);
        }
    };
    put(train);
    for split in [Split::Validation, Split::Test] {
        if let Ok(set) = SampleSet::open(samples, condition, split) {
            put(&set);
        }
    }
    out
}

/// Most training samples the input standardisation is fitted on.
const SCALE_FIT_SAMPLES: usize = 4096;

/// Fits the per-channel input scales of `model` on (up to [`SCALE_FIT_SAMPLES`] evenly
/// spaced) samples of the training split `set`, as the network sees them at evaluation (no
/// augmentation). Deterministic: the same samples give the same scales.
pub fn fit_input_scale(model: &ModelConfig, set: &SampleSet) -> Result<InputScale> {
    let n = set.len();
    let take = n.min(SCALE_FIT_SAMPLES);
    let indices: Vec<usize> = (0..take).map(|i| i * n / take.max(1)).collect();
    let mut fit = InputScaleFit::new(model.n_in(), model.vehicle_input);
    for chunk in indices.chunks(256) {
        let windows = SplitWindows::from_batch(&set.batch(chunk)?, model.t_in, model.t_out);
        accumulate_scale(model, &windows.raw(false), &mut fit);
    }
    Ok(fit.finish())
}

/// The metrics of one epoch, one line of `metrics.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean training loss (MPJPE of the displacements, or of the positions with
    /// `train.loss = "positions"`, or the root of the mean squared joint distance with
    /// `"positions-squared"`; metres) over the epoch's samples.
    pub train_loss: f64,
    /// The same on the validation samples.
    pub validation_loss: f64,
    /// Validation JPE averaged over the protocol's horizons, mm (the selection metric).
    pub validation_jpe: f64,
    /// Validation metrics at each horizon.
    pub validation: MetricReport,
    /// Training samples seen this epoch.
    pub samples: usize,
    /// Wall time of the epoch (training and validation), seconds.
    pub seconds: f64,
    /// Training throughput.
    pub samples_per_second: f64,
    /// Whether this epoch is the best so far on validation.
    pub best: bool,
}

/// Where a run stands, saved in every checkpoint.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Completed epochs.
    pub epoch: usize,
    /// Best epoch on validation so far.
    pub best_epoch: Option<usize>,
    /// Its validation JPE (mm).
    pub best_validation_jpe: Option<f64>,
    /// Epochs since the best.
    pub epochs_without_improvement: usize,
    /// Whether early stopping ended the run.
    pub stopped_early: bool,
}

/// Progress of one batch, for progress displays.
#[derive(Debug, Clone, Copy)]
pub struct BatchProgress {
    pub epoch: usize,
    pub epochs: usize,
    pub batch: usize,
    pub batches: usize,
    pub loss: f32,
    pub samples_per_second: f64,
}

/// Receives the events of a training run (the CLI draws its progress bar and loss curve).
pub trait TrainObserver {
    /// Before the first epoch of this session: the folder being trained (a staging folder
    /// when a run is replaced), the spec and the state resumed from.
    fn started(
        &mut self,
        _run: &Path,
        _spec: &RunSpec,
        _state: &RunState,
        _train: usize,
        _val: usize,
    ) {
    }
    /// An epoch starts with this many batches.
    fn epoch_started(&mut self, _epoch: usize, _epochs: usize, _batches: usize) {}
    /// A training batch is done.
    fn batch_done(&mut self, _progress: &BatchProgress) {}
    /// Validation starts.
    fn validating(&mut self, _epoch: usize) {}
    /// An epoch and its checkpoint are done; `history` holds every epoch so far.
    fn epoch_done(&mut self, _record: &EpochRecord, _history: &[EpochRecord]) {}
    /// A table or comparison kept the run at `run`, trained and evaluated earlier, instead of
    /// training it.
    fn kept(&mut self, _run: &Path) {}
}

/// An observer that ignores everything.
pub struct Silent;
impl TrainObserver for Silent {}

/// Options of one training session.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// Stop after this many epochs of this session (the run can be resumed later).
    pub stop_after: Option<usize>,
}

impl SessionOptions {
    /// Refuses a session that could train nothing (`stop_after` of 0 epochs).
    fn check(&self, run: &Path) -> Result<()> {
        if self.stop_after == Some(0) {
            return Err(Error::config(
                run,
                "a session stops after at least 1 epoch (stop_after 0 would train nothing)",
            ));
        }
        Ok(())
    }
}

/// How a training session ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOutcome {
    pub state: RunState,
    pub history: Vec<EpochRecord>,
    /// Whether the run has reached its last epoch or stopped early.
    pub finished: bool,
}

/// Creates the run folder `run` with its `run.toml` (an error if the folder holds anything,
/// unless `overwrite` and it is an earlier run).
pub fn create_run(run: &Path, spec: &RunSpec, overwrite: bool) -> Result<()> {
    let staged = StagedDir::create(run, overwrite, &RUN)?;
    let path = staged.path().join(RUN_FILE);
    std::fs::write(&path, spec.to_toml()?).map_err(|e| Error::io(&path, e))?;
    staged.publish()?;
    Ok(())
}

/// Creates the run `spec` at `run` and trains it for one session. An earlier run at `run`
/// (with `overwrite`) is replaced only when the new session ends without error: the new
/// run trains in a staging folder beside it and is published at the end. A new run that
/// fails before its first checkpoint leaves nothing behind, so the same command can be run
/// again; a later failure keeps it for resuming.
pub fn train_new_run(
    run: &Path,
    spec: &RunSpec,
    overwrite: bool,
    device: &Device,
    opts: &SessionOptions,
    observer: &mut dyn TrainObserver,
) -> Result<TrainOutcome> {
    opts.check(run)?;
    let replacing = overwrite && std::fs::read_dir(run).is_ok_and(|mut d| d.next().is_some());
    if replacing {
        let staged = StagedDir::create(run, true, &RUN)?;
        create_run(staged.path(), spec, false)?;
        let outcome =
            train_run(staged.path(), device, opts, observer).map_err(|e| Error::Session {
                message: format!(
                    "the new run failed; the earlier run at {} is unchanged",
                    run.display()
                ),
                source: Box::new(e),
            })?;
        staged.publish()?;
        return Ok(outcome);
    }
    create_run(run, spec, overwrite)?;
    match train_run(run, device, opts, observer) {
        Err(e) if !run.join(CHECKPOINT_DIR).exists() => {
            let _ = std::fs::remove_dir_all(run);
            Err(Error::Session {
                message: format!(
                    "no epoch finished, so {} was not kept: fix the cause and run the same \
                     command again",
                    run.display()
                ),
                source: Box::new(e),
            })
        }
        other => other,
    }
}

/// Sets the number of epochs of the run at `run` (to extend a finished run before
/// resuming it); the run file is rewritten only when it changes.
pub fn set_run_epochs(run: &Path, epochs: usize) -> Result<()> {
    let mut spec = RunSpec::load(run)?;
    if spec.train.epochs != epochs {
        spec.train.epochs = epochs;
        write_file_atomic(&run.join(RUN_FILE), spec.to_toml()?.as_bytes())?;
    }
    Ok(())
}

/// A seed for stream `stream` of `epoch` (SplitMix64 of the run seed and both), so that an
/// epoch's randomness does not depend on what happened before it.
fn derive_seed(seed: u64, epoch: usize, stream: u64) -> u64 {
    let mut z = seed
        ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Training batches prepared ahead of the step on the preparing thread.
const PREFETCH_BATCHES: usize = 2;
const STREAM_SHUFFLE: u64 = 1;
const STREAM_DROPOUT: u64 = 2;
const STREAM_BATCH: u64 = 3;
const STREAM_VALIDATION: u64 = 4;
const STREAM_INIT: u64 = 5;

/// The last checkpoint of a run, if any: model (with its saved parameter ids), trainer and
/// state. A checkpoint interrupted while being replaced is found beside the folder.
fn load_checkpoint(
    run: &Path,
    spec: &RunSpec,
    device: &Device,
) -> Result<Option<(VehPoseModel, Trainer, RunState)>> {
    let mut dir = run.join(CHECKPOINT_DIR);
    if !dir.join(STATE_FILE).is_file() {
        // A crash between the two renames of a replacement leaves the previous checkpoint
        // renamed aside as `.checkpoint.old-*`.
        let aside = std::fs::read_dir(run)
            .map_err(|e| Error::io(run, e))?
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .find(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(".checkpoint.old-"))
                    && p.join(STATE_FILE).is_file()
            });
        match aside {
            Some(p) => dir = p,
            None => return Ok(None),
        }
    }
    let state_path = dir.join(STATE_FILE);
    let text = std::fs::read_to_string(&state_path).map_err(|e| Error::io(&state_path, e))?;
    let state: RunState =
        serde_json::from_str(&text).map_err(|e| Error::config(&state_path, e.to_string()))?;
    let mut model = spec.model.init(device);
    let weights = dir.join("model.bpk");
    let mut store = BurnpackStore::from_file(&weights);
    let applied = model
        .load_from(&mut store)
        .map_err(|e| Error::weights(&weights, format!("{e:?}")))?;
    if !applied.errors.is_empty() || !applied.missing.is_empty() {
        return Err(Error::weights(
            &weights,
            format!("does not match the run's network: {applied:?}"),
        ));
    }
    let mut trainer = Trainer::new(spec.train.learning_rate);
    trainer.load(&dir.join("optimizer.bpk"))?;
    Ok(Some((model, trainer, state)))
}

fn save_checkpoint(
    run: &Path,
    model: &VehPoseModel,
    trainer: &Trainer,
    state: &RunState,
) -> Result<()> {
    let staged = StagedDir::create(&run.join(CHECKPOINT_DIR), true, &CHECKPOINT)?;
    let dir = staged.path();
    let weights = dir.join("model.bpk");
    let mut store = BurnpackStore::from_file(&weights).overwrite(true);
    model
        .save_into(&mut store)
        .map_err(|e| Error::weights(&weights, format!("{e:?}")))?;
    trainer.save(&dir.join("optimizer.bpk"))?;
    model
        .config()
        .save(dir.join(crate::CONFIG_FILE))
        .map_err(|e| Error::io(dir, e))?;
    let json = serde_json::to_string_pretty(state).expect("state serialises");
    let path = dir.join(STATE_FILE);
    std::fs::write(&path, json).map_err(|e| Error::io(&path, e))?;
    staged.publish()?;
    Ok(())
}

fn save_best(run: &Path, model: &VehPoseModel, record: &EpochRecord) -> Result<()> {
    let staged = StagedDir::create(&run.join(BEST_DIR), true, &BEST)?;
    crate::save_model(model, staged.path())
        .map_err(|e| Error::weights(staged.path(), e.to_string()))?;
    let path = staged.path().join("best.json");
    let json = serde_json::to_string_pretty(record).expect("record serialises");
    std::fs::write(&path, json).map_err(|e| Error::io(&path, e))?;
    staged.publish()?;
    Ok(())
}

/// Reads `metrics.jsonl` (absent: empty).
pub fn read_metrics(run: &Path) -> Result<Vec<EpochRecord>> {
    let path = run.join(METRICS_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(&path, e)),
    };
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| Error::input(&path, format!("line {}", i + 1), e.to_string()))
        })
        .collect()
}

fn write_metrics(run: &Path, history: &[EpochRecord]) -> Result<()> {
    let mut text = String::new();
    for r in history {
        text.push_str(&serde_json::to_string(r).expect("record serialises"));
        text.push('\n');
    }
    write_file_atomic(&run.join(METRICS_FILE), text.as_bytes())?;
    Ok(())
}

/// The fixed validation subset of a run (all samples, or `max_validation` of them chosen
/// by the run seed), in increasing order.
fn validation_indices(n: usize, train: &TrainConfig) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    if let Some(m) = train.max_validation.filter(|&m| m < n) {
        idx.shuffle(&mut ChaCha8Rng::seed_from_u64(derive_seed(
            train.seed,
            0,
            STREAM_VALIDATION,
        )));
        idx.truncate(m);
        idx.sort_unstable();
    }
    idx
}

/// The training and validation splits of a run's condition; an error naming the folder
/// when either is empty (model selection needs validation samples).
fn open_training_sets(spec: &RunSpec) -> Result<(SampleSet, SampleSet)> {
    let cond = spec.condition;
    let train_set = SampleSet::open(&spec.samples, cond, Split::Train)?;
    let val_set = SampleSet::open(&spec.samples, cond, Split::Validation)?;
    for set in [&train_set, &val_set] {
        crate::eval::check_skeleton(&spec.model, set.skeleton(), set.dir())?;
        spec.check_samples(set)?;
    }
    if train_set.is_empty() {
        return Err(Error::config(
            train_set.dir(),
            format!("no training samples of {cond}"),
        ));
    }
    if val_set.is_empty() {
        return Err(Error::config(
            val_set.dir(),
            format!(
                "no validation samples of {cond}: model selection needs a validation split \
                 (segment with a validation fraction above 0)"
            ),
        ));
    }
    Ok((train_set, val_set))
}

/// The run's last checkpoint, or a new network (seeded from the run seed), optimizer and
/// state.
fn start_or_resume(
    run: &Path,
    spec: &RunSpec,
    device: &Device,
) -> Result<(VehPoseModel, Trainer, RunState)> {
    let tc = &spec.train;
    let (model, mut trainer, state) = match load_checkpoint(run, spec, device)? {
        Some(c) => c,
        None => {
            device.seed(derive_seed(tc.seed, 0, STREAM_INIT));
            (
                spec.model.init(device),
                Trainer::new(tc.learning_rate),
                RunState::default(),
            )
        }
    };
    trainer.lr = tc.learning_rate;
    Ok((model, trainer, state))
}

/// What one epoch's training steps gave.
struct EpochSteps {
    model: VehPoseModel,
    loss_sum: f64,
    seen: usize,
    seconds: f64,
}

/// One epoch's training steps over the shuffled training split (paper §4.2), the batches
/// prepared (read, DCT, body partition, TRPE) on a second thread up to PREFETCH_BATCHES
/// ahead of the step, in order, each from its own seeded generator so that it is the same
/// whichever thread makes it. A non-finite loss stops with the last good checkpoint named.
#[allow(clippy::too_many_arguments)]
fn train_epoch(
    run: &Path,
    spec: &RunSpec,
    train_set: &SampleSet,
    device: &Device,
    mut model: VehPoseModel,
    trainer: &mut Trainer,
    (epoch, last_good_epoch): (usize, usize),
    started: Instant,
    observer: &mut dyn TrainObserver,
) -> Result<EpochSteps> {
    let tc = &spec.train;
    let (t_in, t_out) = (spec.model.t_in, spec.model.t_out);
    device.seed(derive_seed(tc.seed, epoch, STREAM_DROPOUT));
    let mut order: Vec<usize> = (0..train_set.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(derive_seed(
        tc.seed,
        epoch,
        STREAM_SHUFFLE,
    )));
    let mut batches: Vec<&[usize]> = order.chunks(tc.batch_size).collect();
    if let Some(m) = tc.max_batches {
        batches.truncate(m);
    }
    observer.epoch_started(epoch, tc.epochs, batches.len());
    let (mut loss_sum, mut seen) = (0.0f64, 0usize);
    let prepare = |b: usize, chunk: &[usize]| -> Result<Batch> {
        let mut rng =
            ChaCha8Rng::seed_from_u64(derive_seed(tc.seed, epoch, STREAM_BATCH) ^ b as u64);
        let mut windows = SplitWindows::from_batch(&train_set.batch(chunk)?, t_in, t_out);
        if tc.rotate {
            windows.rotate_random(&mut rng);
        }
        windows.jitter_frame(tc.frame_jitter_deg, &mut rng);
        if tc.vehicle_dropout > 0.0 && rand::Rng::random::<f64>(&mut rng) < tc.vehicle_dropout {
            windows.vehicles = 0;
            windows.corners.clear();
        }
        Ok(Batch::prepare(
            &spec.model,
            &windows.raw(true),
            &mut IdentityRule::Random(&mut rng),
            device,
        ))
    };
    model = std::thread::scope(|scope| -> Result<VehPoseModel> {
        let (ready, next) = std::sync::mpsc::sync_channel(PREFETCH_BATCHES);
        let prepare = &prepare;
        let batches = &batches;
        scope.spawn(move || {
            for (b, chunk) in batches.iter().enumerate() {
                // A closed channel: the training step stopped on an error.
                if ready.send(prepare(b, chunk)).is_err() {
                    break;
                }
            }
        });
        for (b, chunk) in batches.iter().enumerate() {
            let batch = next
                .recv()
                .expect("the preparing thread sends every batch or panics")?;
            trainer.lr = tc.lr_schedule.rate(
                tc.learning_rate,
                ((epoch - 1) * batches.len() + b) as f64
                    / (tc.epochs * batches.len()).saturating_sub(1).max(1) as f64,
            );
            let (m, loss) = trainer.step_on(model, &batch, tc.loss);
            model = m;
            if !loss.is_finite() {
                let last_good = if last_good_epoch == 0 {
                    "none: the first epoch failed".to_string()
                } else {
                    format!(
                        "epoch {last_good_epoch} in {}",
                        run.join(CHECKPOINT_DIR).display()
                    )
                };
                return Err(Error::NonFiniteLoss {
                    epoch,
                    batch: b + 1,
                    value: loss,
                    last_good,
                });
            }
            loss_sum += loss as f64 * chunk.len() as f64;
            seen += chunk.len();
            observer.batch_done(&BatchProgress {
                epoch,
                epochs: tc.epochs,
                batch: b + 1,
                batches: batches.len(),
                loss,
                samples_per_second: seen as f64 / started.elapsed().as_secs_f64(),
            });
        }
        Ok(model)
    })?;
    Ok(EpochSteps {
        model,
        loss_sum,
        seen,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// Scores the epoch's network on the validation samples, keeps it as the best when its
/// JPE is the lowest so far, and updates the early-stopping state. Returns the epoch's
/// record.
#[allow(clippy::too_many_arguments)]
fn validate_epoch(
    run: &Path,
    spec: &RunSpec,
    (val_set, val_idx): (&SampleSet, &[usize]),
    eval_device: &Device,
    steps: &EpochSteps,
    epoch: usize,
    started: Instant,
    state: &mut RunState,
) -> Result<EpochRecord> {
    let tc = &spec.train;
    let valid = steps.model.valid();
    let ev: Evaluation = evaluate(
        &valid,
        val_set,
        val_idx,
        &spec.protocol.horizons,
        tc.eval_batch_size,
        eval_device,
    )?;
    let jpe = ev.model.overall.jpe;
    let best = state.best_validation_jpe.is_none_or(|b| jpe < b);
    let record = EpochRecord {
        epoch,
        train_loss: steps.loss_sum / steps.seen.max(1) as f64,
        validation_loss: ev.loss,
        validation_jpe: jpe,
        validation: ev.model,
        samples: steps.seen,
        seconds: started.elapsed().as_secs_f64(),
        samples_per_second: steps.seen as f64 / steps.seconds.max(1e-9),
        best,
    };
    if best {
        save_best(run, &valid, &record)?;
        state.best_epoch = Some(epoch);
        state.best_validation_jpe = Some(jpe);
        state.epochs_without_improvement = 0;
    } else {
        state.epochs_without_improvement += 1;
    }
    state.epoch = epoch;
    if tc
        .patience
        .is_some_and(|p| state.epochs_without_improvement >= p)
    {
        state.stopped_early = true;
    }
    Ok(record)
}

/// Trains (or resumes) the run in `run` on `device` (an autodiff device) until its last
/// epoch, early stopping, or `options.stop_after` epochs of this session.
pub fn train_run(
    run: &Path,
    device: &Device,
    options: &SessionOptions,
    observer: &mut dyn TrainObserver,
) -> Result<TrainOutcome> {
    options.check(run)?;
    let spec = RunSpec::load(run)?;
    let tc = &spec.train;
    let (train_set, val_set) = open_training_sets(&spec)?;
    let (mut model, mut trainer, mut state) = start_or_resume(run, &spec, device)?;
    let mut history: Vec<EpochRecord> = read_metrics(run)?
        .into_iter()
        .filter(|r| r.epoch <= state.epoch)
        .collect();
    let val_idx = validation_indices(val_set.len(), tc);
    observer.started(run, &spec, &state, train_set.len(), val_idx.len());
    let eval_device = device.clone().inner();
    let mut session_epochs = 0;
    while state.epoch < tc.epochs && !state.stopped_early {
        if options.stop_after.is_some_and(|s| session_epochs >= s) {
            break;
        }
        let epoch = state.epoch + 1;
        let started = Instant::now();
        let steps = train_epoch(
            run,
            &spec,
            &train_set,
            device,
            model,
            &mut trainer,
            (epoch, state.epoch),
            started,
            observer,
        )?;
        observer.validating(epoch);
        let record = validate_epoch(
            run,
            &spec,
            (&val_set, &val_idx),
            &eval_device,
            &steps,
            epoch,
            started,
            &mut state,
        )?;
        model = steps.model;
        history.push(record);
        // The log first: a crash before the checkpoint leaves a line the resume drops.
        write_metrics(run, &history)?;
        save_checkpoint(run, &model, &trainer, &state)?;
        session_epochs += 1;
        observer.epoch_done(history.last().expect("pushed"), &history);
    }
    let finished = state.epoch >= tc.epochs || state.stopped_early;
    Ok(TrainOutcome {
        state,
        history,
        finished,
    })
}

/// Loads the best model of a run (or its last checkpoint with `last`) onto `device`.
pub fn load_run_model(run: &Path, last: bool, device: &Device) -> Result<VehPoseModel> {
    if last {
        let spec = RunSpec::load(run)?;
        return load_checkpoint(run, &spec, device)?
            .map(|(m, _, _)| m)
            .ok_or_else(|| {
                Error::config(run, "has no checkpoint yet (train it first)".to_string())
            });
    }
    let dir = run.join(BEST_DIR);
    if !dir.join(crate::WEIGHTS_FILE).is_file() {
        return Err(Error::config(
            run,
            "has no best model yet: no epoch has finished (train it first)",
        ));
    }
    crate::load_model(&dir, device).map_err(|e| Error::weights(&dir, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_differ_by_epoch_and_stream() {
        let a = derive_seed(7, 1, STREAM_SHUFFLE);
        assert_ne!(a, derive_seed(7, 2, STREAM_SHUFFLE));
        assert_ne!(a, derive_seed(7, 1, STREAM_DROPOUT));
        assert_ne!(a, derive_seed(8, 1, STREAM_SHUFFLE));
        assert_eq!(a, derive_seed(7, 1, STREAM_SHUFFLE));
    }

    #[test]
    fn validation_subset_is_fixed_and_sorted() {
        let t = TrainConfig {
            max_validation: Some(5),
            ..TrainConfig::default()
        };
        let a = validation_indices(100, &t);
        assert_eq!(a.len(), 5);
        assert!(a.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(a, validation_indices(100, &t));
        assert_eq!(validation_indices(3, &t), vec![0, 1, 2]);
    }
}
