//! Write/read throughput of the native format on ~6 M pedestrian rows of smooth synthetic
//! motion (ignored by default: `cargo test --release -p vehpose-data --test format_perf --
//! --ignored --nocapture`). Used to choose the writer's compression and encoding.

use rayon::prelude::*;
use std::time::Instant;
use vehpose_data::format::{SceneSet, SceneSetWriter, WriteOptions};
use vehpose_data::{PedestrianTrack, Pose, Scene, VehicleBox, VehicleTrack};

const SCENES: usize = 3000;
const PEDS: usize = 4;
const VEHS: usize = 3;
const FRAMES: usize = 500;
const PER_SHARD: usize = 16;

/// A scene of walking pedestrians (root moving at ~1.4 m/s, limbs swinging) and driving
/// vehicles, 25 Hz.
fn scene(i: usize) -> Scene {
    let t: Vec<i64> = (0..FRAMES as i64).map(|f| f * 40_000).collect();
    let seed = i as f64 * 0.7317;
    let pedestrians = (0..PEDS)
        .map(|p| {
            let (x0, y0) = (
                (seed * 13.1 + p as f64 * 3.3) % 40.0,
                (seed * 7.7 + p as f64 * 2.1) % 30.0,
            );
            let dir = seed + p as f64;
            let poses = (0..FRAMES)
                .map(|f| {
                    let s = f as f64 * 0.04;
                    let (cx, cy) = (x0 + 1.4 * s * dir.cos(), y0 + 1.4 * s * dir.sin());
                    let mut pose: Pose = [[0.0; 3]; 15];
                    for (j, q) in pose.iter_mut().enumerate() {
                        let ph = (s * 6.0 + j as f64).sin() * 0.15;
                        *q = [
                            cx + 0.1 * (j as f64 * 0.7).cos() + ph,
                            cy + 0.1 * (j as f64 * 0.3).sin(),
                            0.9 + 0.05 * j as f64 + ph * 0.3,
                        ];
                    }
                    (f % 97 != 5).then_some(pose)
                })
                .collect();
            PedestrianTrack {
                id: format!("ped-{p}"),
                poses,
            }
        })
        .collect();
    let vehicles = (0..VEHS)
        .map(|v| {
            let boxes = (0..FRAMES)
                .map(|f| {
                    let s = f as f64 * 0.04;
                    Some(VehicleBox {
                        center: [seed + 8.0 * s, v as f64 * 3.5, 0.8],
                        length: 4.6,
                        width: 1.9,
                        height: 1.6,
                        heading: 0.01 * s,
                    })
                })
                .collect();
            VehicleTrack {
                id: format!("veh-{v}"),
                category: Some("car".into()),
                boxes,
            }
        })
        .collect();
    Scene {
        id: format!("perf-{i:05}"),
        source: "synthetic".into(),
        split: None,
        timestamps_us: t,
        pedestrians,
        vehicles,
        box_tracks: vec![],
        interactions: Default::default(),
    }
}

fn dir_size(dir: &std::path::Path, sub: &str) -> u64 {
    std::fs::read_dir(dir.join(sub))
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum()
}

