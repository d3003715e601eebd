//! Training runs end to end on a small synthetic sample set: the same seed gives the same
//! metrics twice, a run stopped after epoch k and resumed ends exactly like an uninterrupted
//! one, checkpoints and the best model are where they should be, a NaN loss stops the run
//! with its last checkpoint intact, and evaluation reports the model beside the baselines.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use vehpose_data::format::{SceneSet, WriteOptions};
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::Split;
use vehpose_data::segment::{Protocol, SegmentConfig, SegmentSetOptions, segment_set};
use vehpose_data::synth::{SynthConfig, generate_set};
use vehpose_model::experiments::{EvalOptions, eval_run};
use vehpose_model::inputs::VehicleInput;
use vehpose_model::run::{
    EpochRecord, Preset, RunSpec, SessionOptions, Silent, SpecOverrides, TrainOutcome, create_run,
    load_run_model, read_metrics, set_run_epochs, train_run,
};
use vehpose_model::train::{LossTarget, LrSchedule};
use vehpose_model::{Error, Variant, evaluate, inference_device, training_device};

const COND: Condition = Condition { np: 1, k: 1 };

/// One test's tensor work at a time in this process. The backend's random generator
/// (weights, dropout) is one per process, and its arithmetic is exact to the last bit only
/// when nothing else computes beside it: an evaluation in a parallel test made two runs of
/// the same seed differ from epoch 2 (CI, December 2026). Every test holds this for its
/// whole body; they take a few seconds in all.
fn backend_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Six synthetic scenes of 8 s at 10 Hz in `skeleton` at `dir/scenes`, segmented at the
/// native protocol (stride 10) into `dir/samples`; returns the sample folder.
fn synth_samples(dir: &Path, skeleton: vehpose_data::Skeleton) -> PathBuf {
    let scenes = dir.join("scenes");
    let cfg = SynthConfig {
        scenes: 6,
        seed: 3,
        fps: 10.0,
        duration_s: 8.0,
        ..SynthConfig::default()
    };
    let write = WriteOptions {
        skeleton,
        ..WriteOptions::default()
    };
    generate_set(&cfg, &scenes, write).unwrap();
    let set = SceneSet::open(&scenes).unwrap();
    assert_eq!(set.skeleton(), skeleton);
    let out = dir.join("samples");
    let mut seg = SegmentConfig::new(Protocol::native10hz());
    seg.stride = 10;
    let report = segment_set(&set, &seg, &out, &SegmentSetOptions::default()).unwrap();
    assert_eq!(report.skeleton, skeleton);
    out
}

/// A sample folder shared by the tests of this file (built once).
fn samples() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = synth_samples(tmp.path(), vehpose_data::Skeleton::Mrt);
        (tmp, out)
    })
    .1
}

fn spec(variant: Variant, epochs: usize, seed: u64) -> RunSpec {
    let mut spec = RunSpec::resolve(
        samples(),
        COND,
        variant,
        None,
        &SpecOverrides {
            preset: Some(Preset::Tiny),
            epochs: Some(epochs),
            seed: Some(seed),
            grouping: None,
        },
    )
    .unwrap();
    spec.train.learning_rate = 1e-3;
    spec.train.batch_size = 8;
    spec.train.max_batches = Some(4);
    spec.train.max_validation = Some(24);
    spec
}

/// Creates and trains a run to its end, stopping after each of `stops` epochs first (the
/// caller holds [`backend_lock`]).
/// One training session of the run at `dir` to its end, without output.
fn train_silently(dir: &Path) -> Result<TrainOutcome, Error> {
    train_run(
        dir,
        &training_device(),
        &SessionOptions::default(),
        &mut Silent,
    )
}

fn run_to_end(dir: &Path, spec: &RunSpec, stops: &[usize]) -> Vec<EpochRecord> {
    create_run(dir, spec, false).unwrap();
    for &s in stops {
        let out = train_run(
            dir,
            &training_device(),
            &SessionOptions {
                stop_after: Some(s),
            },
            &mut Silent,
        )
        .unwrap();
        assert!(!out.finished);
    }
    let out = train_silently(dir).unwrap();
    assert!(out.finished);
    out.history
}

/// The deterministic part of a record (not the wall times).
fn numbers(h: &[EpochRecord]) -> Vec<(usize, f64, f64, f64, bool)> {
    h.iter()
        .map(|r| {
            (
                r.epoch,
                r.train_loss,
                r.validation_loss,
                r.validation_jpe,
                r.best,
            )
        })
        .collect()
}

