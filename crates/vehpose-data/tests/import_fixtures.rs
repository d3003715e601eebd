//! The importers on fixtures written here: a Waymo v2 `lidar_box` + `vehicle_pose` pair
//! with the exact Waymo column names, Waymo Open Motion TFRecords, an MRT array, a BVH
//! file; and the errors on bad input (truncated record, flipped byte, wrong or missing
//! column, NaN, unsorted timestamps), which name the file and the record.

use arrow::array::{Float64Array, Int64Array, StringArray};
use npyz::WriterBuilder;
use prost::Message;
use std::f64::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use vehpose_data::Error;
use vehpose_data::format::SceneSet;
use vehpose_data::import::waymo_v2;
use vehpose_data::import::{bvh, mrt, womd, write_import};

mod common;
use common::*;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() < tol
}

#[test]
fn waymo_v2_boxes_land_where_the_transform_says() {
    for f32s in [false, true] {
        let tmp = tempfile::tempdir().unwrap();
        waymo_fixture(tmp.path(), f32s);
        let segs = waymo_v2::find_segments(tmp.path()).unwrap();
        assert_eq!(segs.len(), 1);
        let imp = waymo_v2::import(&segs, None).unwrap();
        let tol = if f32s { 1e-4 } else { 1e-9 };
        let s = &imp.scenes[0];
        assert_eq!(s.id, SEG);
        assert_eq!(s.timestamps_us, times(4));
        assert_eq!(s.vehicles.len(), 1);
        assert_eq!(s.box_tracks.len(), 1);
        assert_eq!(imp.report.skipped.get("sign"), Some(&1));
        let car = &s.vehicles[0];
        assert_eq!(car.id, "car");
        assert!(car.boxes[3].is_none());
        for f in 0..3 {
            let b = car.boxes[f].unwrap();
            // Vehicle-frame (10, 0, 1) rotated by yaw = π/2 + 0.1 f, then translated.
            let yaw = FRAC_PI_2 + 0.1 * f as f64;
            let want = [
                100.0 + f as f64 + 10.0 * yaw.cos(),
                200.0 + 10.0 * yaw.sin(),
                6.0,
            ];
            for a in 0..3 {
                assert!(
                    close(b.center[a], want[a], tol),
                    "{f} {:?} {want:?}",
                    b.center
                );
            }
            assert!(close(b.heading, yaw, tol), "{}", b.heading);
            assert_eq!((b.length, b.width, b.height), (4.5, 1.9, 1.6));
        }
        let ped = &s.box_tracks[0];
        assert_eq!(ped.id, "ped");
        assert!(ped.is_pedestrian());
        assert!(ped.boxes[0].is_none());
        let b = ped.boxes[1].unwrap();
        // (0, 5) under yaw π/2 + 0.1: x = −5 sin(yaw), y = 5 cos(yaw).
        let yaw = FRAC_PI_2 + 0.1;
        assert!(close(b.center[0], 101.0 - 5.0 * yaw.sin(), tol));
        assert!(close(b.center[1], 200.0 + 5.0 * yaw.cos(), tol));
        assert!(close(b.heading, 0.5 + yaw, tol));

        // Written and read back as a native set.
        let out = tmp.path().join("set");
        let m = write_import(&out, &imp, false).unwrap();
        assert_eq!(m.counts.box_tracks, 1);
        let set = SceneSet::open(&out).unwrap();
        assert_eq!(set.read_scene(0).unwrap(), *s);
        assert!(out.join("box_tracks/part-00000.parquet").is_file());
        // Without the manifest, the folders are scanned, the box tracks included.
        std::fs::remove_file(out.join("manifest.json")).unwrap();
        let scanned = SceneSet::open(&out).unwrap();
        assert_eq!(scanned.manifest().counts.box_tracks, 1);
        let back = scanned.read_scene(0).unwrap();
        assert_eq!(back.box_tracks, s.box_tracks);
        assert_eq!(back.vehicles, s.vehicles);
    }
}

