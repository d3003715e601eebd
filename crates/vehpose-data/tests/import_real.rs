//! The importers on the real sample files of `../shared/data/real` (see its README): exact
//! figures. Each test skips, saying so, when that folder is absent.

use std::path::PathBuf;

mod common;
use common::real;
use vehpose_data::import::{av2, bvh, waymo_v2, womd};
use vehpose_data::scene::{BOX_CYCLIST, BOX_PEDESTRIAN};
use vehpose_data::skeleton::bone_lengths;

#[test]
fn womd_scenario_has_83_tracks_and_91_steps_at_10_hz() {
    let Some(real) = real() else { return };
    let path = real.join("waymo/motion/motion_data_one_scenario.tfrecord");
    let scenarios = womd::read_scenarios(&path).unwrap();
    assert_eq!(scenarios.len(), 1);
    let sc = &scenarios[0];
    assert_eq!(sc.scenario_id.as_deref(), Some("637f20cafde22ff8"));
    assert_eq!(sc.tracks.len(), 83);
    let of_type = |t: i32| {
        sc.tracks
            .iter()
            .filter(|k| k.object_type == Some(t))
            .count()
    };
    assert_eq!(of_type(womd::TYPE_VEHICLE), 70);
    assert_eq!(of_type(womd::TYPE_PEDESTRIAN), 10);
    assert_eq!(of_type(womd::TYPE_CYCLIST), 3);
    assert_eq!(sc.timestamps_seconds.len(), 91);

    let imp = womd::import(&[path]).unwrap();
    assert_eq!(imp.scenes.len(), 1);
    let s = &imp.scenes[0];
    assert_eq!(s.id, "637f20cafde22ff8");
    assert_eq!(s.num_frames(), 91);
    assert!(
        (s.frame_rate_hz().unwrap() - 10.0).abs() < 1e-3,
        "{:?}",
        s.frame_rate_hz()
    );
    assert!((s.duration_s() - 9.0).abs() < 1e-3);
    assert_eq!(s.vehicles.len(), 70);
    let cat = |c: &str| {
        s.box_tracks
            .iter()
            .filter(|b| b.category.as_deref() == Some(c))
            .count()
    };
    assert_eq!(cat(BOX_PEDESTRIAN), 10);
    assert_eq!(cat(BOX_CYCLIST), 3);
    assert_eq!(s.box_tracks.len(), 13);
    assert!(s.pedestrians.is_empty());
    assert_eq!(imp.report.vehicles, 70);
    assert_eq!(imp.report.box_pedestrians, 10);
    assert_eq!(imp.report.cyclists, 3);
    assert!(imp.report.skipped.is_empty(), "{:?}", imp.report.skipped);
    // Pedestrian boxes are person-sized (median height; a few boxes of children or of
    // partly seen people are smaller).
    let mut h: Vec<f64> = s
        .box_tracks
        .iter()
        .filter(|b| b.is_pedestrian())
        .flat_map(|b| b.boxes.iter().flatten().map(|x| x.height))
        .collect();
    h.sort_by(f64::total_cmp);
    let median = h[h.len() / 2];
    println!(
        "womd pedestrian box height: median {median} m over {} boxes",
        h.len()
    );
    assert!(median > 1.3 && median < 2.1, "{median}");
}

#[test]
fn av2_log_has_38_pedestrian_and_54_vehicle_tracks() {
    let Some(real) = real() else { return };
    let log = real.join("argoverse2/adcf7d18-0510-35b0-a2fa-b4cea13a6d76");
    let imp = av2::import(&[log]).unwrap();
    assert_eq!(imp.scenes.len(), 1);
    let s = &imp.scenes[0];
    println!("{}", imp.report);
    assert_eq!(s.id, "adcf7d18-0510-35b0-a2fa-b4cea13a6d76");
    assert_eq!(s.vehicles.len(), 54);
    let peds = s.box_tracks.iter().filter(|b| b.is_pedestrian()).count();
    assert_eq!(peds, 38);
    let rate = s.frame_rate_hz().unwrap();
    println!(
        "av2: {} frames, {rate} Hz, {} s",
        s.num_frames(),
        s.duration_s()
    );
    assert!((rate - 10.0).abs() < 0.2, "{rate}");
    // In the city frame, boxes are not near the origin of the ego frame.
    let b = s.vehicles[0].boxes.iter().flatten().next().unwrap();
    println!("first vehicle box {b:?}");
}

