//! Benchmark (not a test): a training step (batch 32, P = 3, K = 4, paper dims, forward +
//! backward + Adam) and inference (batch 1 and 32) on one of burn's backends (`flex` by
//! default; `wgpu`, `tch`, `cuda` when built with their feature).
//!
//! `cargo run --release -p vehpose-model --example bench -- [VARIANT] [REPS] [BACKEND]` —
//! prints one JSON line (median seconds). Run through `bench/model/run.sh` to compare with
//! PyTorch.

use std::time::Instant;

// As in the `vehpose` binary: mimalloc, keeping freed memory committed (option 15,
// `purge_delay`, = -1), so that each step's large tensors reuse pages instead of faulting in
// fresh zeroed ones (page faults took 80 % of the step's time with glibc's allocator).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vehpose_model::batch::{Batch, RawBatch};
use vehpose_model::encoding::IdentityRule;
use vehpose_model::train::Trainer;
use vehpose_model::{Backend, ModelConfig, Variant};

fn raw_data(cfg: &ModelConfig, b: usize, p: usize, k: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let peds = (0..b * p * cfg.t_in * 45)
        .map(|_| rng.random_range(-2.0..2.0f32))
        .collect();
    let boxes = (0..b * k * cfg.t_in * 24)
        .map(|_| rng.random_range(-10.0..10.0f32))
        .collect();
    let fut = (0..b * p * cfg.t_out * 45)
        .map(|_| rng.random_range(-2.0..2.0f32))
        .collect();
    (peds, boxes, fut)
}

fn median(mut f: impl FnMut(), reps: usize, warmup: usize) -> f64 {
    for _ in 0..warmup {
        f();
    }
    let mut ts: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    ts[reps / 2]
}

fn main() {
    // SAFETY: setting an allocator option is allowed at any time.
    unsafe { libmimalloc_sys::mi_option_set(15, -1) };
    let args: Vec<String> = std::env::args().collect();
    let variant = args
        .get(1)
        .and_then(|s| Variant::from_name(s))
        .unwrap_or(Variant::Full);
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let cfg = ModelConfig::paper(variant);
    let (b, p, k) = (32, 3, 4);
    let (peds, boxes, fut) = raw_data(&cfg, b, p, k);
    let raw = RawBatch {
        batch: b,
        persons: p,
        vehicles: k,
        pedestrians: &peds,
        boxes: &boxes,
        future: Some(&fut),
        frame_jitter: &[],
    };

    let backend = match args.get(3).map(String::as_str) {
        None => Backend::Flex,
        Some(name) => Backend::from_name(name).unwrap_or_else(|| {
            eprintln!("unknown backend {name:?}: flex, tch, wgpu or cuda");
            std::process::exit(2)
        }),
    };
    let dev = backend.inference_device().unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let ad = dev.clone().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let t0 = Instant::now();
    let batch = Batch::prepare(&cfg, &raw, &mut IdentityRule::Random(&mut rng), &ad);
    let prep = t0.elapsed().as_secs_f64();
    let mut model = Some(cfg.init(&ad));
    let params = model.as_ref().unwrap().num_params();
    let mut trainer = Trainer::new(2e-5);
    let train = median(
        || {
            let (m, _loss) = trainer.step(model.take().unwrap(), &batch);
            model = Some(m);
        },
        reps,
        2,
    );

    let eval = model.unwrap().valid();
    let mut out = format!(
        "{{\"impl\": \"burn 0.22 {}\", \"variant\": \"{}\", \"params\": {params}, \"prepare_b32_s\": {prep:.4}, \"train_step_s\": {train:.4}",
        backend.name(),
        variant.name()
    );
    for bi in [1usize, 32] {
        let (peds, boxes, _) = raw_data(&cfg, bi, p, k);
        let raw = RawBatch {
            batch: bi,
            persons: p,
            vehicles: k,
            pedestrians: &peds,
            boxes: &boxes,
            future: None,
            frame_jitter: &[],
        };
        let batch = Batch::prepare::<ChaCha8Rng>(&cfg, &raw, &mut IdentityRule::Ordered, &dev);
        let r = if bi == 1 { 4 * reps } else { reps };
        let t = median(
            || {
                let y = eval.forward(&batch).positions;
                let _ = y.into_data();
            },
            r,
            2,
        );
        out.push_str(&format!(", \"infer_b{bi}_s\": {t:.4}"));
    }
    out.push('}');
    println!("{out}");
}