#[test]
fn waymo_v2_skeletons_join_by_track_id() {
    let tmp = tempfile::tempdir().unwrap();
    let segs = vec![waymo_fixture(tmp.path(), false)];
    // A native skeleton set: pedestrian "ped" at frames 1 and 2.
    let ts = times(4);
    let pose = [[1.0, 2.0, 3.0]; 15];
    let sk = vehpose_data::Scene {
        id: SEG.into(),
        source: "native".into(),
        split: None,
        timestamps_us: vec![ts[1], ts[2]],
        pedestrians: vec![vehpose_data::PedestrianTrack {
            id: "ped".into(),
            poses: vec![Some(pose), Some(pose)],
        }],
        vehicles: vec![],
        box_tracks: vec![],
        interactions: Default::default(),
    };
    let skdir = tmp.path().join("skeletons");
    vehpose_data::format::write_scenes(&skdir, &[sk], Default::default()).unwrap();
    let imp = waymo_v2::import(&segs, Some(&skdir)).unwrap();
    let s = &imp.scenes[0];
    assert_eq!(s.pedestrians.len(), 1);
    assert_eq!(
        s.pedestrians[0].poses,
        vec![None, Some(pose), Some(pose), None]
    );
    assert!(
        s.box_tracks.is_empty(),
        "the box track became the skeleton track"
    );
    assert_eq!(imp.report.pedestrians, 1);
    assert_eq!(imp.report.box_pedestrians, 0);
    assert_eq!(imp.skeleton, vehpose_data::Skeleton::Mrt);
    // Skeletons of the 3DSkelMo layout make an import of that skeleton.
    let skelmo = tmp.path().join("skelmo-skeletons");
    let opts = vehpose_data::format::WriteOptions {
        skeleton: vehpose_data::Skeleton::Skelmo,
        ..Default::default()
    };
    let set = vehpose_data::format::SceneSet::open(&skdir).unwrap();
    vehpose_data::format::write_scenes(&skelmo, &set.read_all().unwrap(), opts).unwrap();
    let imp = waymo_v2::import(&segs, Some(&skelmo)).unwrap();
    assert_eq!(imp.skeleton, vehpose_data::Skeleton::Skelmo);
}

fn expect_record_error(e: Error, file: &Path, record: &str, message: &str) {
    let text = e.to_string();
    assert!(text.contains(&file.display().to_string()), "{text}");
    assert!(text.contains(record), "{text}");
    assert!(text.contains(message), "{text}");
}

#[test]
fn waymo_v2_bad_input_names_file_and_record() {
    let tmp = tempfile::tempdir().unwrap();
    let seg = waymo_fixture(tmp.path(), false);
    let lb = seg.lidar_box.clone().unwrap();
    let ts = times(4);

    // Missing column.
    let mut cols = lidar_columns(&ts);
    cols.retain(|c| c.0 != waymo_v2::HEADING);
    write_parquet(&lb, cols);
    let e = waymo_v2::import(std::slice::from_ref(&seg), None).unwrap_err();
    expect_record_error(
        e,
        &lb,
        "",
        "missing column `[LiDARBoxComponent].box.heading`",
    );

    // Wrong type.
    let mut cols = lidar_columns(&ts);
    cols[4].1 = Arc::new(StringArray::from(vec!["x"; 6]));
    write_parquet(&lb, cols);
    let e = waymo_v2::import(std::slice::from_ref(&seg), None).unwrap_err();
    expect_record_error(e, &lb, "", "expected Float64 (or Float32), found Utf8");

    // NaN.
    let mut cols = lidar_columns(&ts);
    let mut x: Vec<f64> = lidar_rows().iter().map(|r| r.3[0]).collect();
    x[3] = f64::NAN;
    cols[4].1 = Arc::new(Float64Array::from(x));
    write_parquet(&lb, cols);
    let e = waymo_v2::import(std::slice::from_ref(&seg), None).unwrap_err();
    expect_record_error(e, &lb, "row 3 (segment \"seg_0001\"", "is NaN");

    // A box at a timestamp without a pose.
    let mut cols = lidar_columns(&ts);
    let mut t: Vec<i64> = lidar_rows().iter().map(|r| ts[r.0]).collect();
    t[2] += 1;
    cols[1].1 = Arc::new(Int64Array::from(t));
    write_parquet(&lb, cols);
    let e = waymo_v2::import(std::slice::from_ref(&seg), None).unwrap_err();
    expect_record_error(e, &lb, "row 2", "no vehicle pose at timestamp");

    // Unsorted vehicle poses.
    write_parquet(&lb, lidar_columns(&ts));
    let mut shuffled = ts.clone();
    shuffled.swap(1, 2);
    write_vehicle_pose(&seg.vehicle_pose, &shuffled, false);
    let e = waymo_v2::import(std::slice::from_ref(&seg), None).unwrap_err();
    expect_record_error(e, &seg.vehicle_pose, "row 2", "strictly increasing");
}

