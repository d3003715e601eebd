//! Behaviour of the networks: shapes, permutation rules, vehicle dependence, overfitting,
//! save/load. Small configurations (the logic, not the scale).

use burn::prelude::*;
use burn::tensor::{TensorData, Tolerance};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vehpose_model::batch::{Batch, RawBatch};
use vehpose_model::encoding::IdentityRule;
use vehpose_model::train::Trainer;
use vehpose_model::{ModelConfig, Variant, load_model, save_model, summary};

/// Synthetic scenes: walking pedestrians (root path + limb swing) and driving boxes.
struct Data {
    b: usize,
    p: usize,
    k: usize,
    peds: Vec<f32>,
    boxes: Vec<f32>,
    future: Vec<f32>,
}

fn synth(cfg: &ModelConfig, b: usize, p: usize, k: usize, seed: u64) -> Data {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (ti, to) = (cfg.t_in, cfg.t_out);
    let tt = ti + to;
    let mut peds = Vec::new();
    let mut future = Vec::new();
    let mut boxes = Vec::new();
    for _ in 0..b {
        for _ in 0..p {
            let (x0, y0) = (
                rng.random_range(-4.0..4.0f32),
                rng.random_range(-4.0..4.0f32),
            );
            let (vx, vy) = (
                rng.random_range(-0.06..0.06f32),
                rng.random_range(-0.06..0.06f32),
            );
            let phase = rng.random_range(0.0..6.0f32);
            let offsets: Vec<[f32; 3]> = (0..15)
                .map(|_| {
                    [
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                        rng.random_range(0.0..1.7),
                    ]
                })
                .collect();
            for t in 0..tt {
                let tf = t as f32;
                for (j, o) in offsets.iter().enumerate() {
                    let swing = 0.1 * (0.3 * tf + phase + j as f32).sin();
                    let v = [
                        x0 + vx * tf + o[0] + swing,
                        y0 + vy * tf + o[1],
                        o[2] + 0.02 * swing,
                    ];
                    if t < ti {
                        peds.extend(v)
                    } else {
                        future.extend(v)
                    }
                }
            }
        }
        for _ in 0..k {
            let (cx, cy) = (
                rng.random_range(-10.0..10.0f32),
                rng.random_range(-10.0..10.0f32),
            );
            let (vx, vy) = (
                rng.random_range(-0.4..0.4f32),
                rng.random_range(-0.4..0.4f32),
            );
            let head = vy.atan2(vx);
            let (l, w, h) = (4.5f32, 1.9f32, 1.6f32);
            for t in 0..ti {
                let (x, y) = (cx + vx * t as f32, cy + vy * t as f32);
                for (zs, lw) in [
                    (
                        -1.0f32,
                        [(1.0f32, 1.0f32), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)],
                    ),
                    (1.0, [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]),
                ] {
                    for (a, bb) in lw {
                        let (lx, ly) = (a * l / 2.0, bb * w / 2.0);
                        boxes.extend([
                            x + head.cos() * lx - head.sin() * ly,
                            y + head.sin() * lx + head.cos() * ly,
                            h / 2.0 + zs * h / 2.0,
                        ]);
                    }
                }
            }
        }
    }
    Data {
        b,
        p,
        k,
        peds,
        boxes,
        future,
    }
}

impl Data {
    fn raw(&self) -> RawBatch<'_> {
        RawBatch {
            batch: self.b,
            persons: self.p,
            vehicles: self.k,
            pedestrians: &self.peds,
            boxes: &self.boxes,
            future: Some(&self.future),
            frame_jitter: &[],
        }
    }
    /// Reorders the persons of every sample by `perm` (new person i = old perm[i]).
    fn permute_persons(&self, cfg: &ModelConfig, perm: &[usize]) -> Data {
        let (a, f) = (cfg.t_in * 45, cfg.t_out * 45);
        let mut d = Data {
            peds: vec![],
            future: vec![],
            boxes: self.boxes.clone(),
            ..*self
        };
        for s in 0..self.b {
            for &q in perm {
                let i = s * self.p + q;
                d.peds.extend_from_slice(&self.peds[i * a..(i + 1) * a]);
                d.future.extend_from_slice(&self.future[i * f..(i + 1) * f]);
            }
        }
        d
    }
    fn permute_vehicles(&self, cfg: &ModelConfig, perm: &[usize]) -> Data {
        let a = cfg.t_in * 24;
        let mut d = Data {
            boxes: vec![],
            peds: self.peds.clone(),
            future: self.future.clone(),
            ..*self
        };
        for s in 0..self.b {
            for &q in perm {
                let i = s * self.k + q;
                d.boxes.extend_from_slice(&self.boxes[i * a..(i + 1) * a]);
            }
        }
        d
    }
}

