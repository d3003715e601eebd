//! `vehpose stream`: a scene set replayed through the streaming forecaster as if live.

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use vehpose_data::format::SceneSet;
use vehpose_data::staging::AtomicFile;
use vehpose_model::Backend;
use vehpose_model::stream::{Forecaster, StreamOptions, replay};
use vehpose_model::stream_view::StreamLine;

#[derive(Args, Debug)]
pub struct StreamArgs {
    /// A trained run.
    #[arg(long)]
    run: PathBuf,
    /// The scene set replayed (synthetic or an imported log), scene by scene.
    #[arg(long)]
    scenes: PathBuf,
    /// One JSON line per frame: scene, timestamp, every group's forecast (world frame),
    /// tracked and served pedestrians, latency.
    #[arg(long)]
    out: PathBuf,
    /// Give the frames at their own pace (wall clock) instead of as fast as possible.
    #[arg(long)]
    realtime: bool,
    /// Use the run's last checkpoint instead of its best.
    #[arg(long)]
    last: bool,
    /// Longest time between two sightings of a track that is bridged (s).
    #[arg(long, default_value_t = StreamOptions::default().max_gap_s)]
    max_gap: f64,
    /// A track not seen for this long is dropped (s).
    #[arg(long, default_value_t = StreamOptions::default().timeout_s)]
    timeout: f64,
    /// Flag a pedestrian–vehicle pair whose forecast closest approach is below this (m).
    #[arg(long, default_value_t = StreamOptions::default().risk_margin_m)]
    risk_margin: f64,
}

pub fn stream(a: &StreamArgs, backend: Backend) -> Result<()> {
    let opts = StreamOptions {
        max_gap_s: a.max_gap,
        timeout_s: a.timeout,
        risk_margin_m: a.risk_margin,
    };
    let device = backend.inference_device()?;
    let mut forecaster = Forecaster::new(&a.run, a.last, opts, &device)?;
    let set = SceneSet::open(&a.scenes)?;
    let mut out = AtomicFile::create(&a.out)?;
    let mut flagged = 0;
    let stats = replay(
        &mut forecaster,
        &set,
        a.realtime,
        |scene, forecast, latency| {
            flagged += forecast.risks.iter().filter(|r| r.flagged).count();
            let line = StreamLine {
                scene: scene.to_owned(),
                forecast: forecast.clone(),
                latency_ms: latency * 1e3,
            };
            let mut text = serde_json::to_vec(&line).expect("a frame's forecast serialises");
            text.push(b'\n');
            out.write(&text).map_err(Into::into)
        },
    )?;
    out.commit()?;
    let ms = |q: f64| stats.latency_quantile(q) * 1e3;
    println!(
        "replayed {} frames of {} scenes; served {} pedestrians; {flagged} pedestrian–vehicle \
         pairs flagged (closer than {} m, summed over frames); latency per frame p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; wrote {}",
        stats.frames,
        stats.scenes,
        stats.served,
        a.risk_margin,
        ms(0.5),
        ms(0.99),
        ms(1.0),
        a.out.display()
    );
    Ok(())
}