/// A TFRecord of `payloads` (length, masked CRC of the length, payload, masked CRC).
fn tfrecord(payloads: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::new();
    for p in payloads {
        let len = (p.len() as u64).to_le_bytes();
        out.extend_from_slice(&len);
        out.extend_from_slice(&womd::masked_crc(&len).to_le_bytes());
        out.extend_from_slice(p);
        out.extend_from_slice(&womd::masked_crc(p).to_le_bytes());
    }
    out
}

fn scenario(id: &str) -> womd::Scenario {
    let state = |x: f64, valid: bool| womd::ObjectState {
        center_x: Some(x),
        center_y: Some(2.0),
        center_z: Some(0.5),
        length: Some(4.0),
        width: Some(2.0),
        height: Some(1.5),
        heading: Some(0.25),
        velocity_x: Some(1.0),
        velocity_y: Some(0.0),
        valid: Some(valid),
    };
    womd::Scenario {
        timestamps_seconds: vec![0.0, 0.1, 0.2],
        tracks: vec![
            womd::Track {
                id: Some(7),
                object_type: Some(womd::TYPE_VEHICLE),
                states: vec![state(0.0, true), state(1.0, true), state(2.0, false)],
            },
            womd::Track {
                id: Some(8),
                object_type: Some(womd::TYPE_PEDESTRIAN),
                states: vec![state(5.0, false), state(5.1, true), state(5.2, true)],
            },
            womd::Track {
                id: Some(9),
                object_type: Some(4),
                states: vec![state(5.0, true); 3],
            },
        ],
        scenario_id: Some(id.into()),
        sdc_track_index: Some(0),
        current_time_index: Some(1),
    }
}

#[test]
fn womd_records_round_trip_and_corruption_is_caught() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("s.tfrecord");
    let bytes = tfrecord(&[scenario("a").encode_to_vec(), scenario("b").encode_to_vec()]);
    std::fs::write(&path, &bytes).unwrap();
    let imp = womd::import(std::slice::from_ref(&path)).unwrap();
    assert_eq!(imp.scenes.len(), 2);
    let s = &imp.scenes[1];
    assert_eq!(s.id, "b");
    assert_eq!(s.timestamps_us, vec![0, 100_000, 200_000]);
    assert_eq!(s.vehicles[0].id, "7");
    assert_eq!(s.vehicles[0].boxes[1].unwrap().center, [1.0, 2.0, 0.5]);
    assert!(s.vehicles[0].boxes[2].is_none());
    assert_eq!(s.box_tracks[0].id, "8");
    assert!(s.box_tracks[0].boxes[0].is_none());
    assert_eq!(imp.report.skipped.get("TYPE_OTHER"), Some(&2));

    let second = bytes.len() / 2;
    // Truncated: the second record loses its last bytes.
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    let e = womd::import(std::slice::from_ref(&path)).unwrap_err();
    expect_record_error(
        e,
        &path,
        &format!("record 1 (byte offset {second})"),
        "truncated record",
    );
    // A flipped payload byte: payload checksum mismatch.
    let mut bad = bytes.clone();
    bad[second + 20] ^= 0x40;
    std::fs::write(&path, &bad).unwrap();
    let e = womd::import(std::slice::from_ref(&path)).unwrap_err();
    expect_record_error(e, &path, "record 1", "payload checksum mismatch");
    // A flipped length byte: length checksum mismatch.
    let mut bad = bytes.clone();
    bad[0] ^= 0x01;
    std::fs::write(&path, &bad).unwrap();
    let e = womd::import(std::slice::from_ref(&path)).unwrap_err();
    expect_record_error(
        e,
        &path,
        "record 0 (byte offset 0)",
        "length checksum mismatch",
    );
    // Valid checksums, but NaN and unsorted timestamps.
    let mut sc = scenario("c");
    sc.tracks[0].states[1].center_y = Some(f64::NAN);
    std::fs::write(&path, tfrecord(&[sc.encode_to_vec()])).unwrap();
    let e = womd::import(std::slice::from_ref(&path)).unwrap_err();
    expect_record_error(
        e,
        &path,
        "record 0 (scenario \"c\"), track 7, step 1",
        "NaN",
    );
    let mut sc = scenario("d");
    sc.timestamps_seconds = vec![0.0, 0.2, 0.1];
    std::fs::write(&path, tfrecord(&[sc.encode_to_vec()])).unwrap();
    let e = womd::import(std::slice::from_ref(&path)).unwrap_err();
    expect_record_error(e, &path, "step 2", "strictly increasing");
}