/// The best model's tensors by name (the file's header order is not significant).
fn weights(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let bytes = std::fs::read(dir.join("best").join("model.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    st.tensors()
        .into_iter()
        .map(|(name, view)| (name, view.data().to_vec()))
        .collect()
}

fn same_weights(a: &Path, b: &Path) -> bool {
    let (wa, wb) = (weights(a), weights(b));
    assert!(!wa.is_empty());
    wa == wb
}

#[test]
fn same_seed_same_metrics_and_resume_equals_uninterrupted() {
    let _turn = backend_lock();
    let tmp = tempfile::tempdir().unwrap();
    // The learning rate follows a schedule over the whole run: resuming must find its place.
    let mut s = spec(Variant::Full, 3, 11);
    s.train.lr_schedule = LrSchedule::Cosine;
    let a = run_to_end(&tmp.path().join("a"), &s, &[]);
    let b = run_to_end(&tmp.path().join("b"), &s, &[]);
    assert_eq!(a.len(), 3);
    assert_eq!(numbers(&a), numbers(&b), "same seed, same metrics");
    assert!(
        same_weights(&tmp.path().join("a"), &tmp.path().join("b")),
        "same weights"
    );

    // Stopped after epoch 1, then after epoch 2, then resumed to the end.
    let c = run_to_end(&tmp.path().join("c"), &s, &[1, 1]);
    assert_eq!(numbers(&a), numbers(&c), "resumed run, same metrics");
    assert!(
        same_weights(&tmp.path().join("a"), &tmp.path().join("c")),
        "same weights"
    );
    let last = |d: &str| {
        let m = load_run_model(&tmp.path().join(d), true, &inference_device()).unwrap();
        let set = SampleSet::open(samples(), COND, Split::Test).unwrap();
        let idx: Vec<usize> = (0..set.len().min(16)).collect();
        evaluate(&m, &set, &idx, &[2, 6, 10], 8, &inference_device()).unwrap()
    };
    assert_eq!(last("a"), last("c"), "last checkpoints agree");

    // Another seed gives another run.
    let d = run_to_end(&tmp.path().join("d"), &spec(Variant::Full, 3, 12), &[]);
    assert_ne!(numbers(&a), numbers(&d));
}

#[test]
fn a_run_folder_holds_config_checkpoint_best_and_log() {
    let _turn = backend_lock();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let h = run_to_end(&dir, &spec(Variant::Tbiformer, 2, 1), &[]);
    for f in [
        "run.toml",
        "metrics.jsonl",
        "checkpoint/model.bpk",
        "checkpoint/optimizer.bpk",
        "checkpoint/state.json",
        "checkpoint/config.json",
        "best/model.safetensors",
        "best/config.json",
        "best/best.json",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let lines = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 2);
    assert!(h[0].best);
    // The run configuration round-trips.
    assert_eq!(
        RunSpec::load(&dir).unwrap().model.variant,
        Variant::Tbiformer
    );
    // A second run into the same folder is refused.
    assert!(create_run(&dir, &spec(Variant::Tbiformer, 2, 1), false).is_err());
    // Training a finished run again does nothing.
    let again = train_silently(&dir).unwrap();
    assert!(again.finished);
    assert_eq!(numbers(&again.history), numbers(&h));
}

#[test]
fn a_nan_loss_stops_the_run_and_keeps_the_last_checkpoint() {
    let _turn = backend_lock();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut s = spec(Variant::Full, 3, 2);
    create_run(&dir, &s, false).unwrap();
    train_run(
        &dir,
        &training_device(),
        &SessionOptions {
            stop_after: Some(1),
        },
        &mut Silent,
    )
    .unwrap();
    let before = std::fs::read(dir.join("checkpoint/model.bpk")).unwrap();
    // An absurd learning rate makes the weights, then the loss, overflow.
    s.train.learning_rate = 1e30;
    std::fs::write(dir.join("run.toml"), s.to_toml().unwrap()).unwrap();
    let err = train_silently(&dir).unwrap_err();
    assert!(
        matches!(err, Error::NonFiniteLoss { epoch: 2, .. }),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("epoch 2") && msg.contains("epoch 1 in"),
        "{msg}"
    );
    assert_eq!(
        std::fs::read(dir.join("checkpoint/model.bpk")).unwrap(),
        before
    );
}

/// A run records its samples' content: segmenting them again as they were changes nothing;
/// with another stride a resumed session is refused (it would train on other samples) and an
/// evaluation still runs (with a warning).
#[test]
fn a_run_refuses_to_resume_on_samples_segmented_again_differently() {
    let _turn = backend_lock();
    let tmp = tempfile::tempdir().unwrap();
    let samples = synth_samples(tmp.path(), vehpose_data::Skeleton::Mrt);
    let mut spec = RunSpec::resolve(
        &samples,
        COND,
        Variant::Full,
        None,
        &SpecOverrides {
            preset: Some(Preset::Tiny),
            epochs: Some(1),
            ..SpecOverrides::default()
        },
    )
    .unwrap();
    assert_eq!(
        spec.samples_digest.keys().collect::<Vec<_>>(),
        ["test", "train", "validation"]
    );
    spec.train.max_batches = Some(2);
    let run = tmp.path().join("run");
    create_run(&run, &spec, false).unwrap();
    train_silently(&run).unwrap();
    let segment_again = |stride: usize| {
        let set = SceneSet::open(&tmp.path().join("scenes")).unwrap();
        let mut seg = SegmentConfig::new(Protocol::native10hz());
        seg.stride = stride;
        let opts = SegmentSetOptions {
            overwrite: true,
            ..SegmentSetOptions::default()
        };
        segment_set(&set, &seg, &samples, &opts).unwrap();
    };
    segment_again(10);
    set_run_epochs(&run, 2).unwrap();
    train_silently(&run).unwrap();
    segment_again(7);
    set_run_epochs(&run, 3).unwrap();
    let e = train_silently(&run).expect_err("other samples").to_string();
    assert!(e.contains("not the ones the run was made with"), "{e}");
    assert_eq!(read_metrics(&run).unwrap().len(), 2, "nothing trained");
    let opts = EvalOptions {
        reliance: false,
        ..EvalOptions::default()
    };
    assert!(eval_run(&run, &opts, &inference_device()).is_ok());
}

#[test]
fn an_edited_run_file_with_a_bad_value_is_refused_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut s = spec(Variant::Full, 1, 2);
    create_run(&dir, &s, false).unwrap();
    s.model.heads = s.model.d_model + 1;
    std::fs::write(dir.join("run.toml"), s.to_toml().unwrap()).unwrap();
    let err = train_silently(&dir).unwrap_err().to_string();
    assert!(
        err.contains("run.toml") && err.contains("[model] heads"),
        "{err}"
    );
    s.model.heads = 1;
    s.train.batch_size = 0;
    std::fs::write(dir.join("run.toml"), s.to_toml().unwrap()).unwrap();
    let err = RunSpec::load(&dir).unwrap_err().to_string();
    assert!(err.contains("[train] batch_size"), "{err}");
}

#[test]
fn evaluation_reports_model_and_baselines_on_the_same_samples() {
    let _turn = backend_lock();
    let set = SampleSet::open(samples(), COND, Split::Test).unwrap();
    assert!(set.len() > 4);
    let cfg = spec(Variant::Full, 1, 0).model;
    let model = cfg.init(&inference_device());
    let idx: Vec<usize> = (0..set.len()).collect();
    let ev = evaluate(&model, &set, &idx, &[2, 6, 10], 7, &inference_device()).unwrap();
    assert_eq!(ev.samples, set.len());
    for r in [&ev.model, &ev.zero_velocity, &ev.constant_velocity] {
        assert_eq!(r.samples, set.len());
        assert_eq!(r.horizons.len(), 3);
        assert!((r.horizons[2].seconds - 1.0).abs() < 1e-9);
    }
    // The baselines do not depend on the batch size; the model's numbers neither.
    let ev2 = evaluate(&model, &set, &idx, &[2, 6, 10], 64, &inference_device()).unwrap();
    assert_eq!(ev.zero_velocity, ev2.zero_velocity);
    assert!((ev.model.overall.jpe - ev2.model.overall.jpe).abs() < 1e-3);
    // Errors grow with the horizon for the zero-velocity baseline on walking people.
    let z = &ev.zero_velocity.horizons;
    assert!(z[0].jpe < z[1].jpe && z[1].jpe < z[2].jpe);
    // The risk flag: one pair per sample and vehicle, each forecast's tally over all pairs,
    // agreeing with the truth's count; the same for every batch size.
    let risk = ev.risk.as_ref().expect("samples with vehicles");
    assert_eq!(risk.pairs, set.len() * COND.k);
    for t in [&risk.model, &risk.constant_velocity] {
        let total = t.true_positive + t.false_positive + t.false_negative + t.true_negative;
        assert_eq!(total, risk.pairs);
        assert_eq!(t.true_positive + t.false_negative, risk.truth_flagged);
    }
    assert_eq!(
        ev.risk.as_ref().unwrap().constant_velocity,
        ev2.risk.as_ref().unwrap().constant_velocity
    );
    assert!(risk.markdown().contains("| constant velocity |"));
}

/// JPE written as a user's own metric: the mean joint distance of one pose.
struct MyJpe;
impl vehpose_data::metrics::PoseMetric for MyJpe {
    fn name(&self) -> &str {
        "my-jpe"
    }
    fn pose_error(&self, pred: &[f32], truth: &[f32]) -> f64 {
        let d = |j: usize| {
            (0..3)
                .map(|a| (pred[j * 3 + a] as f64 - truth[j * 3 + a] as f64).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        (0..15).map(d).sum::<f64>() / 15.0
    }
}

/// A new metric is a `PoseMetric` registered for an evaluation: it is scored for the network
/// and both baselines, and (written as JPE) gives the built-in JPE.
#[test]
fn a_metric_registered_through_the_public_api_is_scored_beside_the_built_in_ones() {
    use vehpose_data::metrics::RegisteredMetric;
    let _turn = backend_lock();
    let set = SampleSet::open(samples(), COND, Split::Test).unwrap();
    let model = spec(Variant::Full, 1, 0).model.init(&inference_device());
    let idx: Vec<usize> = (0..set.len()).collect();
    let metrics = [RegisteredMetric::new(MyJpe)];
    let ev = vehpose_model::eval::evaluate_with(
        &model,
        &set,
        &idx,
        &[2, 6, 10],
        16,
        &metrics,
        &inference_device(),
    )
    .unwrap();
    for r in [&ev.model, &ev.zero_velocity, &ev.constant_velocity] {
        let [mine] = &r.extra[..] else {
            panic!("one extra metric: {:?}", r.extra)
        };
        assert_eq!(mine.name, "my-jpe");
        for (h, v) in r.horizons.iter().zip(&mine.horizons) {
            assert!((h.jpe - v).abs() < 1e-6, "{} vs {v}", h.jpe);
        }
        assert!((r.overall.jpe - mine.overall).abs() < 1e-6);
    }
    let md = vehpose_model::eval::evaluation_markdown("t", &[("full", &ev.model)]);
    assert!(
        md.contains("my-jpe 1.0s") && md.contains("my-jpe overall"),
        "{md}"
    );
}

#[test]
fn a_config_file_sets_model_and_training_fields_and_bad_ones_are_named() {
    let _turn = backend_lock();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("c.toml");
    std::fs::write(
        &path,
        "preset = \"small\"\n[model]\nd_model = 32\nheads = 4\nvehicle_input = \"approach\"\n[train]\nepochs = 3\nlearning_rate = 1e-4\nlr_schedule = \"cosine\"\nloss = \"positions\"\n",
    )
    .unwrap();
    let s = RunSpec::resolve(
        samples(),
        COND,
        Variant::Full,
        Some(&path),
        &SpecOverrides::default(),
    )
    .unwrap();
    assert_eq!((s.model.d_model, s.model.heads, s.model.d_ff), (32, 4, 256));
    assert_eq!((s.train.epochs, s.train.learning_rate), (3, 1e-4));
    assert_eq!(
        (s.train.lr_schedule, s.train.loss, s.model.vehicle_input),
        (
            LrSchedule::Cosine,
            LossTarget::Positions,
            VehicleInput::Approach
        )
    );
    assert_eq!(
        (s.model.t_in, s.model.t_out),
        (20, 10),
        "lengths from the protocol"
    );
    for (text, needle) in [
        ("[model]\nd_modle = 3\n", "d_modle"),
        ("[train]\nepochz = 3\n", "epochz"),
        ("[model]\nt_in = 50\n", "t_in"),
        ("[train]\nlearning_rate = -1.0\n", "learning_rate"),
        ("preset = \"huge\"\n", "huge"),
        ("[train]\nlr_schedule = \"linear\"\n", "linear"),
        ("[train]\nloss = \"angles\"\n", "angles"),
    ] {
        std::fs::write(&path, text).unwrap();
        let err = resolve_error(&path);
        assert!(
            err.contains("c.toml") && err.contains(needle),
            "{text:?}: {err}"
        );
    }
}

/// The message of resolving `full` on the shared samples with the configuration file `path`,
/// which must be refused.
fn resolve_error(path: &Path) -> String {
    RunSpec::resolve(
        samples(),
        COND,
        Variant::Full,
        Some(path),
        &SpecOverrides::default(),
    )
    .unwrap_err()
    .to_string()
}

/// A run spec from a configuration file's text (tiny preset, a short schedule).
fn spec_from(text: &str, variant: Variant, dir: &Path) -> RunSpec {
    let path = dir.join("run-config.toml");
    std::fs::write(&path, text).unwrap();
    let mut s = RunSpec::resolve(
        samples(),
        COND,
        variant,
        Some(&path),
        &SpecOverrides {
            preset: Some(Preset::Tiny),
            epochs: Some(1),
            seed: Some(5),
            grouping: None,
        },
    )
    .unwrap();
    s.train.batch_size = 8;
    s.train.max_batches = Some(2);
    s.train.max_validation = Some(16);
    s
}

#[test]
fn input_standardisation_is_fitted_saved_with_the_run_and_restored() {
    let _turn = backend_lock();
    let tmp = tempfile::tempdir().unwrap();
    let text = "[model]\nstandardize = true\nvehicle_input = \"relative\"\nframe = \"facing\"\n";
    let s = spec_from(text, Variant::Full, tmp.path());
    let scale = s.model.input_scale.clone().expect("fitted when resolved");
    assert!(
        scale
            .validate(s.model.n_in(), s.model.vehicle_input)
            .is_ok()
    );
    assert!(
        scale.pedestrian[0][0] > 0.0 && scale.vehicle[0][0] > 1.0,
        "{scale:?}"
    );
    // Fitting is deterministic.
    assert_eq!(spec_from(text, Variant::Full, tmp.path()).model, s.model);
    let dir = tmp.path().join("run");
    create_run(&dir, &s, false).unwrap();
    train_silently(&dir).unwrap();
    assert_eq!(
        RunSpec::load(&dir).unwrap().model.input_scale,
        Some(scale.clone())
    );
    for last in [false, true] {
        let m = load_run_model(&dir, last, &inference_device()).unwrap();
        assert_eq!(
            m.config().input_scale.as_ref(),
            Some(&scale),
            "last = {last}"
        );
        assert!(m.config().standardize);
    }
    // A scale written by hand is refused: it is fitted.
    let path = tmp.path().join("bad.toml");
    std::fs::write(&path, "[model]\ninput_scale = 3\n").unwrap();
    let err = resolve_error(&path);
    assert!(
        err.contains("input_scale") && err.contains("fitted"),
        "{err}"
    );
}

#[test]
fn reliance_is_zero_for_tbiformer_and_not_for_a_network_that_reads_its_vehicles() {
    let _turn = backend_lock();
    use vehpose_model::reliance::{Counterfactual, evaluate_reliance};
    let set = SampleSet::open(samples(), COND, Split::Test).unwrap();
    let idx: Vec<usize> = (0..set.len()).collect();
    let device = inference_device();
    let tmp = tempfile::tempdir().unwrap();
    let relative = "[model]\nvehicle_input = \"relative\"\n";
    let tbi = spec_from(relative, Variant::Tbiformer, tmp.path())
        .model
        .init(&device);
    let full = spec_from(relative, Variant::Full, tmp.path())
        .model
        .init(&device);
    let rt = evaluate_reliance(&tbi, &set, &idx, &[2, 6, 10], 16, &device).unwrap();
    let rf = evaluate_reliance(&full, &set, &idx, &[2, 6, 10], 16, &device).unwrap();
    assert_eq!(rt.counterfactuals, Counterfactual::ALL.to_vec());
    assert_eq!(rt.samples.len(), set.len());
    for r in &rt.samples {
        for c in &r.counterfactuals {
            assert_eq!((c.change, c.change_last), (0.0, 0.0));
            assert_eq!(c.errors, r.errors);
        }
    }
    let (t, f) = (rt.report(), rf.report());
    assert!(t.ignores_vehicles());
    assert!(!f.ignores_vehicles(), "{}", f.markdown("full"));
    for kind in Counterfactual::ALL {
        assert_eq!(t.change_mm(kind), Some(0.0));
        assert!(f.change_mm(kind).unwrap() > 1.0, "{kind:?}");
    }
    assert!(t.markdown("tbiformer").contains("ignores its vehicles"));
    // The subset of all samples is the whole set; the metrics agree with `evaluate`.
    let all = &f.subsets[0];
    assert_eq!(all.samples, set.len());
    let ev = evaluate(&full, &set, &idx, &[2, 6, 10], 16, &device).unwrap();
    assert!((all.model.overall.jpe - ev.model.overall.jpe).abs() < 1e-6);
    assert!((all.constant_velocity.overall.jpe - ev.constant_velocity.overall.jpe).abs() < 1e-6);
}

#[test]
fn swapped_vehicles_keep_where_they_were_relative_to_their_pedestrians() {
    let _turn = backend_lock();
    use vehpose_model::reliance::{Counterfactual, counterfactual};
    use vehpose_model::train::SplitWindows;
    let set = SampleSet::open(samples(), COND, Split::Test).unwrap();
    let (t_in, t_out) = (20, 10);
    let w = SplitWindows::from_batch(&set.batch(&[0, 1]).unwrap(), t_in, t_out);
    let p = SplitWindows::from_batch(&set.batch(&[1, 0]).unwrap(), t_in, t_out);
    let cf = counterfactual(Counterfactual::Swapped, &w, Some(&p));
    let per = t_in * 24;
    // Each sample gets the other's corners, unchanged in the normalised frame, whose origin
    // is in both samples the pedestrian's root at the last observed frame.
    assert_eq!(&cf.corners[..per], &w.corners[per..]);
    assert_eq!(&cf.corners[per..], &w.corners[..per]);
    for s in 0..2 {
        let root = &w.observed[(s * t_in + t_in - 1) * 45..][..3];
        assert!(
            root.iter().all(|v| v.abs() < 1e-5),
            "sample {s} origin {root:?}"
        );
    }
    assert_ne!(cf.corners, w.corners);
    assert_eq!(
        (cf.observed.as_slice(), cf.future.as_slice()),
        (w.observed.as_slice(), w.future.as_slice())
    );
    let removed = counterfactual(Counterfactual::Removed, &w, None);
    assert_eq!((removed.vehicles, removed.corners.len()), (0, 0));
    let away = counterfactual(Counterfactual::MovedAway, &w, None);
    let center = |c: &[f32], t: usize| {
        let f = &c[t * 24..(t + 1) * 24];
        let (x, y) = (0..8).fold((0.0, 0.0), |a, k| {
            (a.0 + f[k * 3] as f64 / 8.0, a.1 + f[k * 3 + 1] as f64 / 8.0)
        });
        x.hypot(y)
    };
    let d0 = center(&w.corners, t_in - 1);
    let d1 = center(&away.corners, t_in - 1);
    assert!((d1 - d0 - 42.0).abs() < 1e-3, "{d0} → {d1}");
}

/// A scene set in the 3DSkelMo skeleton goes through segmentation, training and evaluation
/// with its skeleton recorded at each step; the run then refuses the other skeleton's
/// samples and scenes, naming them.
#[test]
fn a_skelmo_set_trains_and_evaluates_and_the_other_skeleton_is_refused() {
    use vehpose_data::Skeleton;
    use vehpose_model::scene_forecast::scene_windows;
    let _turn = backend_lock();
    let tmp = tempfile::tempdir().unwrap();
    let out = synth_samples(tmp.path(), Skeleton::Skelmo);
    let test = SampleSet::open(&out, COND, Split::Test).unwrap();
    assert_eq!(test.skeleton(), Skeleton::Skelmo);

    let overrides = SpecOverrides {
        preset: Some(Preset::Tiny),
        epochs: Some(1),
        seed: Some(0),
        grouping: None,
    };
    let mut spec = RunSpec::resolve(&out, COND, Variant::Full, None, &overrides).unwrap();
    assert_eq!(spec.model.skeleton, Skeleton::Skelmo);
    spec.train.batch_size = 8;
    spec.train.max_batches = Some(2);
    spec.train.max_validation = Some(16);
    let run = tmp.path().join("run");
    create_run(&run, &spec, false).unwrap();
    train_silently(&run).unwrap();
    let model = load_run_model(&run, false, &inference_device()).unwrap();
    assert_eq!(model.config().skeleton, Skeleton::Skelmo);
    let idx: Vec<usize> = (0..test.len()).collect();
    let ev = evaluate(&model, &test, &idx, &[2, 6, 10], 16, &inference_device()).unwrap();
    assert!(ev.model.overall.jpe.is_finite());

    // The SPEC §1 samples of the other tests, given to this run.
    let mrt = SampleSet::open(samples(), COND, Split::Test).unwrap();
    let Err(e) = evaluate(&model, &mrt, &[0], &[2], 1, &inference_device()) else {
        panic!("a run of the 3DSkelMo skeleton evaluated SPEC §1 samples");
    };
    let e = e.to_string();
    assert!(e.contains("mrt skeleton") && e.contains("skelmo"), "{e}");
    let mrt_scenes = samples().parent().unwrap().join("scenes");
    let spec = RunSpec::load(&run).unwrap();
    let Err(e) = scene_windows(&mrt_scenes, &spec, None) else {
        panic!("a run of the 3DSkelMo skeleton cut windows of SPEC §1 scenes");
    };
    let e = e.to_string();
    assert!(e.contains("scenes") && e.contains("mrt skeleton"), "{e}");
    // And a run of the SPEC §1 samples refuses the 3DSkelMo ones.
    let mrt_model = spec_for_mrt().model.init(&inference_device());
    assert!(evaluate(&mrt_model, &test, &[0], &[2], 1, &inference_device()).is_err());
}

fn spec_for_mrt() -> RunSpec {
    spec(Variant::Tbiformer, 1, 0)
}

/// Observed windows of a scene set at another rate than the run's are cut after resampling
/// it to the run's rate: a 20 Hz copy of the 10 Hz scenes gives the same windows (before,
/// T_in frames at 20 Hz spanned half the time the network was trained on). The copy may
/// give a few more: resampling bridges one-frame dropouts, so some groups are complete there.
#[test]
fn windows_of_scenes_at_another_rate_are_cut_at_the_runs() {
    use vehpose_data::resample::{ResampleOptions, resample_set};
    use vehpose_model::scene_forecast::scene_windows;
    let scenes = samples().parent().unwrap().join("scenes");
    let tmp = tempfile::tempdir().unwrap();
    let fast = tmp.path().join("scenes-20hz");
    let set = SceneSet::open(&scenes).unwrap();
    resample_set(
        &set,
        &ResampleOptions::new(20.0),
        &fast,
        WriteOptions::default(),
    )
    .unwrap();
    let spec = spec(Variant::Full, 1, 0);
    let a = scene_windows(&scenes, &spec, None).unwrap();
    let b = scene_windows(&fast, &spec, None).unwrap();
    assert!(a.windows.len() > 50 && b.windows.len() >= a.windows.len());
    let key = |s: &vehpose_model::scene_forecast::WindowSource| {
        (s.scene.clone(), s.timestamp_us, s.pedestrians.clone())
    };
    let in_b: std::collections::HashMap<_, _> = b.sources.iter().map(key).zip(&b.windows).collect();
    for (source, x) in a.sources.iter().zip(&a.windows) {
        let y = in_b[&key(source)];
        for (p, q) in x
            .pedestrians
            .iter()
            .flatten()
            .zip(y.pedestrians.iter().flatten())
        {
            for (j, k) in p.iter().zip(q) {
                assert!((0..3).all(|c| (j[c] - k[c]).abs() < 1e-9), "{j:?} vs {k:?}");
            }
        }
    }
}

mod stream {
    use super::*;
    use vehpose_data::geometry::VehicleBox;
    use vehpose_data::skeleton::Pose;
    use vehpose_model::scene_forecast::scene_windows;
    use vehpose_model::stream::{
        Forecaster, Frame, PedestrianObservation, StreamOptions, VehicleObservation, scene_frames,
    };

    fn forecaster(opts: StreamOptions) -> Forecaster {
        let spec = spec(Variant::Full, 1, 0);
        let model = spec.model.init(&inference_device());
        Forecaster::with_model(model, &spec, opts, &inference_device(), Path::new("test")).unwrap()
    }

    /// Replaying the scenes frame by frame gives, at every frame where `predict` cuts a
    /// window, the same group and the same forecast (no gap bridging, as the offline cut of
    /// a scene on the run's grid).
    #[test]
    fn a_replayed_scene_set_gives_the_offline_forecasts() {
        let _turn = backend_lock();
        let scenes = samples().parent().unwrap().join("scenes");
        let spec = spec(Variant::Full, 1, 0);
        let model = spec.model.init(&inference_device());
        let set = SceneSet::open(&scenes).unwrap();
        let exact = StreamOptions {
            max_gap_s: 0.0,
            ..StreamOptions::default()
        };
        let mut stream =
            Forecaster::with_model(model.clone(), &spec, exact, &inference_device(), &scenes)
                .unwrap();
        let mut compared = 0;
        for i in 0..2 {
            let scene = set.read_scene(i).unwrap();
            stream.reset();
            let frames = scene_frames(&scene);
            let checked = [spec.model.t_in - 1, spec.model.t_in + 13, frames.len() - 1];
            for (f, frame) in frames.iter().enumerate() {
                let live = stream.push(frame).unwrap();
                if !checked.contains(&f) {
                    continue;
                }
                let offline = scene_windows(&scenes, &spec, Some(f as i64)).unwrap();
                let ours: Vec<_> = offline
                    .sources
                    .iter()
                    .zip(&offline.windows)
                    .filter(|(s, _)| s.scene == scene.id)
                    .collect();
                assert_eq!(ours.len(), live.groups.len(), "scene {i} frame {f}");
                let windows: Vec<_> = ours.iter().map(|(_, w)| (*w).clone()).collect();
                let want = vehpose_model::forecast(&model, &windows, &scenes, &inference_device())
                    .unwrap();
                for ((source, _), want) in ours.iter().zip(&want) {
                    let got = live
                        .groups
                        .iter()
                        .find(|g| g.pedestrians == source.pedestrians)
                        .expect("the same group");
                    assert_eq!(got.vehicles, source.vehicles);
                    for (p, q) in got.poses.iter().flatten().zip(want.iter().flatten()) {
                        for (a, b) in p.iter().zip(q) {
                            assert!((0..3).all(|c| (a[c] - b[c]).abs() < 1e-4));
                        }
                    }
                    compared += 1;
                }
            }
        }
        assert!(compared > 10, "{compared} windows compared");
    }

    /// The stream's output as viewer samples: each group's history and future are the
    /// replayed scene's poses at the run's rate, its forecast the stream's, its risks point at
    /// its shown vehicles; the riskiest pick comes closest; bad lines and unknown scenes are
    /// named.
    #[test]
    fn stream_output_becomes_viewer_samples_with_its_risks() {
        use vehpose_model::stream::replay;
        use vehpose_model::stream_view::{StreamLine, StreamPick, read_stream, stream_scenes};
        let _turn = backend_lock();
        let scenes = samples().parent().unwrap().join("scenes");
        let spec = spec(Variant::Full, 1, 0);
        let model = spec.model.init(&inference_device());
        let set = SceneSet::open(&scenes).unwrap();
        let mut stream = Forecaster::with_model(
            model,
            &spec,
            StreamOptions {
                risk_margin_m: 50.0,
                ..StreamOptions::default()
            },
            &inference_device(),
            &scenes,
        )
        .unwrap();
        let mut lines = Vec::new();
        let mut text = String::new();
        replay(&mut stream, &set, false, |scene, forecast, latency| {
            let line = StreamLine {
                scene: scene.into(),
                forecast: forecast.clone(),
                latency_ms: latency * 1e3,
            };
            text.push_str(&serde_json::to_string(&line).unwrap());
            text.push('\n');
            lines.push(line);
            Ok(())
        })
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("stream.jsonl");
        std::fs::write(&file, &text).unwrap();
        assert_eq!(read_stream(&file).unwrap(), lines);

        let (indices, shown, left_out) =
            stream_scenes(&lines, &set, &spec, &StreamPick::First(5), &file).unwrap();
        assert_eq!(indices, vec![0, 1, 2, 3, 4]);
        assert!(
            left_out > 0,
            "groups near a scene's end have no whole future"
        );
        let s = &shown[0];
        let (first, group) = lines
            .iter()
            .flat_map(|l| l.forecast.groups.iter().map(move |g| (l, g)))
            .find(|(_, g)| g.poses == s.forecasts[0].2)
            .expect("the shown forecast is a stream group's");
        let scene = (0..set.len())
            .map(|i| set.read_scene(i).unwrap())
            .find(|sc| sc.id == first.scene)
            .unwrap();
        let f = scene
            .timestamps_us
            .iter()
            .position(|&t| t == first.forecast.timestamp_us)
            .unwrap();
        let (t_in, t_out) = (spec.model.t_in, spec.model.t_out);
        let ped = scene
            .pedestrians
            .iter()
            .find(|p| p.id == group.pedestrians[0])
            .unwrap();
        // The scene is at the run's rate: the window is its frames f − T_in + 1 ..= f + T_out.
        assert_eq!(s.observed[0].len(), t_in);
        assert_eq!(s.observed[0][t_in - 1], ped.poses[f].unwrap());
        assert_eq!(s.observed[0][0], ped.poses[f + 1 - t_in].unwrap());
        assert_eq!(s.truth[0][t_out - 1], ped.poses[f + t_out].unwrap());
        assert!(s.vehicles.len() >= group.vehicles.len());
        assert!(s.vehicles.iter().all(|v| v.len() == t_in + t_out));
        assert!(!s.risks.is_empty() && s.risks.iter().all(|r| r.flagged));
        for r in &s.risks {
            assert!(r.vehicle < s.vehicles.len() && r.pedestrian < s.observed.len());
        }
        assert!(s.title.contains(&first.scene) && s.title.contains("closest"));

        let (_, riskiest, _) =
            stream_scenes(&lines, &set, &spec, &StreamPick::Riskiest(1), &file).unwrap();
        let least = |s: &vehpose_data::forecast::ForecastScene| {
            s.risks
                .iter()
                .map(|r| r.distance_m)
                .fold(f64::INFINITY, f64::min)
        };
        assert!(shown.iter().all(|s| least(&riskiest[0]) <= least(s)));

        let err = stream_scenes(
            &lines,
            &set,
            &spec,
            &StreamPick::Samples(vec![1 << 30]),
            &file,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("out of range"), "{err}");
        std::fs::write(
            &file,
            format!(
                "{}not json\n",
                text.lines().next().unwrap().to_owned() + "\n"
            ),
        )
        .unwrap();
        let err = read_stream(&file).unwrap_err().to_string();
        assert!(
            err.contains("line 2") && err.contains("stream.jsonl"),
            "{err}"
        );
        let mut other = lines[..1].to_vec();
        other[0].scene = "no-such-scene".into();
        let err = stream_scenes(&other, &set, &spec, &StreamPick::First(1), &file)
            .unwrap_err()
            .to_string();
        assert!(err.contains("no-such-scene"), "{err}");
    }

    fn walker(t: f64, y: f64) -> Pose {
        std::array::from_fn(|j| [1.3 * t + 0.02 * j as f64, y, 0.9 + 0.05 * j as f64])
    }

    /// Frame `f` at 10 Hz of pedestrians (id, present?, y) and one parked car.
    fn frame(f: usize, peds: &[(&str, bool, f64)]) -> Frame {
        let t = f as f64 / 10.0;
        Frame {
            timestamp_us: 1_000_000 + f as i64 * 100_000,
            pedestrians: peds
                .iter()
                .map(|&(id, seen, y)| PedestrianObservation {
                    id: id.into(),
                    pose: seen.then(|| walker(t, y)),
                })
                .collect(),
            vehicles: vec![VehicleObservation {
                id: "car".into(),
                bbox: VehicleBox {
                    center: [3.0, 4.0, 0.8],
                    length: 4.5,
                    width: 1.9,
                    height: 1.6,
                    heading: 0.0,
                },
            }],
        }
    }

    fn served(out: &vehpose_model::stream::FrameForecast) -> Vec<String> {
        let mut ids: Vec<String> = out
            .groups
            .iter()
            .flat_map(|g| g.pedestrians.clone())
            .collect();
        ids.sort();
        ids
    }

    /// A pedestrian is served once it has `T_in` frames of history and no longer after it
    /// leaves; one that appears later waits its own `T_in` frames; a vanished track is
    /// dropped after the timeout. A 2-frame occlusion (0.3 s between sightings) is beyond
    /// the default 0.25 s gap and interrupts the forecasts for a whole window; with a 0.35 s
    /// limit it is bridged as soon as the pedestrian is seen again.
    #[test]
    fn tracks_appear_vanish_and_occlusions_are_bridged_up_to_the_gap_limit() {
        let _turn = backend_lock();
        let t_in = spec(Variant::Full, 1, 0).model.t_in;
        for (limit, bridged) in [(0.25, false), (0.35, true)] {
            let mut s = forecaster(StreamOptions {
                max_gap_s: limit,
                ..StreamOptions::default()
            });
            for f in 0..61 {
                let mut peds = vec![];
                if f < 50 {
                    // a: occluded at frames 30 and 31.
                    peds.push(("a", !(30..32).contains(&f), 0.0));
                }
                if f >= 5 {
                    peds.push(("b", true, 2.0));
                }
                let out = s.push(&frame(f, &peds)).unwrap();
                let mut want = vec![];
                // While a is hidden its latest frame is unknown (nothing is extrapolated);
                // once seen again the bridged gap lies inside its window.
                let a_whole = f < 30 || (f >= 32 && (bridged || f >= 32 + t_in - 1));
                if f + 1 >= t_in && f < 50 && a_whole {
                    want.push("a".to_string());
                }
                if f + 1 >= 5 + t_in {
                    want.push("b".to_string());
                }
                assert_eq!(served(&out), want, "limit {limit} frame {f}");
                // a was last seen at frame 49: kept for the 1 s timeout, then dropped.
                if f == 59 {
                    assert_eq!(out.tracked, 2, "a is kept for the timeout");
                }
                if f == 60 {
                    assert_eq!(out.tracked, 1, "a is dropped after the timeout");
                }
            }
        }
    }

    /// Frames out of order, an id twice and a NaN are refused by name, and the forecaster
    /// goes on as if they had not been given.
    #[test]
    fn bad_frames_are_refused_and_leave_the_forecaster_unchanged() {
        let _turn = backend_lock();
        let t_in = spec(Variant::Full, 1, 0).model.t_in;
        let mut s = forecaster(StreamOptions::default());
        for f in 0..t_in - 1 {
            s.push(&frame(f, &[("a", true, 0.0)])).unwrap();
        }
        let e = s
            .push(&frame(3, &[("a", true, 0.0)]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("out of order"), "{e}");
        let e = s
            .push(&frame(t_in - 1, &[("a", true, 0.0), ("a", true, 1.0)]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"a\" appears twice"), "{e}");
        let mut nan = frame(t_in - 1, &[("a", true, 0.0)]);
        nan.pedestrians[0].pose.as_mut().unwrap()[4][1] = f64::NAN;
        let e = s.push(&nan).unwrap_err().to_string();
        assert!(e.contains("joint 4 is not finite"), "{e}");
        let out = s.push(&frame(t_in - 1, &[("a", true, 0.0)])).unwrap();
        assert_eq!(served(&out), ["a"]);
        // The risk: the forecast body against the parked car (standing still: one sighting
        // apart of zero motion), its least distance over the horizon.
        assert_eq!(out.risks.len(), 1);
        let r = &out.risks[0];
        assert_eq!((r.pedestrian.as_str(), r.vehicle.as_str()), ("a", "car"));
        let car = frame(0, &[]).vehicles[0].bbox;
        let poses = &out.groups[0].poses[0];
        let a = vehpose_data::risk::closest_approach(poses, &vec![car; poses.len()]).unwrap();
        assert_eq!(r.distance_m, a.distance_m);
        assert!(r.time_s > 0.0 && r.time_s <= 1.0 + 1e-9);
        assert_eq!(
            r.flagged,
            r.distance_m < StreamOptions::default().risk_margin_m
        );
    }
}