#[test]
fn waymo_v2_vehicle_pose_file_has_199_poses_at_10_hz() {
    let Some(real) = real() else { return };
    let path = real.join("waymo/v2/vehicle_pose/10023947602400723454_1120_000_1140_000.parquet");
    let segs = waymo_v2::read_vehicle_poses(&path).unwrap();
    assert_eq!(segs.len(), 1);
    let p = &segs[0];
    assert_eq!(p.segment, "10023947602400723454_1120_000_1140_000");
    assert_eq!(p.timestamps_us.len(), 199);
    let n = p.timestamps_us.len();
    let rate = (n - 1) as f64 / ((p.timestamps_us[n - 1] - p.timestamps_us[0]) as f64 / 1e6);
    assert!((rate - 10.0).abs() < 0.05, "{rate}");
    // Rigid transforms: orthonormal rotation, last row 0 0 0 1.
    for m in &p.world_from_vehicle {
        assert_eq!(&m[12..], &[0.0, 0.0, 0.0, 1.0]);
        for i in 0..3 {
            let norm: f64 = (0..3).map(|j| m[4 * i + j].powi(2)).sum();
            assert!((norm - 1.0).abs() < 1e-5, "{norm}");
        }
    }
    // The whole segment as a scene with a time base only (no lidar_box file here).
    let imp = waymo_v2::import(
        &[waymo_v2::SegmentFiles {
            lidar_box: None,
            vehicle_pose: path,
        }],
        None,
    )
    .unwrap();
    assert_eq!(imp.scenes[0].num_frames(), 199);
}

#[test]
fn cmu_walk_is_near_1_m_per_s_with_constant_bones() {
    let Some(real) = real() else { return };
    let path = real.join("cmu-mocap/131_01.bvh");
    let motion = bvh::read(&path).unwrap();
    assert_eq!(motion.frames(), 994);
    assert!((motion.frame_time_s - 1.0 / 120.0).abs() < 1e-6);
    let poses = motion.poses(&bvh::BvhOptions::default()).unwrap();
    // Bone lengths: forward kinematics is rigid, so every bone between two joints of one
    // BVH segment chain without a joint in between (the limbs, pelvis → hips) is exactly
    // constant; the trunk bones of our skeleton (pelvis → neck, neck → head top, neck →
    // shoulders) span the flexible CMU spine, neck and collar joints and change a little.
    let first = bone_lengths(&poses[0]);
    let mut change = [0.0f64; 14];
    for p in &poses {
        for (k, (a, b)) in bone_lengths(p).iter().zip(&first).enumerate() {
            change[k] = change[k].max((a - b).abs());
        }
    }
    println!("bone lengths {first:?}\nlargest change per bone {change:?} m");
    let trunk = [6, 7, 8, 11];
    for (k, c) in change.iter().enumerate() {
        if trunk.contains(&k) {
            assert!(*c < 0.01, "bone {k} changes by {c} m");
        } else {
            assert!(*c < 1e-9, "bone {k} changes by {c} m");
        }
    }
    // Realistic segment lengths (thigh, shin, upper arm, forearm) in metres.
    for k in [1, 4] {
        assert!(first[k] > 0.35 && first[k] < 0.5, "thigh {}", first[k]);
    }
    for k in [2, 5] {
        assert!(first[k] > 0.33 && first[k] < 0.5, "shin {}", first[k]);
    }
    for k in [9, 12] {
        assert!(first[k] > 0.2 && first[k] < 0.35, "upper arm {}", first[k]);
    }
    // Pelvis height and body height in metres, z up.
    let pelvis_z = poses[0][0][2];
    let head_z = poses[0][8][2];
    println!("pelvis z {pelvis_z}, head top z {head_z}");
    assert!(pelvis_z > 0.7 && pelvis_z < 1.2, "{pelvis_z}");
    assert!(head_z > 1.4 && head_z < 2.0, "{head_z}");
    // Walking speed: the root's horizontal speed over 1 s windows; the walking part's.
    let hz = 120;
    let speeds: Vec<f64> = (0..poses.len() - hz)
        .map(|f| {
            let a = poses[f][0];
            let b = poses[f + hz][0];
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
        })
        .collect();
    let max = speeds.iter().cloned().fold(0.0, f64::max);
    let mut walking: Vec<f64> = speeds.iter().cloned().filter(|&v| v > 0.5 * max).collect();
    walking.sort_by(f64::total_cmp);
    let median = walking[walking.len() / 2];
    println!("walking speed: median {median} m/s, max {max} m/s over 1 s windows");
    assert!(median > 0.8 && median < 1.6, "{median}");
}