#[test]
fn womd_real_record_with_a_flipped_byte_fails() {
    let real = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/real/waymo/motion/motion_data_one_scenario.tfrecord");
    if !real.is_file() {
        eprintln!("skipped: {} is absent", real.display());
        return;
    }
    let mut bytes = std::fs::read(&real).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("flipped.tfrecord");
    let k = bytes.len() / 2;
    bytes[k] ^= 0x10;
    std::fs::write(&path, &bytes).unwrap();
    let e = womd::read_scenarios(&path).unwrap_err();
    expect_record_error(
        e,
        &path,
        "record 0 (byte offset 0)",
        "payload checksum mismatch",
    );
}

fn write_npy(path: &Path, shape: &[u64], values: &[f64]) {
    let mut f = std::fs::File::create(path).unwrap();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut f)
        .begin_nd()
        .unwrap();
    w.extend(values.iter().copied()).unwrap();
    w.finish().unwrap();
}

#[test]
fn mrt_array_to_z_up_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("mrt_test.npy");
    // 2 scenes × 2 persons × 3 frames × 45; person 1 of scene 1 is zero padding, and its
    // frame 2 of person 0 too.
    let mut v = vec![0.0; 2 * 2 * 3 * 45];
    for s in 0..2 {
        for p in 0..2 {
            for f in 0..3 {
                if (s == 1 && p == 1) || (s == 1 && p == 0 && f == 2) {
                    continue;
                }
                for j in 0..15 {
                    let base = ((s * 2 + p) * 3 + f) * 45 + 3 * j;
                    // y up: height in y.
                    v[base] = p as f64 + 0.1 * f as f64;
                    v[base + 1] = 0.1 * j as f64;
                    v[base + 2] = s as f64;
                }
            }
        }
    }
    write_npy(&path, &[2, 2, 3, 45], &v);
    let opts = mrt::MrtOptions {
        fps: 25.0,
        unit_scale: 0.5,
    };
    let imp = mrt::import(std::slice::from_ref(&path), &opts).unwrap();
    assert_eq!(imp.scenes.len(), 2);
    let s0 = &imp.scenes[0];
    assert_eq!(s0.id, "mrt_test-00000");
    assert_eq!(s0.timestamps_us, vec![0, 40_000, 80_000]);
    assert_eq!(s0.pedestrians.len(), 2);
    let p = s0.pedestrians[1].poses[2].unwrap();
    // (x, y, z)·0.5 y-up → (x, −z, y)·0.5 z-up.
    assert!((p[4][0] - 0.5 * 1.2).abs() < 1e-12);
    assert!((p[4][2] - 0.5 * 0.4).abs() < 1e-12);
    assert_eq!(p[4][1], -0.0);
    let s1 = &imp.scenes[1];
    assert_eq!(s1.pedestrians.len(), 1, "the zero-padded person is dropped");
    assert!(s1.pedestrians[0].poses[2].is_none());
    assert!((s1.pedestrians[0].poses[0].unwrap()[0][1] + 0.5).abs() < 1e-12);

    // NaN names the entry.
    v[(2 * 3 + 1) * 45 + 3 * 4 + 1] = f64::NAN;
    write_npy(&path, &[2, 2, 3, 45], &v);
    let e = mrt::import(std::slice::from_ref(&path), &opts).unwrap_err();
    expect_record_error(
        e,
        &path,
        "scene 1, person 0, frame 1, joint 4 (right_hip), axis y",
        "NaN",
    );
    // Wrong shape.
    write_npy(&path, &[2, 2, 45, 3], &v);
    let e = mrt::import(std::slice::from_ref(&path), &opts).unwrap_err();
    expect_record_error(e, &path, "", "expected [scenes, persons, frames, 45]");
}

