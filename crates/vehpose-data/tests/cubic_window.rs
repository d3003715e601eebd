//! The `skelmo` protocol's windows (SPEC §2a): the not-a-knot cubic spline agrees with
//! scipy's `interp1d(kind="cubic")` (values written by `fixtures/cubic/make_expected.py`),
//! an interpolated window reproduces cubic motion exactly and keeps headings continuous
//! across ±π, and segmentation cuts 30-frame windows every 20 frames into 75-frame samples
//! whose end frames are the source frames.

use vehpose_data::format::{SceneSet, WriteOptions, write_scenes};
use vehpose_data::geometry::VehicleBox;
use vehpose_data::resample::{cubic_not_a_knot, cubic_window};
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::{PedestrianTrack, Scene, Split, VehicleTrack};
use vehpose_data::segment::{Protocol, SegmentConfig, SegmentSetOptions, segment_set};
use vehpose_data::skeleton::Pose;

#[derive(serde::Deserialize)]
struct Case {
    y: Vec<f64>,
    x: Vec<f64>,
    expected: Vec<f64>,
}

#[derive(serde::Deserialize)]
struct Expected {
    cases: Vec<Case>,
}

#[test]
fn the_spline_is_scipys_cubic_interp1d() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/cubic/expected.json"
    );
    let e: Expected = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert_eq!(e.cases.len(), 4);
    for c in &e.cases {
        let got = cubic_not_a_knot(&c.y, &c.x);
        for (k, (g, w)) in got.iter().zip(&c.expected).enumerate() {
            assert!(
                (g - w).abs() <= 1e-12 * (1.0 + w.abs()),
                "n {} x {}: {g} vs scipy {w}",
                c.y.len(),
                c.x[k]
            );
        }
    }
}

/// A walker's x at frame `t`: a gentle cubic (1.2 m/s at first).
fn root_x(t: f64) -> f64 {
    0.5 + 0.12 * t - 3e-4 * t * t + 1e-6 * t * t * t
}

/// A pose whose joints all follow the cubic [`root_x`], offset per joint.
fn pose_at(t: f64) -> Pose {
    let x = root_x(t);
    std::array::from_fn(|j| [x + 0.01 * j as f64, 2.0 - 0.02 * t, 0.9 + 0.05 * j as f64])
}

fn scene(n: usize) -> Scene {
    Scene {
        id: "s".into(),
        source: "test".into(),
        split: None,
        timestamps_us: (0..n as i64).map(|t| 5_000_000 + t * 100_000).collect(),
        pedestrians: vec![PedestrianTrack {
            id: "p".into(),
            poses: (0..n).map(|t| Some(pose_at(t as f64))).collect(),
        }],
        vehicles: vec![VehicleTrack {
            id: "v".into(),
            category: None,
            boxes: (0..n)
                .map(|t| {
                    Some(VehicleBox {
                        center: [root_x(t as f64) + 3.0, 4.0, 0.8],
                        length: 4.5,
                        width: 1.9,
                        height: 1.6,
                        // Turning through ±π: 3.0 rad + 0.05 rad per frame, wrapped.
                        heading: vehpose_data::geometry::wrap_angle(3.0 + 0.05 * t as f64),
                    })
                })
                .collect(),
        }],
        box_tracks: vec![],
        interactions: Default::default(),
    }
}

#[test]
fn a_window_reproduces_cubic_motion_and_keeps_headings_continuous() {
    let s = scene(40);
    let w = cubic_window(&s, 5, 30, 75, &[0], &[0]);
    assert_eq!(w.num_frames(), 75);
    assert_eq!(w.timestamps_us[0], s.timestamps_us[5]);
    assert_eq!(w.timestamps_us[74], s.timestamps_us[34]);
    for (k, pose) in w.pedestrians[0].poses.iter().enumerate() {
        let t = 5.0 + k as f64 * 29.0 / 74.0;
        let want = pose_at(t);
        let got = pose.unwrap();
        for j in 0..15 {
            for a in 0..3 {
                assert!((got[j][a] - want[j][a]).abs() < 1e-9, "frame {k} joint {j}");
            }
        }
    }
    for (k, b) in w.vehicles[0].boxes.iter().enumerate() {
        let b = b.unwrap();
        let t = 5.0 + k as f64 * 29.0 / 74.0;
        let want = vehpose_data::geometry::wrap_angle(3.0 + 0.05 * t);
        let d = vehpose_data::geometry::wrap_angle(b.heading - want);
        assert!(d.abs() < 1e-9, "frame {k}: heading {} vs {want}", b.heading);
        assert!((b.center[0] - (root_x(t) + 3.0)).abs() < 1e-9);
        assert!((b.length - 4.5).abs() < 1e-12);
    }
}

#[test]
fn segmentation_cuts_source_windows_into_75_frame_samples() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    write_scenes(&scenes, &[scene(170)], WriteOptions::default()).unwrap();
    let set = SceneSet::open(&scenes).unwrap();
    let p = Protocol::skelmo();
    assert!((p.fps - 74.0 / 2.9).abs() < 1e-12);
    let cfg = SegmentConfig::new(p.clone());
    assert_eq!(cfg.stride, 20);
    let out = tmp.path().join("samples");
    let opts = SegmentSetOptions {
        split_fractions: [1.0, 0.0],
        ..SegmentSetOptions::default()
    };
    segment_set(&set, &cfg, &out, &opts).unwrap();
    let samples = SampleSet::open(&out, Condition { np: 1, k: 1 }, Split::Train).unwrap();
    // 170 frames: windows of 30 start at 0, 20, ..., 140.
    assert_eq!(samples.len(), 8);
    assert_eq!(samples.index().frames, 75);
    assert_eq!(samples.index().protocol, p);
    let s3 = samples.get(3).unwrap();
    let key = samples.key(3).unwrap();
    assert_eq!(key.start, 60);
    // The sample's frames 0 and 74 are the source frames 60 and 89, less the offset (the
    // root at the last observed frame 49, i.e. source time 60 + 49·29/74).
    let off = pose_at(60.0 + 49.0 * 29.0 / 74.0)[0];
    for (k, t) in [(0usize, 60.0), (74, 89.0)] {
        for (j, want) in pose_at(t).iter().enumerate() {
            for a in 0..3 {
                let got = s3.poses[(k * 15 + j) * 3 + a] as f64;
                assert!(
                    (got - (want[a] - off[a])).abs() < 1e-4,
                    "frame {k} joint {j}"
                );
            }
        }
    }
}