#[test]
fn lift_gives_av2_pedestrians_cmu_bodies_that_follow_their_tracks() {
    use vehpose_data::lift::{LiftReport, MotionLibrary, lift_scene};
    let Some(real) = real() else { return };
    let motion: Vec<PathBuf> = [
        "131_01.bvh",
        "131_02.bvh",
        "two-person/22_08.bvh",
        "two-person/23_08.bvh",
    ]
    .iter()
    .map(|f| real.join("cmu-mocap").join(f))
    .collect();
    let lib = MotionLibrary::build(&motion, &bvh::BvhOptions::default()).unwrap();
    println!(
        "library: {} cycles (speeds {:?}), {} standing clips, body height {} m",
        lib.cycles.len(),
        lib.cycles
            .iter()
            .map(|c| (c.speed() * 100.0).round() / 100.0)
            .collect::<Vec<_>>(),
        lib.standing.len(),
        lib.body_height_m
    );
    assert!(lib.cycles.len() >= 3);
    let log = real.join("argoverse2/adcf7d18-0510-35b0-a2fa-b4cea13a6d76");
    let scene = av2::import(&[log]).unwrap().scenes.remove(0);
    let mut report = LiftReport::default();
    let lifted = lift_scene(&scene, &lib, &mut report).unwrap();
    println!("{report:?}");
    assert_eq!(lifted.pedestrians.len(), 38);
    assert_eq!(report.pedestrians, 38);
    assert!(lifted.box_tracks.iter().all(|b| !b.is_pedestrian()));
    assert_eq!(lifted.vehicles, scene.vehicles);
    let mut worst_root: f64 = 0.0;
    let mut worst_height: f64 = 0.0;
    let mut worst_thigh: f64 = 0.0;
    for p in &lifted.pedestrians {
        let b = scene.box_tracks.iter().find(|b| b.id == p.id).unwrap();
        let mut lens = Vec::new();
        for (pose, bx) in p.poses.iter().zip(&b.boxes) {
            assert_eq!(
                pose.is_some(),
                bx.is_some(),
                "a pose exactly where the box is"
            );
            let (Some(pose), Some(bx)) = (pose, bx) else {
                continue;
            };
            let r = pose[0];
            worst_root = worst_root.max((r[0] - bx.center[0]).hypot(r[1] - bx.center[1]));
            let ground = bx.center[2] - bx.height / 2.0;
            worst_height = worst_height.max(((pose[8][2] - ground) - bx.height).abs() / bx.height);
            lens.push(bone_lengths(pose));
        }
        // One body per track: the thighs keep their length.
        let thigh: Vec<f64> = lens.iter().map(|l| l[1]).collect();
        let (lo, hi) = thigh
            .iter()
            .fold((f64::MAX, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        worst_thigh = worst_thigh.max(hi - lo);
    }
    println!(
        "largest root–box centre distance {worst_root} m; head height vs box height off by at most {:.0} %",
        worst_height * 100.0
    );
    println!("largest thigh length change within a track {worst_thigh} m");
    assert!(worst_thigh < 1e-9, "{worst_thigh}");
    assert!(worst_root < 0.25, "{worst_root}");
    assert!(worst_height < 0.25, "{worst_height}");
}

#[test]
fn lift_walks_at_the_track_speed_and_stands_when_the_track_stands() {
    use vehpose_data::lift::{LiftReport, MotionLibrary, lift_scene};
    use vehpose_data::{BoxTrack, Scene, VehicleBox};
    let Some(real) = real() else { return };
    let motion = vec![
        real.join("cmu-mocap/131_01.bvh"),
        real.join("cmu-mocap/two-person/22_08.bvh"),
    ];
    let lib = MotionLibrary::build(&motion, &bvh::BvhOptions::default()).unwrap();
    // 10 Hz: 6 s walking along +y at 1.3 m/s, then 4 s standing still; box 1.75 m tall.
    let n = 100;
    let boxes: Vec<Option<VehicleBox>> = (0..n)
        .map(|f| {
            let t = f as f64 / 10.0;
            let y = 1.3 * t.min(6.0);
            Some(VehicleBox {
                center: [5.0, y, 0.875],
                length: 0.6,
                width: 0.6,
                height: 1.75,
                heading: std::f64::consts::FRAC_PI_2,
            })
        })
        .collect();
    let scene = Scene {
        id: "track".into(),
        source: "test".into(),
        split: None,
        timestamps_us: (0..n as i64).map(|f| f * 100_000).collect(),
        pedestrians: vec![],
        vehicles: vec![],
        box_tracks: vec![BoxTrack {
            id: "p".into(),
            category: Some("pedestrian".into()),
            boxes,
        }],
        interactions: Default::default(),
    };
    let mut report = LiftReport::default();
    let lifted = lift_scene(&scene, &lib, &mut report).unwrap();
    let poses: Vec<_> = lifted.pedestrians[0]
        .poses
        .iter()
        .map(|p| p.unwrap())
        .collect();
    println!("{report:?}");
    // Walking: the feet alternate (left − right ankle along y changes sign) and the body
    // faces +y (left hip at smaller x than the right hip when facing +y).
    let d: Vec<f64> = (10..55).map(|f| poses[f][3][1] - poses[f][6][1]).collect();
    let sign_changes = d
        .windows(2)
        .filter(|w| w[0].signum() != w[1].signum())
        .count();
    println!("ankle crossings while walking: {sign_changes}");
    assert!(sign_changes >= 4, "{d:?}");
    assert!(
        poses[30][1][0] < poses[30][4][0],
        "facing +y: left hip to the west"
    );
    // Standing (from 7 s on, after the blend): the feet stay put.
    let still = (75..n)
        .map(|f| {
            let (a, b) = (poses[f][3], poses[70][3]);
            (a[0] - b[0]).hypot(a[1] - b[1])
        })
        .fold(0.0, f64::max);
    println!("left ankle drift while standing {still} m");
    assert!(still < 0.15, "{still}");
    assert!(
        report.standing_frames >= 35 && report.walking_frames >= 55,
        "{report:?}"
    );
    // Feet on the ground, head top at the box height.
    let ground_ankle = poses[80][3][2].min(poses[80][6][2]);
    assert!(ground_ankle > 0.0 && ground_ankle < 0.2, "{ground_ankle}");
    assert!((poses[80][8][2] - 1.75).abs() < 0.2, "{}", poses[80][8][2]);
}

/// A sweep whose labels are all of skipped categories still needs its ego pose (it is a
/// frame of the scene): the real log with every label of one sweep made a BOLLARD and that
/// sweep's ego pose removed is refused, naming the timestamp.
#[test]
fn av2_frame_of_skipped_labels_without_an_ego_pose_is_refused() {
    use arrow::array::{Array, AsArray, Int64Array, StringArray};
    use arrow::compute::filter_record_batch;
    use arrow::ipc::writer::FileWriter;
    use std::sync::Arc;
    let Some(real) = real() else { return };
    let log = real.join("argoverse2/adcf7d18-0510-35b0-a2fa-b4cea13a6d76");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("adcf7d18-0510-35b0-a2fa-b4cea13a6d76");
    std::fs::create_dir(&out).unwrap();
    let write = |name: &str, batches: &[arrow::array::RecordBatch]| {
        let f = std::fs::File::create(out.join(name)).unwrap();
        let mut w = FileWriter::try_new(f, &batches[0].schema()).unwrap();
        for b in batches {
            w.write(b).unwrap();
        }
        w.finish().unwrap();
    };
    let ann = av2::read_feather(&log.join("annotations.feather")).unwrap();
    let ts_of = |b: &arrow::array::RecordBatch| -> Int64Array {
        let i = b.schema().index_of("timestamp_ns").unwrap();
        arrow::compute::cast(b.column(i), &arrow::datatypes::DataType::Int64)
            .unwrap()
            .as_primitive::<arrow::datatypes::Int64Type>()
            .clone()
    };
    let t0 = ts_of(&ann[0]).value(0);
    let relabelled: Vec<_> = ann
        .iter()
        .map(|b| {
            let ts = ts_of(b);
            let ci = b.schema().index_of("category").unwrap();
            let cat =
                arrow::compute::cast(b.column(ci), &arrow::datatypes::DataType::Utf8).unwrap();
            let cat = cat.as_string::<i32>();
            let new: StringArray = (0..b.num_rows())
                .map(|r| {
                    Some(if ts.value(r) == t0 {
                        "BOLLARD".to_string()
                    } else {
                        cat.value(r).to_string()
                    })
                })
                .collect();
            let mut cols = b.columns().to_vec();
            let new: Arc<dyn Array> = Arc::new(new);
            cols[ci] = arrow::compute::cast(&new, b.column(ci).data_type()).unwrap();
            arrow::array::RecordBatch::try_new(b.schema(), cols).unwrap()
        })
        .collect();
    write("annotations.feather", &relabelled);
    let ego = av2::read_feather(&log.join("city_SE3_egovehicle.feather")).unwrap();
    let kept: Vec<_> = ego
        .iter()
        .map(|b| {
            let ts = ts_of(b);
            let keep: arrow::array::BooleanArray =
                (0..b.num_rows()).map(|r| Some(ts.value(r) != t0)).collect();
            filter_record_batch(b, &keep).unwrap()
        })
        .collect();
    write("city_SE3_egovehicle.feather", &kept);
    let e = av2::import(&[out]).unwrap_err().to_string();
    assert!(
        e.contains(&format!("no ego pose at timestamp_ns {t0}")),
        "{e}"
    );
}

#[test]
fn rebody_gives_synthetic_pedestrians_mocap_bodies_on_their_own_tracks() {
    use vehpose_data::format::{SceneSet, WriteOptions};
    use vehpose_data::lift::{LiftReport, MotionLibrary, REBODY_SUFFIX, rebody_training_scenes};
    use vehpose_data::scene::Split;
    use vehpose_data::synth::{SynthConfig, generate_set};
    let Some(real) = real() else { return };
    let motion: Vec<PathBuf> = ["two-person/22_08.bvh", "two-person/23_08.bvh"]
        .iter()
        .map(|f| real.join("cmu-mocap").join(f))
        .collect();
    let lib = MotionLibrary::build(&motion, &bvh::BvhOptions::default()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let cfg = SynthConfig {
        scenes: 4,
        duration_s: 8.0,
        ..SynthConfig::default()
    };
    generate_set(&cfg, tmp.path(), WriteOptions::default()).unwrap();
    let set = SceneSet::open(tmp.path()).unwrap();
    let mut report = LiftReport::default();
    let out = rebody_training_scenes(&set, &lib, 0, [0.5, 0.25], &mut report).unwrap();
    // The split `segment` would give each scene, written in; a copy beside each training
    // scene, and none beside the others.
    let assigned = vehpose_data::segment::assign_splits(
        &(0..4)
            .map(|i| set.read_scene(i).unwrap().id)
            .collect::<Vec<_>>(),
        0,
        [0.5, 0.25],
    );
    let train = assigned.values().filter(|&&s| s == Split::Train).count();
    assert_eq!(train, 2);
    assert_eq!(out.len(), 4 + train);
    let mut copies = 0;
    for (i, s) in out.iter().enumerate() {
        let Some(id) = s.id.strip_suffix(REBODY_SUFFIX) else {
            assert_eq!(s.split, assigned.get(&s.id).copied());
            continue;
        };
        copies += 1;
        let original = &out[i - 1];
        assert_eq!(original.id, id);
        assert_eq!(
            (s.split, original.split),
            (Some(Split::Train), Some(Split::Train))
        );
        assert_eq!(s.vehicles, original.vehicles);
        assert_eq!(s.pedestrians.len(), original.pedestrians.len());
        for (p, q) in s.pedestrians.iter().zip(&original.pedestrians) {
            assert_eq!(p.id, q.id);
            let mut lens = Vec::new();
            for (a, b) in p.poses.iter().zip(&q.poses) {
                assert_eq!(
                    a.is_some(),
                    b.is_some(),
                    "a body exactly where there was one"
                );
                let (Some(a), Some(b)) = (a, b) else { continue };
                // The root stays on the track (the capture's sway beside it); the body is
                // the library's, not the synthetic one.
                assert!((a[0][0] - b[0][0]).hypot(a[0][1] - b[0][1]) < 0.25);
                lens.push(bone_lengths(a)[1]);
            }
            let (lo, hi) = lens
                .iter()
                .fold((f64::MAX, 0.0f64), |(x, y), &v| (x.min(v), y.max(v)));
            assert!(hi - lo < 1e-9, "one body per track: thigh {lo}..{hi}");
        }
        assert_ne!(s.pedestrians, original.pedestrians);
    }
    assert_eq!(copies, train);
    assert!(report.pedestrians > 0 && report.walking_frames > 0);
}