/// The backend's random generator (initial weights, dropout) is one per process: tests
/// that build or train networks take turns, so that a seeded test draws its own numbers.
fn backend_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

fn eval_batch(cfg: &ModelConfig, d: &Data, device: &Device) -> Batch {
    Batch::prepare::<ChaCha8Rng>(cfg, &d.raw(), &mut IdentityRule::Ordered, device)
}

fn tiny(variant: Variant) -> ModelConfig {
    ModelConfig::tiny(variant)
}

/// `Batch::prepare` computes its samples on rayon's threads: one thread and four give the
/// same batch, element by element, for every variant (identities drawn from one seed).
#[test]
fn batches_do_not_depend_on_the_number_of_threads() {
    let _turn = backend_lock();
    let device = Device::flex();
    for variant in Variant::ALL {
        let cfg = ModelConfig {
            vehicle_context: true,
            ..tiny(variant)
        };
        let d = synth(&cfg, 6, 2, 2, 21);
        let prepare = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            pool.install(|| {
                Batch::prepare(&cfg, &d.raw(), &mut IdentityRule::Random(&mut rng), &device)
            })
        };
        let (one, four) = (prepare(1), prepare(4));
        let f = |b: &Batch| {
            let mut v = vec![
                b.part_windows.to_data(),
                b.ped_encoding.to_data(),
                b.query_encoding.to_data(),
                b.query_input.to_data(),
                b.self_rel.index.to_data(),
            ];
            v.extend(b.cross_rel.as_ref().map(|r| r.index.to_data()));
            v.extend(b.vehicle_windows.as_ref().map(|t| t.to_data()));
            v.extend(b.vehicle_encoding.as_ref().map(|t| t.to_data()));
            v.extend(b.center_windows.as_ref().map(|t| t.to_data()));
            v.extend(b.vehicle_context.as_ref().map(|t| t.to_data()));
            v
        };
        assert_eq!(f(&one), f(&four), "{}", variant.name());
    }
}

#[test]
fn output_shapes_every_variant() {
    let _turn = backend_lock();
    let device = Device::flex();
    for variant in Variant::ALL {
        let cfg = tiny(variant);
        let model = cfg.init(&device);
        for p in 1..=3 {
            for k in 0..=4 {
                let d = synth(&cfg, 2, p, k, (p * 10 + k) as u64);
                let out = model.forward(&eval_batch(&cfg, &d, &device));
                assert_eq!(
                    out.poses().dims(),
                    [2, p, cfg.t_out, 15, 3],
                    "{variant:?} P {p} K {k}"
                );
                assert_eq!(out.displacements.dims(), [2, p, cfg.t_out, 45]);
                let v: Vec<f32> = out.positions.to_data().try_to_vec::<f32>().unwrap();
                assert!(v.iter().all(|x| x.is_finite()));
            }
        }
    }
}

/// A variant is its row of capabilities: the network's modules and the batch's vehicle
/// inputs follow the switches, whatever the variant is called.
#[test]
fn every_variant_builds_the_modules_its_capabilities_name() {
    let _turn = backend_lock();
    let device = Device::flex();
    for variant in Variant::ALL {
        let caps = variant.capabilities();
        let cfg = ModelConfig {
            vehicle_context: true,
            ..tiny(variant)
        };
        let model = cfg.init(&device);
        let v = format!("{variant:?}");
        assert_eq!(
            model.center_embedding.is_some(),
            caps.vehicle_centers_as_parts,
            "{v}"
        );
        assert_eq!(model.vehicle_encoder.is_some(), caps.vehicle_branch, "{v}");
        assert_eq!(model.fusion.is_some(), caps.vehicle_branch, "{v}");
        let trpe = model
            .fusion
            .as_ref()
            .is_some_and(|f| f.attention.rel.is_some());
        assert_eq!(trpe, caps.pvi_ca_trpe, "{v}");
        assert_eq!(model.vehicle_context.is_some(), caps.sees_vehicles, "{v}");
        let batch = eval_batch(&cfg, &synth(&cfg, 2, 1, 2, 3), &device);
        assert_eq!(
            batch.vehicles,
            if caps.sees_vehicles { 2 } else { 0 },
            "{v}"
        );
        assert_eq!(batch.vehicle_windows.is_some(), caps.vehicle_branch, "{v}");
        assert_eq!(
            batch.center_windows.is_some(),
            caps.vehicle_centers_as_parts,
            "{v}"
        );
        assert_eq!(batch.cross_rel.is_some(), caps.pvi_ca_trpe, "{v}");
        assert_eq!(batch.vehicle_context.is_some(), caps.sees_vehicles, "{v}");
    }
}

