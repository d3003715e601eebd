//! Benchmark (not a test): TRPE preparation of one batch (paper §3.2 and the extended TRPE of
//! PVI-CA) — soft-DTW over every window of every pedestrian pair and every pedestrian–vehicle
//! pair, bucketed — as the training batches compute it.
//!
//! `cargo run --release -p vehpose-model --example trpe_bench -- [B] [P] [K] [REPS]` prints one
//! JSON line: median seconds per batch (the samples on rayon's threads, as `Batch::prepare`
//! computes them; `RAYON_NUM_THREADS=1` for one), the share of windows the hard-DTW bounds
//! bucket without a soft-DTW, and a checksum of the buckets, which
//! `bench/trpe/reference_trpe.py` recomputes the reference's way on the same trajectories.

use std::time::Instant;

use rayon::prelude::*;

use vehpose_model::trpe::{TrpeConfig, WindowBounds, cross_buckets, pair_buckets, window_starts};

/// Root trajectories of a sample's agents, `[A][T_in]`.
type Trajectories = Vec<Vec<[f64; 3]>>;

/// The paper's windows: 50 observed frames, sub-sequences of 10 displacements.
const T_IN: usize = 50;
const KERNEL: usize = 10;

/// The root trajectory of agent `a` of sample `s` (a formula both benchmarks share):
/// walking at different speeds and headings, a few metres apart, with a slow sway.
fn trajectory(s: usize, a: usize) -> Vec<[f64; 3]> {
    let (sf, af) = (s as f64, a as f64);
    (0..T_IN)
        .map(|t| {
            let tf = t as f64 * 0.04;
            [
                1.5 * af + (0.6 + 0.1 * af) * tf * (0.3 * af + 0.1 * sf).cos(),
                0.4 * sf + (0.5 + 0.05 * sf) * tf * (0.2 * af + 0.07 * sf).sin(),
                0.9 + 0.02 * (3.0 * tf + af).sin(),
            ]
        })
        .collect()
}

/// The share of the batch's windows whose bucket the hard-DTW bounds decide without a
/// soft-DTW (the rest are computed in full).
fn bounded_share(
    samples: &[(Trajectories, Trajectories)],
    starts: &[usize],
    cfg: &TrpeConfig,
) -> f64 {
    let w = KERNEL + 1;
    let bounds = WindowBounds::new(w, cfg);
    let (mut decided, mut total) = (0usize, 0usize);
    for (peds, vehs) in samples {
        let pairs = (0..peds.len())
            .flat_map(|a| ((a + 1)..peds.len()).map(move |b| (&peds[a], &peds[b])))
            .chain(peds.iter().flat_map(|p| vehs.iter().map(move |v| (p, v))));
        for (a, b) in pairs {
            for &s in starts {
                total += 1;
                decided += usize::from(bounds.bucket(&a[s..s + w], &b[s..s + w], cfg).is_some());
            }
        }
    }
    decided as f64 / total.max(1) as f64
}

/// The buckets' checksum: Σ (i + 1) · bucket_i over the concatenated outputs, mod 2³¹.
fn checksum(all: &[Vec<u8>]) -> u64 {
    let mut i = 0u64;
    let mut sum = 0u64;
    for v in all {
        for &b in v {
            i += 1;
            sum = (sum + i * b as u64) % (1 << 31);
        }
    }
    sum
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (b, p, k, reps) = (arg(1, 32), arg(2, 3), arg(3, 4), arg(4, 20));
    let cfg = TrpeConfig::default();
    let starts = window_starts(T_IN, KERNEL, T_IN - 1 - KERNEL + 1);
    let samples: Vec<(Trajectories, Trajectories)> = (0..b)
        .map(|s| {
            let peds = (0..p).map(|a| trajectory(s, a)).collect();
            let vehs = (0..k).map(|a| trajectory(s, p + a)).collect();
            (peds, vehs)
        })
        .collect();
    // One sample per rayon task, as `Batch::prepare` computes its samples' TRPE.
    let run = || -> Vec<Vec<u8>> {
        let per_sample: Vec<[Vec<u8>; 2]> = samples
            .par_iter()
            .map(|(peds, vehs)| {
                [
                    pair_buckets(peds, &starts, KERNEL, &cfg),
                    cross_buckets(peds, vehs, &starts, KERNEL, &cfg),
                ]
            })
            .collect();
        per_sample.into_iter().flatten().collect()
    };
    let sum = checksum(&run());
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            std::hint::black_box(run());
            t0.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    println!(
        "{{\"impl\": \"vehpose (Rust, {} threads)\", \"batch\": {b}, \"persons\": {p}, \"vehicles\": {k}, \
         \"windows\": {}, \"seconds\": {:.6}, \"checksum\": {sum}, \"bounded\": {:.4}}}",
        rayon::current_num_threads(),
        starts.len(),
        times[times.len() / 2],
        bounded_share(&samples, &starts, &cfg)
    );
}
