//! The places a new metric and a new importer go (README, "Architecture"), each checked by
//! adding a tiny one through the public API only.

use vehpose_data::format::SceneSet;
use vehpose_data::geometry::VehicleBox;
use vehpose_data::import::{Import, ImportReport, write_import};
use vehpose_data::metrics::{MetricAccumulator, PoseMetric, RegisteredMetric};
use vehpose_data::samples::{Condition, SampleSet};
use vehpose_data::scene::{PedestrianTrack, Scene, Split, VehicleTrack};
use vehpose_data::segment::{Protocol, SegmentConfig, SegmentSetOptions, segment_set};
use vehpose_data::skeleton::{NUM_JOINTS, POSE_VALUES, Pose};

/// A user's metric: the error of the head top joint alone (joint 8 of SPEC §1).
struct HeadError;
impl PoseMetric for HeadError {
    fn name(&self) -> &str {
        "head"
    }
    fn pose_error(&self, pred: &[f32], truth: &[f32]) -> f64 {
        (0..3)
            .map(|a| (pred[8 * 3 + a] as f64 - truth[8 * 3 + a] as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

/// A new metric: a `PoseMetric` registered on the accumulator is averaged over persons and
/// samples like JPE, reported in mm per horizon and overall, and registering it twice is an
/// error.
#[test]
fn a_registered_metric_is_averaged_like_the_built_in_ones() {
    let (t_out, persons) = (3, 2);
    let n = persons * t_out * POSE_VALUES;
    let truth = vec![0.0f32; n];
    let mut acc = MetricAccumulator::new(&[1, 3], t_out, 10.0)
        .unwrap()
        .with_metric(RegisteredMetric::new(HeadError))
        .unwrap();
    // Sample 1: person 0's head is 0.3 m off at every frame, person 1's exact → 0.15 m.
    // Sample 2: both heads 0.1 m off at frame 3 only.
    let mut a = truth.clone();
    for f in 0..t_out {
        a[f * POSE_VALUES + 8 * 3] = 0.3;
    }
    let mut b = truth.clone();
    for p in 0..persons {
        b[(p * t_out + 2) * POSE_VALUES + 8 * 3 + 2] = 0.1;
    }
    acc.add(&a, &truth, persons).unwrap();
    acc.add(&b, &truth, persons).unwrap();
    let r = acc.report();
    let [head] = &r.extra[..] else {
        panic!("{:?}", r.extra)
    };
    assert_eq!(head.name, "head");
    assert!(
        (head.horizons[0] - 75.0).abs() < 1e-3,
        "{:?}",
        head.horizons
    );
    assert!(
        (head.horizons[1] - 125.0).abs() < 1e-3,
        "{:?}",
        head.horizons
    );
    assert!((head.overall - 100.0).abs() < 1e-3);
    let twice = MetricAccumulator::new(&[1], t_out, 10.0)
        .unwrap()
        .with_metric(RegisteredMetric::new(HeadError))
        .unwrap()
        .with_metric(RegisteredMetric::new(HeadError));
    assert!(twice.unwrap_err().to_string().contains("registered twice"));
}

/// A user's tiny log format: one line per frame and agent,
/// `frame kind id x y` (kind `p` pedestrian, `v` vehicle; 10 Hz).
fn import_lines(text: &str) -> Import {
    let mut scene = Scene {
        id: "log-0".into(),
        source: "tiny-log".into(),
        split: None,
        timestamps_us: Vec::new(),
        pedestrians: Vec::new(),
        vehicles: Vec::new(),
        box_tracks: Vec::new(),
        interactions: Default::default(),
    };
    let rows: Vec<(usize, &str, &str, f64, f64)> = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (
                f[0].parse().unwrap(),
                f[1],
                f[2],
                f[3].parse().unwrap(),
                f[4].parse().unwrap(),
            )
        })
        .collect();
    let frames = rows.iter().map(|r| r.0).max().unwrap() + 1;
    scene.timestamps_us = (0..frames as i64).map(|f| f * 100_000).collect();
    for &(f, kind, id, x, y) in &rows {
        if kind == "p" {
            let i = match scene.pedestrians.iter().position(|p| p.id == id) {
                Some(i) => i,
                None => {
                    scene.pedestrians.push(PedestrianTrack {
                        id: id.into(),
                        poses: vec![None; frames],
                    });
                    scene.pedestrians.len() - 1
                }
            };
            let mut pose: Pose = [[0.0; 3]; NUM_JOINTS];
            for (j, q) in pose.iter_mut().enumerate() {
                *q = [x + 0.01 * j as f64, y, 0.9 + 0.05 * j as f64];
            }
            scene.pedestrians[i].poses[f] = Some(pose);
        } else {
            let i = match scene.vehicles.iter().position(|v| v.id == id) {
                Some(i) => i,
                None => {
                    scene.vehicles.push(VehicleTrack {
                        id: id.into(),
                        category: Some("car".into()),
                        boxes: vec![None; frames],
                    });
                    scene.vehicles.len() - 1
                }
            };
            scene.vehicles[i].boxes[f] = Some(VehicleBox {
                center: [x, y, 0.8],
                length: 4.5,
                width: 1.9,
                height: 1.6,
                heading: 0.0,
            });
        }
    }
    let report = ImportReport {
        source: "tiny-log".into(),
        files: 1,
        records: rows.len(),
        vehicles: scene.vehicles.len(),
        pedestrians: scene.pedestrians.len(),
        ..ImportReport::default()
    };
    Import {
        scenes: vec![scene],
        report,
        skeleton: vehpose_data::Skeleton::Mrt,
    }
}

/// A new importer: a function from the source's files to an `Import`, written with
/// `write_import`; the scene set it gives opens, segments and holds the samples.
#[test]
fn a_new_importer_is_a_function_to_an_import_written_with_write_import() {
    let mut text = String::new();
    for f in 0..30 {
        text.push_str(&format!("{f} p walker {:.2} 0.0\n", 0.12 * f as f64));
        text.push_str(&format!("{f} v car {:.2} 4.0\n", 12.0 - 0.5 * f as f64));
    }
    let import = import_lines(&text);
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    write_import(&scenes, &import, false).unwrap();
    let set = SceneSet::open(&scenes).unwrap();
    assert_eq!(set.len(), 1);
    let scene = set.read_scene(0).unwrap();
    assert_eq!(scene.source, "tiny-log");
    assert_eq!((scene.pedestrians.len(), scene.vehicles.len()), (1, 1));
    let protocol = Protocol {
        name: "tiny".into(),
        fps: 10.0,
        t_in: 6,
        t_out: 4,
        horizons: vec![2, 4],
        resampling: Default::default(),
    };
    let mut cfg = SegmentConfig::new(protocol);
    cfg.stride = 5;
    let out = tmp.path().join("samples");
    let opts = SegmentSetOptions {
        split_fractions: [1.0, 0.0],
        ..SegmentSetOptions::default()
    };
    segment_set(&set, &cfg, &out, &opts).unwrap();
    let samples = SampleSet::open(&out, Condition { np: 1, k: 1 }, Split::Train).unwrap();
    assert_eq!(
        samples.len(),
        5,
        "windows of 10 frames every 5 in 30 frames"
    );
}