#[test]
fn positions_are_last_pose_plus_cumulative_displacements() {
    let _turn = backend_lock();
    let device = Device::flex();
    let cfg = tiny(Variant::Full);
    let model = cfg.init(&device);
    let d = synth(&cfg, 1, 2, 2, 5);
    let out = model.forward(&eval_batch(&cfg, &d, &device));
    let disp: Vec<f32> = out.displacements.to_data().try_to_vec::<f32>().unwrap();
    let pos: Vec<f32> = out.positions.to_data().try_to_vec::<f32>().unwrap();
    let t_in = cfg.t_in;
    for p in 0..2 {
        let last = &d.peds[(p * t_in + t_in - 1) * 45..(p * t_in + t_in) * 45];
        let mut acc = last.to_vec();
        for t in 0..cfg.t_out {
            for (c, a) in acc.iter_mut().enumerate() {
                let i = (p * cfg.t_out + t) * 45 + c;
                *a += disp[i];
                assert!((*a - pos[i]).abs() < 1e-4);
            }
        }
    }
}

fn outputs(
    cfg: &ModelConfig,
    model: &vehpose_model::VehPoseModel,
    d: &Data,
    device: &Device,
) -> Tensor<4> {
    model.forward(&eval_batch(cfg, d, device)).positions
}

#[test]
fn without_identity_encoding_persons_permute_and_vehicles_do_not_matter_in_order() {
    let _turn = backend_lock();
    let device = Device::flex();
    for variant in Variant::ALL {
        let cfg = ModelConfig {
            identity_encoding: false,
            ..tiny(variant)
        };
        let model = cfg.init(&device);
        let d = synth(&cfg, 2, 3, 3, 42);
        let base = outputs(&cfg, &model, &d, &device); // [B,P,T,45]
        let perm = [2usize, 0, 1];
        let permuted = outputs(&cfg, &model, &d.permute_persons(&cfg, &perm), &device);
        let idx = Tensor::<1, Int>::from_data(
            TensorData::new(perm.iter().map(|&x| x as i64).collect::<Vec<_>>(), [3]),
            &device,
        );
        let expected = base.clone().select(1, idx);
        permuted
            .to_data()
            .assert_approx_eq::<f32>(&expected.to_data(), Tolerance::absolute(1e-4));
        let vperm = outputs(&cfg, &model, &d.permute_vehicles(&cfg, &[1, 2, 0]), &device);
        vperm
            .to_data()
            .assert_approx_eq::<f32>(&base.to_data(), Tolerance::absolute(1e-4));
    }
}