const BVH: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT LeftUpLeg { OFFSET 1 -1 0 CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT LeftLeg { OFFSET 0 -8 0 CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT LeftFoot { OFFSET 0 -8 0 CHANNELS 3 Zrotation Yrotation Xrotation
        End Site { OFFSET 0 0 2 } } } }
  JOINT RightUpLeg { OFFSET -1 -1 0 CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT RightLeg { OFFSET 0 -8 0 CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT RightFoot { OFFSET 0 -8 0 CHANNELS 3 Zrotation Yrotation Xrotation
        End Site { OFFSET 0 0 2 } } } }
  JOINT Spine { OFFSET 0 2 0 CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT Neck { OFFSET 0 8 0 CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT Neck1 { OFFSET 0 1 0 CHANNELS 3 Zrotation Yrotation Xrotation
        JOINT Head { OFFSET 0 1 0 CHANNELS 3 Zrotation Yrotation Xrotation
          End Site { OFFSET 0 2 0 } } }
      JOINT LeftArm { OFFSET 3 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
        JOINT LeftForeArm { OFFSET 5 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
          JOINT LeftHand { OFFSET 4 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
            End Site { OFFSET 1 0 0 } } } }
      JOINT RightArm { OFFSET -3 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
        JOINT RightForeArm { OFFSET -5 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
          JOINT RightHand { OFFSET -4 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
            End Site { OFFSET -1 0 0 } } } } } }
}
MOTION
Frames: 2
Frame Time: 0.5
";

