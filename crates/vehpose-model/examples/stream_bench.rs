//! Benchmark (not a test) of the streaming forecaster (issue 18): per-frame latency with 10
//! pedestrians and 20 vehicles in view at 10 Hz, for the demo's network (small, 10 Hz,
//! 20 → 10 frames) and the paper-size network (25 fps, 50 → 25: the 10 Hz input resampled on
//! the fly), N_p = 1, K = 2, against the one-frame budget of 100 ms and, in the same run,
//! against the naive path that rebuilds every window from the whole log each frame (resample
//! the log so far to the run's rate, crop `T_in` frames, cut, forecast).
//!
//! `RAYON_NUM_THREADS=1 taskset -c 0 cargo run --release -p vehpose-model --example
//! stream_bench -- [FRAMES]` prints a Markdown table (one core: taskset pins the process,
//! rayon's pool has one thread). Untrained networks: the latency does not depend on the
//! weights.

use std::path::Path;
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use vehpose_data::geometry::VehicleBox;
use vehpose_data::protocol::{GROUP_RADIUS_M, VEHICLE_RADIUS_M};
use vehpose_data::resample::{ResampleOptions, resample_scene};
use vehpose_data::samples::Condition;
use vehpose_data::segment::needs_resampling;
use vehpose_data::skeleton::Pose;
use vehpose_data::{PedestrianTrack, Scene, VehicleTrack};
use vehpose_model::inputs::{InputFrame, VehicleInput};
use vehpose_model::scene_forecast::{WindowCutter, crop};
use vehpose_model::stream::{Forecaster, StreamOptions, scene_frames};
use vehpose_model::{ModelConfig, Variant, forecast, inference_device};

const PEDESTRIANS: usize = 10;
const VEHICLES: usize = 20;
const CONDITION: Condition = Condition { np: 1, k: 2 };

/// A street at 10 Hz: 10 pedestrians walking along the sidewalks, 20 vehicles driving
/// through in two lanes, all within the vehicle radius of each other.
fn street(frames: usize) -> Scene {
    let walker = |i: usize, t: f64| -> Pose {
        let (x, y) = (
            -10.0 + 2.0 * i as f64 + 1.3 * t * if i.is_multiple_of(2) { 1.0 } else { -1.0 },
            { if i.is_multiple_of(2) { -4.0 } else { 4.0 } },
        );
        let sway = (t * 6.0 + i as f64).sin() * 0.05;
        std::array::from_fn(|j| [x + 0.02 * j as f64 + sway, y, 0.9 + 0.06 * j as f64])
    };
    let car = |i: usize, t: f64| -> VehicleBox {
        let lane = if i.is_multiple_of(2) { -1.5 } else { 1.5 };
        let dir = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
        let x = (-40.0 + 8.0 * (i / 2) as f64 + dir * 8.0 * t).rem_euclid(80.0) - 40.0;
        VehicleBox {
            center: [x * 0.5, lane, 0.8],
            length: 4.5,
            width: 1.9,
            height: 1.6,
            heading: if dir > 0.0 { 0.0 } else { std::f64::consts::PI },
        }
    };
    let ts: Vec<f64> = (0..frames).map(|f| f as f64 / 10.0).collect();
    Scene {
        id: "street".into(),
        source: "bench".into(),
        split: None,
        timestamps_us: (0..frames as i64).map(|f| f * 100_000).collect(),
        pedestrians: (0..PEDESTRIANS)
            .map(|i| PedestrianTrack {
                id: format!("p{i}"),
                poses: ts.iter().map(|&t| Some(walker(i, t))).collect(),
            })
            .collect(),
        vehicles: (0..VEHICLES)
            .map(|i| VehicleTrack {
                id: format!("v{i}"),
                category: None,
                boxes: ts.iter().map(|&t| Some(car(i, t))).collect(),
            })
            .collect(),
        box_tracks: vec![],
        interactions: Default::default(),
    }
}

/// The demo's network (`DEMO_CONFIG`'s switches on the small preset), 10 Hz.
fn demo_network() -> (ModelConfig, f64) {
    let cfg = ModelConfig {
        t_in: 20,
        t_out: 10,
        frame: InputFrame::Facing,
        vehicle_input: VehicleInput::Relative,
        decoder_reads_vehicles: true,
        vehicle_context: true,
        grouping: vehpose_data::CornerGrouping::VerticalEdges,
        ..ModelConfig::small(Variant::Full)
    };
    (cfg, 10.0)
}

fn quantiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    (q(0.5), q(0.99), q(1.0))
}