#[test]
fn with_identity_encoding_eval_is_ordered_and_training_is_random() {
    let _turn = backend_lock();
    let device = Device::flex();
    let cfg = tiny(Variant::Full);
    let model = cfg.init(&device);
    let d = synth(&cfg, 2, 3, 2, 9);
    // Eval: deterministic.
    let a = outputs(&cfg, &model, &d, &device);
    let b = outputs(&cfg, &model, &d, &device);
    a.to_data()
        .assert_approx_eq::<f32>(&b.to_data(), Tolerance::absolute(0.0));
    // Eval identities follow input order: permuting persons is not a pure permutation.
    let perm = [2usize, 0, 1];
    let permuted = outputs(&cfg, &model, &d.permute_persons(&cfg, &perm), &device);
    let idx = Tensor::<1, Int>::from_data(
        TensorData::new(perm.iter().map(|&x| x as i64).collect::<Vec<_>>(), [3]),
        &device,
    );
    let diff: f32 = (permuted - a.clone().select(1, idx))
        .abs()
        .max()
        .into_scalar();
    assert!(
        diff > 1e-5,
        "identity encoding should make the order matter ({diff})"
    );
    // Training: identities drawn from the generator → encodings differ between draws but the
    // set of codes is the ordered one.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let ordered: Vec<f32> = eval_batch(&cfg, &d, &device)
        .query_encoding
        .to_data()
        .try_to_vec::<f32>()
        .unwrap();
    let mut differs = false;
    for _ in 0..10 {
        let bt = Batch::prepare(&cfg, &d.raw(), &mut IdentityRule::Random(&mut rng), &device);
        let enc: Vec<f32> = bt.query_encoding.to_data().try_to_vec::<f32>().unwrap();
        differs |= enc != ordered;
        // Same multiset of per-person codes in each sample.
        let dm = cfg.d_model;
        for s in 0..2 {
            let mut got: Vec<Vec<u32>> = (0..3)
                .map(|p| {
                    enc[(s * 3 + p) * dm..(s * 3 + p + 1) * dm]
                        .iter()
                        .map(|x| x.to_bits())
                        .collect()
                })
                .collect();
            let mut want: Vec<Vec<u32>> = (0..3)
                .map(|p| {
                    ordered[(s * 3 + p) * dm..(s * 3 + p + 1) * dm]
                        .iter()
                        .map(|x| x.to_bits())
                        .collect()
                })
                .collect();
            got.sort();
            want.sort();
            assert_eq!(got, want);
        }
    }
    assert!(differs);
}

#[test]
fn vehicles_change_full_but_not_tbiformer() {
    let _turn = backend_lock();
    let device = Device::flex();
    let d = synth(&tiny(Variant::Full), 2, 2, 3, 3);
    let mut moved = synth(&tiny(Variant::Full), 2, 2, 3, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    for v in moved.boxes.iter_mut() {
        *v += rng.random_range(-1.0..1.0f32);
    }
    // With and without the vehicle context; tbiformer has none either way.
    for (variant, context) in Variant::ALL
        .into_iter()
        .flat_map(|v| [(v, false), (v, true)])
    {
        let cfg = ModelConfig {
            vehicle_context: context,
            ..tiny(variant)
        };
        let model = cfg.init(&device);
        let a = outputs(&cfg, &model, &d, &device);
        let b = outputs(&cfg, &model, &moved, &device);
        let none = outputs(
            &cfg,
            &model,
            &Data {
                k: 0,
                boxes: vec![],
                peds: d.peds.clone(),
                future: d.future.clone(),
                ..d
            },
            &device,
        );
        let diff: f32 = (a.clone() - b).abs().max().into_scalar();
        let diff0: f32 = (a - none).abs().max().into_scalar();
        if !variant.capabilities().sees_vehicles {
            assert_eq!(diff, 0.0);
            assert_eq!(diff0, 0.0);
        } else {
            assert!(
                diff > 1e-5 && diff0 > 1e-5,
                "{variant:?} (context {context}): {diff} {diff0}"
            );
        }
    }
}

/// Every `[x, y, z]` of `v` turned about z by `angle`.
fn turned(v: &[f32], angle: f32) -> Vec<f32> {
    let (s, c) = angle.sin_cos();
    v.chunks_exact(3)
        .flat_map(|p| [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]])
        .collect()
}