#[test]
fn bvh_forward_kinematics_and_errors() {
    let p = Path::new("t.bvh");
    // 16 joints × 3 rotation channels + the root's 3 positions.
    let zeros = |n: usize| vec!["0"; n].join(" ");
    let text = format!("{BVH}0 18 0 {}\n10 18 0 0 90 {}\n", zeros(51), zeros(49));
    let m = bvh::parse(p, &text).unwrap();
    assert_eq!(m.frames(), 2);
    let opts = bvh::BvhOptions {
        unit_scale: 0.1,
        y_up: true,
    };
    let poses = m.poses(&opts).unwrap();
    // Frame 0: pelvis at y = 18 units = 1.8 m → z = 1.8; left hip at x = 1 → 0.1 m.
    assert_eq!(poses[0][0], [0.0, -0.0, 1.8]);
    assert!((poses[0][1][0] - 0.1).abs() < 1e-12);
    assert!(
        (poses[0][3][2] - 0.1).abs() < 1e-12,
        "left ankle z {}",
        poses[0][3][2]
    );
    // Neck = Head's grandparent (Neck), head top = Head's end site.
    assert!((poses[0][7][2] - 2.8).abs() < 1e-12);
    assert!((poses[0][8][2] - 3.2).abs() < 1e-12);
    assert!((poses[0][11][0] - 1.2).abs() < 1e-12, "left wrist x");
    // Frame 1: root rotated 90° about y (the BVH up axis) and moved 10 units along x.
    let lh = poses[1][1];
    assert!(
        (lh[0] - 1.0).abs() < 1e-12 && (lh[1] - 0.1).abs() < 1e-12,
        "{lh:?}"
    );
    assert_eq!(m.timestamps_us(), vec![0, 500_000]);

    let lines = text.lines().count();
    let bad = text.replace("Frames: 2", "Frames: 3");
    let e = bvh::parse(p, &bad).unwrap_err().to_string();
    assert!(
        e.contains("t.bvh: record line")
            && e.contains("announces 3 frames")
            && e.contains("at most 2"),
        "{e}"
    );
    // A count far beyond what the file holds is refused before anything is allocated for it
    // (it was a capacity-overflow panic).
    for huge in ["99999999999999999999", "1e300", "18446744073709551615"] {
        let bad = text.replace("Frames: 2", &format!("Frames: {huge}"));
        let e = bvh::parse(p, &bad).unwrap_err().to_string();
        assert!(e.contains("at most 2 frames of 54 channels"), "{huge}: {e}");
    }
    let bad = text.replace("10 18 0 0 90", "10 18 0 0 nan");
    let e = bvh::parse(p, &bad).unwrap_err().to_string();
    assert!(
        e.contains(&format!("line {lines}")) && e.contains("not finite"),
        "{e}"
    );
    let bad = text.replace("10 18 0 0 90 0 ", "10 18 0 0 90 ");
    let e = bvh::parse(p, &bad).unwrap_err().to_string();
    assert!(e.contains("frame 1 has 53 values, expected 54"), "{e}");
}

/// A hierarchy nested 200 000 joints deep parses (iteratively: it was a stack overflow in
/// `import bvh` and `lift`), and the conversion then refuses it for its missing joints.
#[test]
fn bvh_nested_deeper_than_any_stack() {
    let depth = 200_000;
    let mut text = String::from(
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n",
    );
    for i in 0..depth {
        text.push_str(&format!("JOINT j{i} {{ OFFSET 0 1 0\n"));
    }
    text.push_str("End Site { OFFSET 0 1 0 }\n");
    for _ in 0..depth {
        text.push_str("}\n");
    }
    text.push_str("}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n");
    let m = bvh::parse(Path::new("deep.bvh"), &text).unwrap();
    assert_eq!(m.joints.len(), depth + 1);
    assert_eq!(m.joints[depth].parent, Some(depth - 1));
    let e = m
        .poses(&bvh::BvhOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("deep.bvh"), "{e}");
    // Unbalanced braces: a clean error, not a panic.
    let cut = text.replacen("}\n}\nMOTION", "MOTION", 1);
    assert!(bvh::parse(Path::new("deep.bvh"), &cut).is_err());
}

/// A `.npy` file (format 1.0) with the header `shape` written as given and `data` after it.
fn raw_npy(path: &Path, shape: &str, data: &[u8]) {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    bytes.extend(data);
    std::fs::write(path, bytes).unwrap();
}

/// A declared shape whose product overflows, or that the file cannot hold, or that holds
/// nothing: a clean error naming the file (the first was a panic, the last an empty set).
#[test]
fn mrt_shapes_beyond_the_file_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("bad.npy");
    let opts = mrt::MrtOptions {
        fps: 25.0,
        unit_scale: 1.0,
    };
    let data = vec![0u8; 8 * 45];
    for (shape, message) in [
        (
            "(4294967296, 4294967296, 4294967296, 45)",
            "declares more values",
        ),
        ("(1000000, 1, 1, 45)", "declares more values"),
        ("(1, 1, 0, 45)", "holds no poses"),
    ] {
        raw_npy(&path, shape, &data);
        let e = mrt::import(std::slice::from_ref(&path), &opts).unwrap_err();
        let t = e.to_string();
        assert!(t.contains("bad.npy") && t.contains(message), "{shape}: {t}");
    }
    // The same writer with a shape that fits reads.
    raw_npy(&path, "(1, 1, 1, 45)", &data);
    assert!(mrt::read_array(&path).is_ok());
}
