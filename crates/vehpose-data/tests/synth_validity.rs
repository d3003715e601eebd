//! Synthetic scenes are well-formed: valid, on the requested time base, rigid bodies with
//! feet on the ground, realistic walking speeds, and no pedestrian ever inside a vehicle.

use vehpose_data::skeleton::bone_lengths;
use vehpose_data::synth::{SynthConfig, generate_scene};
use vehpose_data::{Pose, Scene};

fn cfg(duration_s: f64) -> SynthConfig {
    SynthConfig {
        duration_s,
        ..SynthConfig::default()
    }
}

#[test]
fn scenes_validate_with_requested_time_base() {
    for (fps, duration) in [(25.0, 4.0), (10.0, 5.0), (30.0, 3.0), (7.5, 2.0)] {
        let c = SynthConfig {
            fps,
            ..cfg(duration)
        };
        let (s, stats) = generate_scene(&c, 1);
        s.validate().unwrap_or_else(|e| panic!("{fps} fps: {e}"));
        let n = (duration * fps + 1e-9).floor() as usize + 1;
        assert_eq!(s.num_frames(), n, "{fps} fps");
        for (f, &t) in s.timestamps_us.iter().enumerate() {
            assert_eq!(t, (f as f64 * 1e6 / fps).round() as i64);
        }
        assert_eq!(s.source, "synthetic");
        assert_eq!(s.split, None);
        assert_eq!(s.id, "synth-000001");
        assert_eq!(stats.frames, n);
        assert_eq!(stats.pedestrians, s.pedestrians.len());
        assert_eq!(stats.vehicles, s.vehicles.len());
        let rows: usize = s
            .pedestrians
            .iter()
            .map(|p| p.poses.iter().flatten().count())
            .sum();
        assert_eq!(stats.pedestrian_rows, rows);
        assert!(s.vehicles.iter().all(|v| v.category.is_some()));
    }
}

#[test]
fn many_scenes_validate_and_have_dataset_scale() {
    let c = cfg(6.0);
    let (mut peds, mut vehs) = (0, 0);
    for i in 0..10 {
        let (s, st) = generate_scene(&c, i);
        s.validate().unwrap();
        assert!(
            s.pedestrians
                .iter()
                .all(|p| p.poses.iter().any(Option::is_some))
        );
        assert!(
            s.vehicles
                .iter()
                .all(|v| v.boxes.iter().any(Option::is_some))
        );
        peds += st.pedestrians;
        vehs += st.vehicles;
    }
    // ~27 pedestrians per 17 s scene; a 6 s scene sees most of them.
    assert!(
        (120..=330).contains(&peds),
        "{peds} pedestrians in 10 scenes"
    );
    assert!(vehs >= 40, "{vehs} vehicles in 10 scenes");
}

fn ground_and_heights(s: &Scene) -> (f64, Vec<f64>) {
    // All vehicles stand on the ground: bottom z = center z − h/2.
    let mut ground = f64::NAN;
    for b in s.vehicles.iter().flat_map(|v| v.boxes.iter().flatten()) {
        let g = b.center[2] - b.height / 2.0;
        if ground.is_nan() {
            ground = g;
        }
        assert!(
            (g - ground).abs() < 1e-9,
            "vehicle bottom {g} vs ground {ground}"
        );
    }
    let lows = s
        .pedestrians
        .iter()
        .flat_map(|p| p.poses.iter().flatten())
        .map(|p| p[3][2].min(p[6][2]))
        .collect();
    (ground, lows)
}

#[test]
fn noise_free_bodies_are_rigid_and_stand_on_the_ground() {
    let c = SynthConfig {
        noise_m: 0.0,
        dropout_prob: 0.0,
        ..cfg(8.0)
    };
    for i in 0..3 {
        let (s, _) = generate_scene(&c, i);
        for p in &s.pedestrians {
            let poses: Vec<&Pose> = p.poses.iter().flatten().collect();
            let l0 = bone_lengths(poses[0]);
            for pose in &poses {
                let l = bone_lengths(pose);
                for k in 0..l.len() {
                    assert!(
                        (l[k] - l0[k]).abs() < 1e-9,
                        "{} bone {k}: {} vs {}",
                        p.id,
                        l[k],
                        l0[k]
                    );
                }
                let height = pose[8][2] - pose[3][2].min(pose[6][2]);
                assert!(
                    (1.3..2.05).contains(&height),
                    "{} head-to-ankle height {height}",
                    p.id
                );
            }
        }
        let (ground, lows) = ground_and_heights(&s);
        // The lower ankle is at ankle height (one per person, 0.06–0.1 m) above the ground.
        for low in lows {
            let a = low - ground;
            assert!((0.06..0.1).contains(&a), "ankle {a} m above ground");
        }
    }
}

