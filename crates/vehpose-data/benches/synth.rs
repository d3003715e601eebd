//! Synthetic scene generation speed.
//!
//! `cargo bench -p vehpose-data --bench synth` times one default scene (17 s, ~27
//! pedestrians, 25 fps) with criterion. With `VEHPOSE_BENCH_FULL=1` it also times, once, a
//! Waymo-3DSkelMo-scale set (837 scenes, or `VEHPOSE_BENCH_SCENES`) on all cores: generation
//! alone, and generation plus writing with `generate_set` into a temporary folder, and prints
//! a small table.

use criterion::{Criterion, criterion_group};
use rayon::prelude::*;
use std::hint::black_box;
use std::time::Instant;
use vehpose_data::format::WriteOptions;
use vehpose_data::synth::{InteractionStats, SynthConfig, generate_scene, generate_set};

fn bench_scene(c: &mut Criterion) {
    let cfg = SynthConfig::default();
    let mut index = 0usize;
    c.bench_function(
        "synth/generate_scene (17 s, ~27 pedestrians, 25 fps)",
        |b| {
            b.iter(|| {
                index = (index + 1) % 64;
                black_box(generate_scene(&cfg, index))
            })
        },
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench_scene
}

fn row(what: &str, st: &InteractionStats, secs: f64) {
    println!(
        "| {what:<22} | {:>6} | {:>11} | {:>10} | {:>7.2} | {:>10.0} |",
        st.scenes,
        st.pedestrians,
        st.pedestrian_rows,
        secs,
        st.pedestrian_rows as f64 / secs
    );
}

fn full_scale() {
    if std::env::var("VEHPOSE_BENCH_FULL").as_deref() != Ok("1") {
        println!("(set VEHPOSE_BENCH_FULL=1 for the full-scale one-shot timing)");
        return;
    }
    let scenes = std::env::var("VEHPOSE_BENCH_SCENES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(837);
    let cfg = SynthConfig {
        scenes,
        ..SynthConfig::default()
    };
    println!(
        "\nfull scale: {scenes} scenes × {} s at {} fps, {} threads",
        cfg.duration_s,
        cfg.fps,
        rayon::current_num_threads()
    );
    println!(
        "| {:<22} | {:>6} | {:>11} | {:>10} | {:>7} | {:>10} |",
        "what", "scenes", "pedestrians", "pose rows", "wall s", "rows/s"
    );
    println!(
        "|{:-<24}|{:->8}|{:->13}|{:->12}|{:->9}|{:->12}|",
        "", "", "", "", "", ""
    );
    let t = Instant::now();
    let st = (0..scenes)
        .into_par_iter()
        .map(|i| generate_scene(&cfg, i).1)
        .reduce(InteractionStats::default, |mut a, b| {
            a.merge(&b);
            a
        });
    row("generate only", &st, t.elapsed().as_secs_f64());
    write_set(&cfg);
    println!("\n{st}");
}

fn write_set(cfg: &SynthConfig) {
    let tmp = tempfile::tempdir().expect("temporary folder");
    let out = tmp.path().join("synth-set");
    let t = Instant::now();
    let st = generate_set(cfg, &out, WriteOptions::default()).expect("generate_set");
    row("generate_set (+ write)", &st, t.elapsed().as_secs_f64());
    let bytes: u64 = ["pedestrians", "vehicles", "frames"]
        .iter()
        .flat_map(|d| std::fs::read_dir(out.join(d)).expect("shard folder"))
        .map(|e| e.expect("entry").metadata().expect("metadata").len())
        .sum();
    println!(
        "written: {:.0} MiB in {}",
        bytes as f64 / (1024.0 * 1024.0),
        out.display()
    );
}

fn main() {
    benches();
    full_scale();
    Criterion::default().configure_from_args().final_summary();
}