#[test]
fn in_the_facing_frame_forecasts_turn_with_the_sample() {
    let _turn = backend_lock();
    // The network sees every sample turned to face +x (or, in the travel frame, to walk
    // along +x: the pedestrians drift at 0.1 m per frame, so every group moves), so a
    // sample turned about the vertical axis through its origin gets the same forecast,
    // turned the same way; in the paper's sample frame it does not.
    let device = Device::flex();
    for (frame, equivariant) in [
        (vehpose_model::inputs::InputFrame::Facing, true),
        (vehpose_model::inputs::InputFrame::Travel, true),
        (vehpose_model::inputs::InputFrame::FacingMoving, true),
        (vehpose_model::inputs::InputFrame::Sample, false),
    ] {
        let cfg = ModelConfig {
            frame,
            vehicle_input: vehpose_model::inputs::VehicleInput::Relative,
            ..tiny(Variant::Full)
        };
        let model = cfg.init(&device);
        let mut d = synth(&cfg, 2, 2, 2, 21);
        let (ti, to) = (cfg.t_in, cfg.t_out);
        for (values, frames, from) in [(&mut d.peds, ti, 0), (&mut d.future, to, ti)] {
            for (i, v) in values.chunks_exact_mut(3).enumerate() {
                v[1] += 0.1 * (from + (i / 15) % frames) as f32;
            }
        }
        let angle = 1.1f32;
        let t = Data {
            peds: turned(&d.peds, angle),
            boxes: turned(&d.boxes, angle),
            future: turned(&d.future, angle),
            ..d
        };
        let a: Vec<f32> = outputs(&cfg, &model, &d, &device)
            .to_data()
            .try_to_vec()
            .unwrap();
        let b: Vec<f32> = outputs(&cfg, &model, &t, &device)
            .to_data()
            .try_to_vec()
            .unwrap();
        let err = turned(&a, angle)
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        if equivariant {
            assert!(err < 1e-3, "facing frame: off by {err} m");
        } else {
            assert!(err > 1e-3, "sample frame: unexpectedly equivariant ({err})");
        }
    }
}

#[test]
fn only_the_relative_vehicle_input_sees_where_a_standing_vehicle_is() {
    let _turn = backend_lock();
    // Plain cross-attention (no TRPE buckets): a vehicle that stands still has zero
    // displacements, so the paper's input cannot tell where it stands; the relative input
    // can, and so can the paper's input with the vehicle context beside it.
    let device = Device::flex();
    for (input, context, sees) in [
        (vehpose_model::inputs::VehicleInput::Paper, false, false),
        (vehpose_model::inputs::VehicleInput::Relative, false, true),
        (vehpose_model::inputs::VehicleInput::Paper, true, true),
    ] {
        let cfg = ModelConfig {
            vehicle_input: input,
            vehicle_context: context,
            ..tiny(Variant::NoTrpe)
        };
        let model = cfg.init(&device);
        let mut d = synth(&cfg, 2, 1, 1, 8);
        // Freeze each vehicle at its first frame.
        let per = cfg.t_in * 24;
        for v in d.boxes.chunks_exact_mut(per) {
            let first = v[..24].to_vec();
            for f in v.chunks_exact_mut(24) {
                f.copy_from_slice(&first);
            }
        }
        let mut moved = Data {
            peds: d.peds.clone(),
            boxes: d.boxes.clone(),
            future: d.future.clone(),
            ..d
        };
        for xyz in moved.boxes.chunks_exact_mut(3) {
            xyz[0] += 3.0;
        }
        let a = outputs(&cfg, &model, &d, &device);
        let b = outputs(&cfg, &model, &moved, &device);
        let diff: f32 = (a - b).abs().max().into_scalar();
        if sees {
            assert!(
                diff > 1e-4,
                "{input:?} (context {context}) does not see the vehicle move ({diff})"
            );
        } else {
            assert_eq!(
                diff, 0.0,
                "{input:?} (context {context}) saw a standing vehicle move"
            );
        }
    }
}

