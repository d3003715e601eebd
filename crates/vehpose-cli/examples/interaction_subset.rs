//! Analysis (not a test): where do the vehicles help? Splits the test samples of two runs
//! (ours and a pedestrian-only baseline, same condition) by how much the pedestrians' speed
//! changes between the last 0.5 s observed and the last 0.5 s of the forecast, and prints the
//! JPE at the last horizon of both runs and of constant velocity per bin. Then ours once more
//! with every sample's vehicles swapped for another sample's (a rotation of the batch): if
//! the numbers do not move, the network does not use the vehicles.
//!
//! `cargo run --release -p vehpose-cli --example interaction_subset -- OUT/runs/full OUT/runs/tbiformer`

use std::path::Path;

use vehpose_data::samples::SampleSet;
use vehpose_data::scene::Split;
use vehpose_model::eval::forecast_samples;
use vehpose_model::run::{RunSpec, load_run_model};
use vehpose_model::train::SplitWindows;

/// JPE in mm at forecast frame `h`.
fn jpe(pred: &[f32], truth: &[f32], t_out: usize, h: usize) -> f64 {
    1000.0 * vehpose_data::metrics::jpe_at(pred, truth, t_out, h)
}

/// Mean horizontal root speed (m/s) over the last `n` frames of each track, averaged.
fn speed(tracks: &[f32], frames: usize, n: usize, fps: f64) -> f64 {
    let per = frames * 45;
    let tracks: Vec<&[f32]> = tracks.chunks_exact(per).collect();
    let mut v = 0.0;
    for t in &tracks {
        let (a, b) = (&t[(frames - n) * 45..], &t[(frames - 1) * 45..]);
        v += ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() as f64 * fps / (n - 1) as f64;
    }
    v / tracks.len() as f64
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        args.len() == 3,
        "usage: interaction_subset OURS_RUN BASELINE_RUN"
    );
    let (ours_dir, base_dir) = (Path::new(&args[1]), Path::new(&args[2]));
    let spec = RunSpec::load(ours_dir)?;
    let device = vehpose_model::inference_device();
    let ours = load_run_model(ours_dir, false, &device)?;
    let base = load_run_model(base_dir, false, &device)?;
    let set = SampleSet::open(&spec.samples, spec.condition, Split::Test)?;
    let all: Vec<usize> = (0..set.len()).collect();
    let po = forecast_samples(&ours, &set, &all, 64, &device)?;
    let pb = forecast_samples(&base, &set, &all, 64, &device)?;
    let (t_in, t_out, fps) = (spec.model.t_in, spec.model.t_out, spec.protocol.fps);
    let n = ((0.5 * fps).round() as usize).max(2);
    let bins = [(0.0, 0.15), (0.15, 0.4), (0.4, 0.8), (0.8, f64::INFINITY)];
    let mut acc = vec![(0usize, 0.0f64, 0.0f64, 0.0f64); bins.len()];
    for chunk in all.chunks(256) {
        let w = SplitWindows::from_batch(&set.batch(chunk)?, t_in, t_out);
        let (pf, po_len) = (w.future.len() / chunk.len(), w.observed.len() / chunk.len());
        for (s, &i) in chunk.iter().enumerate() {
            let truth = &w.future[s * pf..(s + 1) * pf];
            let obs = &w.observed[s * po_len..(s + 1) * po_len];
            let change = (speed(truth, t_out, n, fps) - speed(obs, t_in, n, fps)).abs();
            let cv = vehpose_data::metrics::constant_velocity(obs, w.persons, t_in, t_out);
            let b = bins
                .iter()
                .position(|&(lo, hi)| change >= lo && change < hi)
                .unwrap();
            acc[b].0 += 1;
            acc[b].1 += jpe(&po[i], truth, t_out, t_out);
            acc[b].2 += jpe(&pb[i], truth, t_out, t_out);
            acc[b].3 += jpe(&cv, truth, t_out, t_out);
        }
    }
    println!(
        "| speed change (m/s) | samples | {} JPE {:.1}s | {} JPE {:.1}s | change | constant velocity |",
        spec.model.variant.name(),
        t_out as f64 / fps,
        RunSpec::load(base_dir)?.model.variant.name(),
        t_out as f64 / fps
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for ((lo, hi), (k, o, b, c)) in bins.iter().zip(&acc) {
        if *k == 0 {
            continue;
        }
        let (o, b, c) = (o / *k as f64, b / *k as f64, c / *k as f64);
        println!(
            "| {lo:.2}–{} | {k} | {o:.1} | {b:.1} | {:+.1} % | {c:.1} |",
            if hi.is_finite() {
                format!("{hi:.2}")
            } else {
                "∞".into()
            },
            100.0 * (o - b) / b
        );
    }
    // Ours with the vehicles of another sample: rotate the corners by one sample in each batch.
    let cfg = ours.config().clone();
    let (mut same, mut swapped, mut count) = (0.0, 0.0, 0usize);
    for chunk in all.chunks(64) {
        if chunk.len() < 2 {
            continue;
        }
        let w = SplitWindows::from_batch(&set.batch(chunk)?, t_in, t_out);
        let mut moved = w.clone();
        let per = w.corners.len() / chunk.len();
        moved.corners.rotate_left(per);
        for (windows, sum) in [(&w, &mut same), (&moved, &mut swapped)] {
            let batch = vehpose_model::Batch::prepare::<rand_chacha::ChaCha8Rng>(
                &cfg,
                &windows.raw(false),
                &mut vehpose_model::IdentityRule::Ordered,
                &device,
            );
            let pos: Vec<f32> = ours
                .forward(&batch)
                .positions
                .into_data()
                .try_into_vec::<f32>()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let pf = w.future.len() / chunk.len();
            for s in 0..chunk.len() {
                *sum += jpe(
                    &pos[s * pf..(s + 1) * pf],
                    &w.future[s * pf..(s + 1) * pf],
                    t_out,
                    t_out,
                );
            }
        }
        count += chunk.len();
    }
    println!(
        "\n{} with its own vehicles: JPE {:.1}s {:.3} mm; with another sample's vehicles: {:.3} mm ({} samples)",
        spec.model.variant.name(),
        t_out as f64 / fps,
        same / count as f64,
        swapped / count as f64,
        count
    );
    Ok(())
}