fn main() {
    let frames: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("FRAMES is a number"))
        .unwrap_or(100);
    let scene = street(frames);
    let device = inference_device();
    println!(
        "| network | path | frames | served per frame | p50 ms | p99 ms | max ms | within 100 ms |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for (name, (cfg, fps)) in [
        ("demo (small, 10 Hz, 20 → 10)", demo_network()),
        (
            "paper size (25 fps, 50 → 25)",
            (ModelConfig::paper(Variant::Full), 25.0),
        ),
    ] {
        let model = cfg.init(&device);
        let cutter = || {
            WindowCutter::with_settings(fps, cfg.t_in, CONDITION, GROUP_RADIUS_M, VEHICLE_RADIUS_M)
        };
        // The streaming forecaster.
        let mut stream = Forecaster::with_cutter(
            model.clone(),
            cutter(),
            StreamOptions::default(),
            &device,
            Path::new("bench"),
        )
        .expect("a valid forecaster");
        let mut lat = Vec::new();
        let mut served = 0;
        for frame in scene_frames(&scene) {
            let t = Instant::now();
            let out = stream.push(&frame).expect("a good frame");
            if !out.groups.is_empty() {
                lat.push(t.elapsed().as_secs_f64());
                served += out.served;
            }
        }
        report(name, "stream (bounded histories)", lat, served);
        // The naive path: every frame, the whole log so far rebuilt into the window.
        let cut = cutter();
        let span = ((cfg.t_in - 1) as f64 * 1e6 / fps).round() as i64;
        let mut lat = Vec::new();
        let mut prep = Vec::new();
        let mut served = 0;
        for end in 0..scene.num_frames() {
            let t = Instant::now();
            let log = crop(&scene, 0..end + 1);
            let log = if needs_resampling(&log.timestamps_us, fps) {
                resample_scene(&log, &ResampleOptions::new(fps)).expect("resampled")
            } else {
                log
            };
            let n = log.num_frames();
            if n < cfg.t_in || log.timestamps_us[n - 1] - log.timestamps_us[0] < span {
                continue;
            }
            let cuts = cut.cut(&crop(&log, n - cfg.t_in..n));
            let windows: Vec<_> = cuts.iter().map(|c| c.window.clone()).collect();
            let _ = forecast(&model, &windows, Path::new("bench"), &device).expect("forecast");
            if !cuts.is_empty() {
                lat.push(t.elapsed().as_secs_f64());
                served += cuts.len();
                prep.push(preparation_s(&cfg, &windows, &device));
            }
        }
        let n = prep.len();
        report(name, "naive (rebuild from the log)", lat, served);
        report(
            name,
            "of which window preparation",
            prep,
            served * usize::from(n > 0),
        );
    }
}

/// Seconds to prepare the network's inputs of a frame's windows alone (DCT, body
/// partition, vehicle corner groups, the TRPE soft-DTW buckets): what reusing that work
/// across frames could save at most.
fn preparation_s(
    cfg: &ModelConfig,
    windows: &[vehpose_model::ObservedWindow],
    device: &burn::tensor::Device,
) -> f64 {
    let flat = |tracks: &[Vec<[[f64; 3]; 15]>]| -> Vec<f32> {
        tracks
            .iter()
            .flatten()
            .flatten()
            .flatten()
            .map(|&x| x as f32)
            .collect()
    };
    let pedestrians: Vec<f32> = windows.iter().flat_map(|w| flat(&w.pedestrians)).collect();
    let boxes: Vec<f32> = windows
        .iter()
        .flat_map(|w| {
            w.vehicles
                .iter()
                .flatten()
                .flatten()
                .flatten()
                .map(|&x| x as f32)
        })
        .collect();
    let raw = vehpose_model::RawBatch {
        batch: windows.len(),
        persons: CONDITION.np,
        vehicles: CONDITION.k,
        pedestrians: &pedestrians,
        boxes: &boxes,
        future: None,
        frame_jitter: &[],
    };
    let t = Instant::now();
    let batch = vehpose_model::Batch::prepare::<rand_chacha::ChaCha8Rng>(
        cfg,
        &raw,
        &mut vehpose_model::IdentityRule::Ordered,
        device,
    );
    std::hint::black_box(&batch);
    t.elapsed().as_secs_f64()
}

fn report(name: &str, path: &str, lat: Vec<f64>, served: usize) {
    let n = lat.len();
    if n == 0 {
        println!("| {name} | {path} | 0 | – | – | – | – | – |");
        return;
    }
    let within = lat.iter().filter(|&&l| l <= 0.1).count();
    let (p50, p99, max) = quantiles(lat);
    println!(
        "| {name} | {path} | {n} | {:.1} | {:.1} | {:.1} | {:.1} | {} % |",
        served as f64 / n as f64,
        p50 * 1e3,
        p99 * 1e3,
        max * 1e3,
        100 * within / n
    );
}