#[test]
fn standardisation_divides_each_channel_by_its_scale() {
    let _turn = backend_lock();
    use vehpose_model::inputs::{InputScale, InputScaleFit, VehicleInput};
    let device = Device::flex();
    let base = ModelConfig {
        vehicle_input: VehicleInput::Relative,
        ..tiny(Variant::Full)
    };
    let d = synth(&base, 3, 1, 2, 4);
    // Fitted on the data itself: positive scales of the right shape.
    let mut fit = InputScaleFit::new(base.n_in(), base.vehicle_input);
    vehpose_model::batch::accumulate_scale(&base, &d.raw(), &mut fit);
    let fitted = fit.finish();
    assert!(fitted.validate(base.n_in(), base.vehicle_input).is_ok());
    assert!(fitted.pedestrian[0].iter().all(|&v| v > 0.0));
    assert!(
        fitted.vehicle[0][0] > 1.0,
        "vehicles are metres away: {fitted:?}"
    );
    // Uniform scales of 2 (pedestrians, queries) and 4 (vehicles) halve and quarter the inputs.
    let scale = InputScale {
        pedestrian: vec![[2.0; 3]; base.n_in()],
        query: [2.0; 3],
        vehicle: vec![[4.0; 3]],
    };
    let scaled = ModelConfig {
        standardize: true,
        input_scale: Some(scale.clone()),
        ..base.clone()
    };
    assert!(scaled.validate().is_ok());
    let (a, b) = (
        eval_batch(&base, &d, &device),
        eval_batch(&scaled, &d, &device),
    );
    let v = |t: &Tensor<4>| t.to_data().try_to_vec::<f32>().unwrap();
    let v3 = |t: &Tensor<3>| t.to_data().try_to_vec::<f32>().unwrap();
    for (x, y) in v(&a.part_windows).iter().zip(v(&b.part_windows)) {
        assert!((x / 2.0 - y).abs() < 1e-6);
    }
    for (x, y) in v3(&a.query_input).iter().zip(v3(&b.query_input)) {
        assert!((x / 2.0 - y).abs() < 1e-6);
    }
    let (va, vb) = (
        v3(a.vehicle_windows.as_ref().unwrap()),
        v3(b.vehicle_windows.as_ref().unwrap()),
    );
    for (x, y) in va.iter().zip(vb) {
        assert!((x / 4.0 - y).abs() < 1e-5);
    }
    // Unused unless switched on; a scale of the wrong shape is refused.
    let off = ModelConfig {
        input_scale: Some(scale.clone()),
        ..base.clone()
    };
    assert_eq!(
        v(&eval_batch(&off, &d, &device).part_windows),
        v(&a.part_windows)
    );
    let wrong = ModelConfig {
        input_scale: Some(InputScale {
            vehicle: vec![[1.0; 3]; 3],
            ..scale
        }),
        ..base
    };
    assert!(wrong.validate().is_err());
}

#[test]
fn a_few_hundred_adam_steps_cut_the_loss_by_90_percent() {
    let _turn = backend_lock();
    let device = Device::flex().autodiff();
    for variant in Variant::ALL {
        let cfg = ModelConfig {
            dropout: 0.0,
            ..tiny(variant)
        };
        let d = synth(&cfg, 8, 2, 2, 11);
        let batch =
            Batch::prepare::<ChaCha8Rng>(&cfg, &d.raw(), &mut IdentityRule::Ordered, &device);
        device.seed(5);
        let mut model = cfg.init(&device);
        let mut trainer = Trainer::new(3e-3);
        let mut first = None;
        let mut last = f32::MAX;
        for step in 0..300 {
            // Step decay at the end so that Adam settles instead of oscillating.
            trainer.lr = match step {
                0..200 => 3e-3,
                200..260 => 1e-3,
                _ => 3e-4,
            };
            let (m, loss) = trainer.step(model, &batch);
            model = m;
            first.get_or_insert(loss);
            last = loss;
        }
        let first = first.unwrap();
        let target = batch.target_displacements.clone().unwrap();
        let zero: f32 =
            vehpose_model::mpjpe_displacement_loss(target.zeros_like(), target).into_scalar();
        println!("{variant:?}: loss {first:.4} → {last:.5} (zero-velocity predictor {zero:.4})");
        assert!(last <= 0.1 * first, "{variant:?}: {first} → {last}");
        assert!(
            last < 0.5 * zero,
            "{variant:?}: {last} vs zero-velocity {zero}"
        );
    }
}

#[test]
fn training_mode_dropout_and_random_identities_run() {
    let _turn = backend_lock();
    let device = Device::flex().autodiff();
    let cfg = tiny(Variant::Full);
    let d = synth(&cfg, 4, 2, 2, 12);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let batch = Batch::prepare(&cfg, &d.raw(), &mut IdentityRule::Random(&mut rng), &device);
    let mut trainer = Trainer::new(1e-3);
    let (model, l1) = trainer.step(cfg.init(&device), &batch);
    let (_, l2) = trainer.step(model, &batch);
    assert!(l1.is_finite() && l2.is_finite());
}