#[test]
#[ignore]
fn write_and_read_six_million_rows() {
    let tmp = tempfile::tempdir_in(std::env::var("PERF_DIR").unwrap_or("/tmp".into())).unwrap();
    let dir = tmp.path().join("set");
    let shards = SCENES.div_ceil(PER_SHARD);
    // Generation alone, for reference.
    let t0 = Instant::now();
    let n: usize = (0..shards)
        .into_par_iter()
        .map(|k| {
            let s: Vec<Scene> = (k * PER_SHARD..((k + 1) * PER_SHARD).min(SCENES))
                .map(scene)
                .collect();
            s.len()
        })
        .sum();
    let gen_s = t0.elapsed().as_secs_f64();
    assert_eq!(n, SCENES);
    let t0 = Instant::now();
    let w = SceneSetWriter::create(&dir, WriteOptions::default()).unwrap();
    (0..shards).into_par_iter().for_each(|k| {
        let s: Vec<Scene> = (k * PER_SHARD..((k + 1) * PER_SHARD).min(SCENES))
            .map(scene)
            .collect();
        w.write_shard(k, &s).unwrap();
    });
    let t_shards = t0.elapsed().as_secs_f64();
    let m = w.finish().unwrap();
    let total = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let set = SceneSet::open(&dir).unwrap();
    let open_s = t1.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let rows: usize = (0..set.len())
        .into_par_iter()
        .map(|i| {
            let s = set.read_scene(i).unwrap();
            s.pedestrians
                .iter()
                .map(|t| t.poses.iter().flatten().count())
                .sum::<usize>()
        })
        .sum();
    let read_s = t1.elapsed().as_secs_f64();
    assert_eq!(rows as u64, m.counts.pedestrian_rows);
    println!(
        "codec {:?}: {} ped rows, {} veh rows; generate {gen_s:.2} s; generate+write shards {t_shards:.2} s, finish (hash+manifest+rename) {:.2} s, total {total:.2} s (write alone ≈ {:.2} s); pedestrians {:.1} MiB, vehicles {:.1} MiB; open (hash) {open_s:.2} s; read all {read_s:.2} s",
        format!("{:?}", vehpose_data::format::COMPRESSION),
        m.counts.pedestrian_rows,
        m.counts.vehicle_rows,
        total - t_shards,
        total - gen_s,
        dir_size(&dir, "pedestrians") as f64 / 1048576.0,
        dir_size(&dir, "vehicles") as f64 / 1048576.0,
    );
}

/// Process CPU seconds (user + system) from /proc (Linux), for timings robust to other load.
fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let rest = &s[s.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split(' ').collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}

#[test]
#[ignore]
fn codec_cpu_cost() {
    let n = SCENES / 4;
    let scenes: Vec<Scene> = (0..n).into_par_iter().map(scene).collect();
    let rows: usize = scenes
        .iter()
        .flat_map(|s| &s.pedestrians)
        .map(|t| t.poses.iter().flatten().count())
        .sum();
    let tmp = tempfile::tempdir_in(std::env::var("PERF_DIR").unwrap_or("/tmp".into())).unwrap();
    for rep in 0..2 {
        let dir = tmp.path().join(format!("set{rep}"));
        let (c0, t0) = (cpu_s(), Instant::now());
        let w = SceneSetWriter::create(&dir, WriteOptions::default()).unwrap();
        scenes
            .par_chunks(PER_SHARD)
            .enumerate()
            .for_each(|(k, c)| w.write_shard(k, c).unwrap());
        let (c1, t1) = (cpu_s(), t0.elapsed().as_secs_f64());
        w.finish().unwrap();
        let (c2, t2) = (cpu_s(), t0.elapsed().as_secs_f64());
        let (c3, t3) = (cpu_s(), Instant::now());
        let set = SceneSet::open(&dir).unwrap();
        let back: usize = (0..set.len())
            .into_par_iter()
            .map(|i| set.read_scene(i).unwrap().pedestrians.len())
            .sum();
        assert_eq!(back, n * PEDS);
        let (c4, t4) = (cpu_s(), t3.elapsed().as_secs_f64());
        println!(
            "codec {:<16} rows {rows}: write shards cpu {:.2} s (wall {t1:.2}); finish cpu {:.2} s (wall {:.2}); ped {:.1} MiB veh {:.1} MiB; open+read cpu {:.2} s (wall {t4:.2})",
            format!("{:?}", vehpose_data::format::COMPRESSION),
            c1 - c0,
            c2 - c1,
            t2 - t1,
            dir_size(&dir, "pedestrians") as f64 / 1048576.0,
            dir_size(&dir, "vehicles") as f64 / 1048576.0,
            c4 - c3,
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