#[test]
fn noisy_bone_lengths_stay_within_a_few_sigma() {
    let noisy = cfg(5.0);
    let sigma = noisy.noise_m;
    let clean = SynthConfig {
        noise_m: 0.0,
        ..noisy.clone()
    };
    let (a, _) = generate_scene(&noisy, 4);
    let (b, _) = generate_scene(&clean, 4);
    let (mut sum2, mut n) = (0.0, 0usize);
    for (pa, pb) in a.pedestrians.iter().zip(&b.pedestrians) {
        assert_eq!(pa.id, pb.id);
        for (x, y) in pa.poses.iter().zip(&pb.poses) {
            let (Some(x), Some(y)) = (x, y) else { continue };
            for (lx, ly) in bone_lengths(x).iter().zip(bone_lengths(y).iter()) {
                let d = lx - ly;
                assert!(
                    d.abs() < 6.0 * std::f64::consts::SQRT_2 * sigma,
                    "bone length off by {d}"
                );
                sum2 += d * d;
                n += 1;
            }
        }
    }
    // A bone's length error is the difference of two noisy endpoints along it: sd = √2 σ.
    let rms = (sum2 / n as f64).sqrt();
    assert!(
        (rms / (std::f64::consts::SQRT_2 * sigma) - 1.0).abs() < 0.15,
        "rms {rms}"
    );
}

#[test]
fn no_joint_is_ever_inside_a_vehicle() {
    let mut checks = 0usize;
    let mut close = 0usize;
    // 25 fps is the simulation step; 30 fps interpolates between steps.
    for (fps, first, n) in [(25.0, 100, 50), (30.0, 200, 10)] {
        let c = SynthConfig {
            fps,
            dropout_prob: 0.0,
            ..cfg(8.0)
        };
        for i in first..first + n {
            let (s, _) = generate_scene(&c, i);
            for f in 0..s.num_frames() {
                for v in &s.vehicles {
                    let Some(b) = v.boxes[f] else { continue };
                    for p in &s.pedestrians {
                        let Some(pose) = p.poses[f] else { continue };
                        for (j, joint) in pose.iter().enumerate() {
                            assert!(
                                !b.contains(*joint, 0.0),
                                "scene {} at {fps} fps: {} joint {j} inside {} at frame {f}",
                                s.id,
                                p.id,
                                v.id
                            );
                        }
                        checks += 1;
                        if b.contains(pose[0], 1.5) {
                            close += 1;
                        }
                    }
                }
            }
        }
    }
    assert!(checks > 100_000, "{checks}");
    // The check is not vacuous: pedestrians do come close to vehicles.
    assert!(close > 50, "only {close} close encounters");
}

#[test]
fn walking_speeds_are_human() {
    let c = SynthConfig {
        noise_m: 0.0,
        dropout_prob: 0.0,
        ..cfg(10.0)
    };
    let mut speeds = Vec::new();
    for i in 0..4 {
        let (s, _) = generate_scene(&c, i);
        let dt = 1.0 / c.fps;
        for p in &s.pedestrians {
            // Root speed over 1 s windows.
            let w = c.fps as usize;
            for f in 0..p.poses.len().saturating_sub(w) {
                if let (Some(a), Some(b)) = (p.poses[f], p.poses[f + w]) {
                    let d = ((b[0][0] - a[0][0]).powi(2) + (b[0][1] - a[0][1]).powi(2)).sqrt();
                    speeds.push(d / (w as f64 * dt));
                }
            }
        }
    }
    let moving: Vec<f64> = speeds.iter().copied().filter(|&v| v > 0.6).collect();
    assert!(
        moving.len() > speeds.len() / 3,
        "most pedestrians should be walking"
    );
    let mut m = moving.clone();
    m.sort_by(f64::total_cmp);
    let median = m[m.len() / 2];
    let p99 = m[m.len() * 99 / 100];
    assert!(
        (1.1..1.6).contains(&median),
        "median walking speed {median}"
    );
    assert!(p99 < 2.6, "99th percentile {p99}");
    assert!(speeds.iter().any(|&v| v < 0.1), "somebody stands still");
}

#[test]
fn scenes_are_placed_at_random_yaw_and_offset() {
    let c = cfg(2.0);
    let mut headings = Vec::new();
    for i in 0..6 {
        let (s, _) = generate_scene(&c, i);
        if let Some(b) = s
            .vehicles
            .iter()
            .flat_map(|v| v.boxes.iter().flatten())
            .next()
        {
            headings.push(b.heading.rem_euclid(std::f64::consts::PI));
            assert!(b.center[0].abs() + b.center[1].abs() > 1.0);
        }
    }
    headings.sort_by(f64::total_cmp);
    assert!(
        headings.len() >= 4 && headings[headings.len() - 1] - headings[0] > 0.5,
        "{headings:?}"
    );
}