#[test]
fn save_and_load_round_trip() {
    let _turn = backend_lock();
    let device = Device::flex();
    let cfg = tiny(Variant::Full);
    let model = cfg.init(&device);
    let dir = tempfile::tempdir().unwrap();
    save_model(&model, dir.path()).unwrap();
    assert!(dir.path().join("config.json").exists());
    #[cfg(unix)]
    {
        // The weights get the mode every other output file gets (they were 0600).
        use std::os::unix::fs::PermissionsExt;
        let mode = |f: &str| {
            std::fs::metadata(dir.path().join(f))
                .unwrap()
                .permissions()
                .mode()
        };
        assert_eq!(mode("model.safetensors"), mode("config.json"));
    }
    let loaded = load_model(dir.path(), &device).unwrap();
    assert_eq!(loaded.config(), &cfg);
    let d = synth(&cfg, 1, 2, 1, 4);
    let a = outputs(&cfg, &model, &d, &device);
    let b = outputs(&cfg, &loaded, &d, &device);
    a.to_data()
        .assert_approx_eq::<f32>(&b.to_data(), Tolerance::absolute(1e-6));
}

/// Weights that are not the configuration's network are refused, naming what differs: a
/// truncated file, another variant's weights (more tensors: these loaded silently before),
/// fewer tensors.
#[test]
fn weights_of_another_network_or_a_damaged_file_are_refused() {
    let _turn = backend_lock();
    let device = Device::flex();
    let (full, tbi) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    save_model(&tiny(Variant::Full).init(&device), full.path()).unwrap();
    save_model(&tiny(Variant::Tbiformer).init(&device), tbi.path()).unwrap();
    let weights = |d: &tempfile::TempDir| d.path().join("model.safetensors");
    let load_err = |d: &tempfile::TempDir| load_model(d.path(), &device).err().unwrap().to_string();
    let (full_w, tbi_w) = (
        std::fs::read(weights(&full)).unwrap(),
        std::fs::read(weights(&tbi)).unwrap(),
    );
    // full's weights beside tbiformer's configuration.
    std::fs::write(weights(&tbi), &full_w).unwrap();
    let e = load_err(&tbi);
    assert!(
        e.contains("0 tensor(s) missing") && e.contains("not in the network: fusion."),
        "{e}"
    );
    // tbiformer's weights beside full's configuration.
    std::fs::write(weights(&full), &tbi_w).unwrap();
    let e = load_err(&full);
    assert!(
        e.contains("missing: ") && e.contains("vehicle_encoder."),
        "{e}"
    );
    // A truncated file.
    std::fs::write(weights(&full), &full_w[..1000]).unwrap();
    let e = load_err(&full);
    assert!(e.contains("cannot be read") && e.contains("damaged"), "{e}");
}

#[test]
fn summaries_and_parameter_counts() {
    let _turn = backend_lock();
    for v in Variant::ALL {
        let s = summary(v);
        println!("{s}");
        assert!(s.contains(v.name()) && s.contains("parameters:"));
    }
    let count = |v| ModelConfig::paper(v).init(&Device::flex()).num_params();
    assert!(count(Variant::Full) > count(Variant::Tbiformer));
    assert_eq!(count(Variant::Full), count(Variant::NoTrpe) + 8 * 10 * 16);
}

#[test]
fn the_position_loss_scores_the_forecast_positions_and_training_lowers_it() {
    use vehpose_model::mpjpe_displacement_loss;
    use vehpose_model::train::LossTarget;
    let _turn = backend_lock();
    let device = Device::flex().autodiff();
    // No dropout: the step's forward is the one computed here.
    let cfg = ModelConfig {
        dropout: 0.0,
        ..tiny(Variant::Full)
    };
    let d = synth(&cfg, 4, 2, 2, 21);
    let batch = Batch::prepare::<ChaCha8Rng>(&cfg, &d.raw(), &mut IdentityRule::Ordered, &device);
    let model = cfg.init(&device);
    let loss_of = |m: &vehpose_model::VehPoseModel| {
        let pred = m.forward(&batch);
        let pos = mpjpe_displacement_loss(pred.positions, batch.target_positions.clone().unwrap());
        let disp = mpjpe_displacement_loss(
            pred.displacements,
            batch.target_displacements.clone().unwrap(),
        );
        (pos.into_scalar::<f32>(), disp.into_scalar::<f32>())
    };
    let (pos0, disp0) = loss_of(&model);
    assert!((pos0 - disp0).abs() > 1e-4 * disp0, "{pos0} vs {disp0}");
    let mut trainer = Trainer::new(1e-3);
    let (mut model, got) = trainer.step_on(model, &batch, LossTarget::Positions);
    assert!((got - pos0).abs() <= 1e-5 * pos0, "{got} vs {pos0}");
    for _ in 0..20 {
        model = trainer.step_on(model, &batch, LossTarget::Positions).0;
    }
    let (pos1, _) = loss_of(&model);
    assert!(pos1 < 0.8 * pos0, "{pos1} vs {pos0}");
}

#[test]
fn the_squared_loss_is_the_mean_squared_joint_distance_and_the_step_reports_its_root() {
    use vehpose_model::mean_squared_joint_distance;
    use vehpose_model::train::LossTarget;
    let _turn = backend_lock();
    let device = Device::flex().autodiff();
    // One joint of one frame off by (3, 4, 0) m: 25 m² over B·P·T·15 joint positions.
    let (b, p, t) = (2usize, 1usize, 3usize);
    let target = Tensor::<4>::zeros([b, p, t, 45], &device);
    let mut off = vec![0f32; b * p * t * 45];
    off[45 + 3 * 7] = 3.0;
    off[45 + 3 * 7 + 1] = 4.0;
    let pred = Tensor::<4>::from_data(TensorData::new(off, [b, p, t, 45]), &device);
    let got: f32 = mean_squared_joint_distance(pred, target).into_scalar();
    let want = 25.0 / (b * p * t * 15) as f32;
    assert!((got - want).abs() < 1e-6 * want, "{got} vs {want}");

    let cfg = ModelConfig {
        dropout: 0.0,
        ..tiny(Variant::Full)
    };
    let d = synth(&cfg, 4, 2, 2, 21);
    let batch = Batch::prepare::<ChaCha8Rng>(&cfg, &d.raw(), &mut IdentityRule::Ordered, &device);
    let model = cfg.init(&device);
    let pred = model.forward(&batch);
    let mse: f32 =
        mean_squared_joint_distance(pred.positions, batch.target_positions.clone().unwrap())
            .into_scalar();
    let (_, reported) = Trainer::new(1e-3).step_on(model, &batch, LossTarget::PositionsSquared);
    assert!(
        (reported - mse.sqrt()).abs() <= 1e-5 * reported,
        "{reported} vs √{mse}"
    );
}

#[test]
fn the_velocity_prior_adds_the_constant_velocity_rollout_of_each_root() {
    let _turn = backend_lock();
    // Same weights, the batch prepared with and without the prior: the forecasts differ by
    // exactly v·(τ + 1) at future frame τ, v the root's mean horizontal step over the last
    // quarter of the observed frames, for every joint.
    let device = Device::flex();
    for variant in [Variant::Tbiformer, Variant::Full] {
        let cfg = tiny(variant);
        let with = ModelConfig {
            velocity_prior: true,
            ..cfg.clone()
        };
        let model = cfg.init(&device);
        let d = synth(&cfg, 2, 2, 1, 5);
        let a: Vec<f32> = outputs(&cfg, &model, &d, &device)
            .to_data()
            .try_to_vec()
            .unwrap();
        let b: Vec<f32> = outputs(&with, &model, &d, &device)
            .to_data()
            .try_to_vec()
            .unwrap();
        let (ti, to) = (cfg.t_in, cfg.t_out);
        let n = vehpose_model::inputs::lookback(ti);
        for s in 0..d.b * d.p {
            let root = |t: usize, a: usize| d.peds[(s * ti + t) * 45 + a] as f64;
            let v = [
                (root(ti - 1, 0) - root(ti - 1 - n, 0)) / n as f64,
                (root(ti - 1, 1) - root(ti - 1 - n, 1)) / n as f64,
                0.0,
            ];
            for tau in 0..to {
                for j in 0..15 {
                    for (ax, va) in v.iter().enumerate() {
                        let i = (s * to + tau) * 45 + j * 3 + ax;
                        let want = va * (tau + 1) as f64;
                        let got = (b[i] - a[i]) as f64;
                        assert!(
                            (got - want).abs() < 1e-4,
                            "{variant:?} s{s} τ{tau} j{j}: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }
}
