//! `import::skelmo`: SMPL forward kinematics against hand-computed joints, the released
//! Waymo-3DSkelMo layout joined with a tiny Waymo v2 segment end to end (10 and 30 fps), and
//! the errors, each naming the file and the key or frame.
//!
//! The `.npz` fixture (`tests/fixtures/skelmo/`, written by its `make_fixture.py`) is an
//! SMPL-shaped model with a random 40-vertex template and the real SMPL kinematic tree, and
//! three pedestrians in two contexts; the Waymo v2 Parquet of those contexts is written here.

mod common;

use arrow::array::{Int64Array, StringArray};
use common::{lidar_box_columns, pose_matrix, transform_column, write_parquet};
use npyz::WriterBuilder;
use std::f64::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use vehpose_data::format::SceneSet;
use vehpose_data::import::skelmo::{
    self, BODY_JOINTS, BetasChoice, MotionFps, SMPL_JOINTS, SMPL_OF_SKELMO, SkelmoOptions,
    SmplModel,
};
use vehpose_data::import::{Import, waymo_v2, write_import};
use vehpose_data::resample::{ResampleOptions, resample_scene};
use vehpose_data::scene::Split;
use vehpose_data::skeleton::{SKELMO_JOINT_NAMES, Skeleton};

const T0: i64 = 1_600_000_000_000_000;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/skelmo")
}

fn model_path() -> PathBuf {
    fixture().join("smpl/SMPL_NEUTRAL.npz")
}

fn model() -> SmplModel {
    SmplModel::load(&model_path()).unwrap()
}

fn frame(f: i64) -> i64 {
    T0 + f * 100_000
}

/// An array of the fixture's `expected.npz`.
fn expected(key: &str) -> Vec<f64> {
    let mut npz = npyz::npz::NpzArchive::open(fixture().join("expected.npz")).unwrap();
    npz.by_name(key)
        .unwrap()
        .unwrap()
        .into_vec::<f64>()
        .unwrap()
}

fn joints_of(v: &[f64]) -> [[f64; 3]; SMPL_JOINTS] {
    std::array::from_fn(|j| [v[j * 3], v[j * 3 + 1], v[j * 3 + 2]])
}

fn close3(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

const ZERO_BODY: [f64; BODY_JOINTS * 3] = [0.0; BODY_JOINTS * 3];
const LEFT_KNEE: usize = 4;
const LEFT_ANKLE: usize = 7;
const LEFT_FOOT: usize = 10;

#[test]
fn fk_zero_pose_is_the_rest_joints_plus_trans() {
    let m = model();
    let rest = m.rest_joints_for(&[]);
    let want = joints_of(&expected("j_rest_zero"));
    for j in 0..SMPL_JOINTS {
        assert!(close3(rest[j], want[j], 1e-12), "joint {j}");
    }
    assert_eq!(m.num_betas(), 10);
    let trans = [10.0, 20.0, 0.05];
    let posed = m.posed_joints(&rest, [0.0; 3], &ZERO_BODY, trans);
    for j in 0..SMPL_JOINTS {
        assert!(close3(posed[j], add(rest[j], trans), 1e-12), "joint {j}");
    }
}

#[test]
fn fk_a_left_knee_rotation_moves_exactly_its_descendants_about_the_knee() {
    let m = model();
    let rest = m.rest_joints_for(&[]);
    let mut body = ZERO_BODY;
    body[(LEFT_KNEE - 1) * 3] = FRAC_PI_2; // 90° about x
    let posed = m.posed_joints(&rest, [0.0; 3], &body, [0.0; 3]);
    // Rx(90°): (x, y, z) → (x, −z, y).
    let rx = |v: [f64; 3]| [v[0], -v[2], v[1]];
    for j in 0..SMPL_JOINTS {
        let want = if j == LEFT_ANKLE || j == LEFT_FOOT {
            add(rest[LEFT_KNEE], rx(sub(rest[j], rest[LEFT_KNEE])))
        } else {
            rest[j]
        };
        assert!(
            close3(posed[j], want, 1e-12),
            "joint {j}: {:?} vs {want:?}",
            posed[j]
        );
    }
    assert!(!close3(posed[LEFT_ANKLE], rest[LEFT_ANKLE], 1e-3));
}

#[test]
fn fk_global_orient_rotates_about_the_pelvis_rest_position() {
    let m = model();
    let rest = m.rest_joints_for(&[]);
    let trans = [1.0, 2.0, 3.0];
    let posed = m.posed_joints(&rest, [0.0, 0.0, FRAC_PI_2], &ZERO_BODY, trans);
    // Rz(90°): (x, y, z) → (−y, x, z), about the pelvis, then + trans.
    let rz = |v: [f64; 3]| [-v[1], v[0], v[2]];
    assert!(
        rest[0][0].abs() > 1e-3 || rest[0][1].abs() > 1e-3,
        "pelvis off the axis"
    );
    for j in 0..SMPL_JOINTS {
        let want = add(add(rest[0], rz(sub(rest[j], rest[0]))), trans);
        assert!(close3(posed[j], want, 1e-12), "joint {j}");
    }
    // The pelvis stays where it rests (rotating about the origin would move it).
    assert!(close3(posed[0], add(rest[0], trans), 1e-12));
}

#[test]
fn fk_stored_betas_move_the_rest_joints_by_the_regressed_shapedirs() {
    let m = model();
    let betas = expected("betas_a");
    let rest = m.rest_joints_for(&betas);
    let want = joints_of(&expected("j_rest_ped_a"));
    let zero = m.rest_joints_for(&[]);
    for j in 0..SMPL_JOINTS {
        assert!(close3(rest[j], want[j], 1e-12), "joint {j}");
        let shift: [f64; 3] = std::array::from_fn(|a| {
            (0..m.num_betas())
                .map(|b| m.joint_shapedirs[b][j][a] * betas[b])
                .sum()
        });
        assert!(close3(rest[j], add(zero[j], shift), 1e-12), "joint {j}");
    }
    assert!(
        !close3(rest[0], zero[0], 1e-4),
        "the betas change the joints"
    );
    // More betas than the model has: the rest are ignored; fewer: zero-padded.
    let mut long = betas.clone();
    long.extend([5.0; 6]);
    assert_eq!(m.rest_joints_for(&long), rest);
    let short = m.rest_joints_for(&betas[..3]);
    let mut padded = betas[..3].to_vec();
    padded.extend([0.0; 7]);
    assert_eq!(short, m.rest_joints_for(&padded));
}

// ---------------------------------------------------------------------------------------
// Waymo v2 segments of the fixture contexts.

/// Boxes as (frame, id, type, [cx, cy, cz, l, w, h, heading]) in the vehicle frame.
type Row = (i64, &'static str, i8, [f64; 7]);

fn write_segment(root: &Path, seg: &str, frames: i64, rows: &[Row]) {
    std::fs::create_dir_all(root.join("vehicle_pose")).unwrap();
    std::fs::create_dir_all(root.join("lidar_box")).unwrap();
    let ts: Vec<i64> = (0..frames).map(frame).collect();
    let m: Vec<[f64; 16]> = (0..frames as usize).map(pose_matrix).collect();
    write_parquet(
        &root.join("vehicle_pose").join(format!("{seg}.parquet")),
        vec![
            (
                waymo_v2::SEGMENT,
                Arc::new(StringArray::from(vec![seg; ts.len()])),
            ),
            (waymo_v2::TIMESTAMP, Arc::new(Int64Array::from(ts.clone()))),
            (waymo_v2::TRANSFORM, transform_column(&m, false)),
        ],
    );
    let rows: Vec<_> = rows
        .iter()
        .map(|&(f, id, ty, b)| (frame(f), id, ty, b))
        .collect();
    let cols = lidar_box_columns(seg, &rows);
    write_parquet(&root.join("lidar_box").join(format!("{seg}.parquet")), cols);
}

const CAR: [f64; 7] = [10.0, 0.0, 1.0, 4.5, 1.9, 1.6, 0.0];
const PED: [f64; 7] = [0.0, 5.0, 0.9, 0.6, 0.6, 1.8, 0.5];

/// `seg_train`: 4 frames, vehicles car1 (0..3) and car2 (1..3), a box of ped_a (replaced
/// by its skeleton) and a box-only pedestrian ped_x; `seg_val`: 3 frames, one truck.
fn waymo_dir(dir: &Path) -> PathBuf {
    let root = dir.join("waymo_v2");
    let mut rows: Vec<Row> = Vec::new();
    for f in 0..4 {
        rows.push((f, "car1", 1, CAR));
        rows.push((f, "ped_a", 2, PED));
        if f > 0 {
            rows.push((f, "car2", 1, [-8.0, 3.0, 1.0, 4.0, 1.8, 1.5, 0.3]));
        }
    }
    rows.push((1, "ped_x", 2, PED));
    write_segment(&root, "seg_train", 4, &rows);
    let rows: Vec<Row> = (0..3)
        .map(|f| (f, "truck", 1, [20.0, 0.0, 1.5, 8.0, 2.5, 3.0, 0.0]))
        .collect();
    write_segment(&root, "seg_val", 3, &rows);
    root
}

fn opts(fps: MotionFps, betas: BetasChoice) -> SkelmoOptions {
    SkelmoOptions { fps, betas }
}

/// The fixture's motion folder `dir` imported with the fixture model and a Waymo v2 segment
/// written into a new temporary folder (returned, to keep it).
fn imported(dir: &str, fps: MotionFps, betas: BetasChoice) -> (tempfile::TempDir, Import) {
    let tmp = tempfile::tempdir().unwrap();
    let wd = waymo_dir(tmp.path());
    let imp =
        skelmo::import_dirs(&fixture().join(dir), &model_path(), &wd, &opts(fps, betas)).unwrap();
    (tmp, imp)
}

#[test]
fn import_10fps_joins_skeletons_with_the_segments_vehicles() {
    let tmp = tempfile::tempdir().unwrap();
    let wd = waymo_dir(tmp.path());
    let imp = skelmo::import_dirs(
        &fixture().join("final_10fps"),
        &model_path(),
        &wd,
        &SkelmoOptions::default(),
    )
    .unwrap();
    assert_eq!(imp.skeleton, Skeleton::Skelmo);
    assert_eq!(imp.skeleton.joint_names(), &SKELMO_JOINT_NAMES);
    let ids: Vec<&str> = imp.scenes.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids, ["seg_train", "seg_val"]);
    let (tr, va) = (&imp.scenes[0], &imp.scenes[1]);
    assert_eq!(tr.source, skelmo::SOURCE);
    // Their validation is what the paper reports on: our test; training is left to
    // segmentation's train/validation split.
    assert_eq!(tr.split, None);
    assert_eq!(va.split, Some(Split::Test));
    assert_eq!(tr.timestamps_us, (0..4).map(frame).collect::<Vec<_>>());
    assert_eq!(va.timestamps_us, (0..3).map(frame).collect::<Vec<_>>());
    let peds: Vec<&str> = tr.pedestrians.iter().map(|p| p.id.as_str()).collect();
    assert_eq!(peds, ["ped_a", "ped_b"]);
    let vehicles: Vec<&str> = tr.vehicles.iter().map(|v| v.id.as_str()).collect();
    assert_eq!(vehicles, ["car1", "car2"]);
    let boxes: Vec<&str> = tr.box_tracks.iter().map(|b| b.id.as_str()).collect();
    assert_eq!(
        boxes,
        ["ped_x"],
        "ped_a's box track became its skeleton track"
    );
    assert_eq!(va.pedestrians.len(), 1);
    assert_eq!(va.vehicles.len(), 1);
    let r = &imp.report;
    assert_eq!(r.source, skelmo::SOURCE);
    assert_eq!((r.pedestrians, r.vehicles, r.box_pedestrians), (3, 3, 1));
    // 4 Parquet files, 3 motion files, the model.
    assert_eq!(r.files, 8);
    // Parquet rows (7 poses + 15 boxes) and motion frames (4 + 2 + 3).
    assert_eq!(r.records, 7 + 15 + 9);
    assert!(r.notes.iter().any(|n| n.contains("betas: zero")), "{r}");
    // ped_b is at frames 1 and 2 only.
    let present: Vec<bool> = tr.pedestrians[1]
        .poses
        .iter()
        .map(Option::is_some)
        .collect();
    assert_eq!(present, [false, true, true, false]);
    // ped_a at frame 0: zero pose → the rest joints + trans, in the Skelmo order.
    let rest = joints_of(&expected("j_rest_zero"));
    let trans = [10.0, 20.0, 0.05];
    let p0 = tr.pedestrians[0].poses[0].unwrap();
    for k in 0..15 {
        assert!(
            close3(p0[k], add(rest[SMPL_OF_SKELMO[k]], trans), 1e-9),
            "{k}"
        );
    }
    assert_eq!(SKELMO_JOINT_NAMES[6], "left_ankle");
    assert!(close3(p0[6], add(rest[LEFT_ANKLE], trans), 1e-9));
    // Frame 1: the left knee bent 90° about x moves the left ankle about the knee.
    let p1 = tr.pedestrians[0].poses[1].unwrap();
    let t1 = [10.1, 20.0, 0.05];
    let rel = sub(rest[LEFT_ANKLE], rest[LEFT_KNEE]);
    let want = add(add(rest[LEFT_KNEE], [rel[0], -rel[2], rel[1]]), t1);
    assert!(close3(p1[6], want, 1e-9), "{:?} vs {want:?}", p1[6]);
    // The vehicles are the segment's, in the world frame.
    let car = tr.vehicles[0].boxes[0].unwrap();
    let m = pose_matrix(0);
    assert!((car.center[0] - (m[0] * 10.0 + m[3])).abs() < 1e-9);

    let out = tmp.path().join("set");
    write_import(&out, &imp, false).unwrap();
    let set = SceneSet::open(&out).unwrap();
    assert_eq!(set.len(), 2);
    assert_eq!(set.skeleton(), Skeleton::Skelmo);
    let back = set.read_scene(0).unwrap();
    assert_eq!(back.id, "seg_train");
    assert_eq!(back.split, None);
    assert_eq!(set.read_scene(1).unwrap().split, Some(Split::Test));
    assert_eq!(back.pedestrians.len(), 2);
    let b0 = back.pedestrians[0].poses[0].unwrap();
    assert!(close3(b0[0], p0[0], 1e-6));
}

#[test]
fn import_stored_betas_uses_the_files_betas_and_notes_the_lengths() {
    let (_tmp, imp) = imported("final_10fps", MotionFps::Ten, BetasChoice::Stored);
    let notes = imp.report.notes.join("\n");
    assert!(notes.contains("betas: as stored, the first 10"), "{notes}");
    assert!(notes.contains("1 file(s) store more than 10"), "{notes}");
    assert!(
        notes.contains("1 file(s) store fewer than 10; padded"),
        "{notes}"
    );
    let rest = joints_of(&expected("j_rest_ped_a"));
    let p0 = imp.scenes[0].pedestrians[0].poses[0].unwrap();
    assert!(close3(p0[0], add(rest[0], [10.0, 20.0, 0.05]), 1e-9));
}

#[test]
fn import_30fps_puts_poses_between_the_10hz_vehicle_frames() {
    let (_tmp, imp) = imported("final_30fps", MotionFps::Thirty, BetasChoice::Zero);
    assert_eq!(imp.scenes.len(), 1, "final_30fps holds seg_train only");
    let s = &imp.scenes[0];
    let mut want = Vec::new();
    for f in 0..3 {
        want.extend([frame(f), frame(f) + 33_333, frame(f) + 66_667]);
    }
    want.push(frame(3));
    assert_eq!(s.timestamps_us, want);
    let ped = &s.pedestrians[0];
    assert!(ped.poses.iter().all(Option::is_some));
    // The pelvis follows trans = (10 + t, 20, 0.05) with t in seconds from T0.
    let rest = joints_of(&expected("j_rest_zero"));
    for (k, t) in s.timestamps_us.iter().enumerate() {
        let x = 10.0 + (t - T0) as f64 / 1e6;
        let p = ped.poses[k].unwrap();
        assert!(
            close3(p[0], add(rest[0], [x, 20.0, 0.05]), 1e-9),
            "frame {k}"
        );
    }
    // Vehicles only at the segment's 10 Hz frames.
    let car: Vec<bool> = s.vehicles[0].boxes.iter().map(Option::is_some).collect();
    assert_eq!(car, (0..10).map(|k| k % 3 == 0).collect::<Vec<_>>());
    assert!(imp.report.notes.iter().any(|n| n.contains("30 fps")));
    // Resampling at 30 fps fills them in (the gaps are below MAX_GAP_S).
    let r = resample_scene(s, &ResampleOptions::new(30.0)).unwrap();
    assert!(r.vehicles[0].boxes.iter().all(Option::is_some));
    assert!(r.pedestrians[0].poses.iter().all(Option::is_some));
}

// ---------------------------------------------------------------------------------------
// Errors

enum Data {
    F(Vec<f64>),
    I(Vec<i64>),
}

/// The arrays of an `.npz`: (name, shape, values).
type Arrays = Vec<(&'static str, Vec<u64>, Data)>;

fn write_npz(path: &Path, arrays: &[(&str, Vec<u64>, Data)]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut npz = npyz::npz::NpzWriter::create(path).unwrap();
    for (name, shape, data) in arrays {
        let o = npyz::zip::write::FileOptions::default();
        match data {
            Data::F(v) => {
                let mut w = npz
                    .array::<f64>(name, o)
                    .unwrap()
                    .default_dtype()
                    .shape(shape)
                    .begin_nd()
                    .unwrap();
                w.extend(v.iter().copied()).unwrap();
                w.finish().unwrap();
            }
            Data::I(v) => {
                let mut w = npz
                    .array::<i64>(name, o)
                    .unwrap()
                    .default_dtype()
                    .shape(shape)
                    .begin_nd()
                    .unwrap();
                w.extend(v.iter().copied()).unwrap();
                w.finish().unwrap();
            }
        }
    }
}

/// A good motion file of 3 frames at seg_train's frames 0..2, with `edit` applied.
fn motion(edit: impl FnOnce(&mut Arrays)) -> Arrays {
    let mut a = vec![
        ("trans", vec![3, 3], Data::F(vec![1.0; 9])),
        ("root_orient", vec![3, 3], Data::F(vec![0.0; 9])),
        ("pose_body", vec![3, 69], Data::F(vec![0.0; 3 * 69])),
        ("betas", vec![10], Data::F(vec![0.0; 10])),
        (
            "waymo_timestamps",
            vec![3],
            Data::I((0..3).map(frame).collect()),
        ),
    ];
    edit(&mut a);
    a
}

fn set(a: &mut Arrays, key: &str, shape: Vec<u64>, data: Data) {
    let e = a.iter_mut().find(|e| e.0 == key).unwrap();
    e.1 = shape;
    e.2 = data;
}

/// Imports a motion folder holding `training/seg_train/ped.npz` = `arrays`; the error text.
fn import_error(tmp: &Path, arrays: &[(&str, Vec<u64>, Data)]) -> (PathBuf, String) {
    let wd = waymo_dir(tmp);
    let root = tmp.join("motion");
    let file = root.join("training/seg_train/ped.npz");
    write_npz(&file, arrays);
    let e = skelmo::import_dirs(&root, &model_path(), &wd, &SkelmoOptions::default())
        .expect_err("a bad motion file");
    (file, e.to_string())
}

fn expect(text: &str, parts: &[&str]) {
    for p in parts {
        assert!(text.contains(p), "{p:?} not in: {text}");
    }
}

#[test]
fn a_good_written_motion_file_imports() {
    let tmp = tempfile::tempdir().unwrap();
    let wd = waymo_dir(tmp.path());
    let root = tmp.path().join("motion");
    write_npz(&root.join("seg_train/ped.npz"), &motion(|_| {}));
    // A folder of context folders: no split.
    let imp = skelmo::import_dirs(&root, &model_path(), &wd, &SkelmoOptions::default()).unwrap();
    assert_eq!(imp.scenes.len(), 1);
    assert_eq!(imp.scenes[0].split, None);
    assert_eq!(imp.scenes[0].pedestrians[0].id, "ped");
}

#[test]
fn wrong_shapes_name_the_file_key_and_expected_shape() {
    let tmp = tempfile::tempdir().unwrap();
    let (file, e) = import_error(
        tmp.path(),
        &motion(|a| set(a, "trans", vec![3, 2], Data::F(vec![0.0; 6]))),
    );
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `trans`",
            "shape [3, 2]",
            "expected [3, 3]",
        ],
    );
    let tmp = tempfile::tempdir().unwrap();
    let (file, e) = import_error(
        tmp.path(),
        &motion(|a| set(a, "pose_body", vec![3, 63], Data::F(vec![0.0; 3 * 63]))),
    );
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `pose_body`",
            "expected [3, 69]",
        ],
    );
}

#[test]
fn a_timestamp_off_the_segment_names_the_file_and_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let ts = vec![frame(0), frame(1), frame(2) + 1];
    let (file, e) = import_error(
        tmp.path(),
        &motion(|a| set(a, "waymo_timestamps", vec![3], Data::I(ts))),
    );
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `waymo_timestamps`, frame 2",
            "matches no frame of Waymo v2 segment \"seg_train\"",
        ],
    );
}

#[test]
fn nan_and_missing_keys_name_the_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let mut body = vec![0.0; 3 * 69];
    body[69 + 5] = f64::NAN;
    let (file, e) = import_error(
        tmp.path(),
        &motion(|a| set(a, "pose_body", vec![3, 69], Data::F(body))),
    );
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `pose_body`",
            "NaN at index [1, 5]",
        ],
    );
    let tmp = tempfile::tempdir().unwrap();
    let (file, e) = import_error(
        tmp.path(),
        &motion(|a| set(a, "trans", vec![3, 3], Data::F(vec![f64::INFINITY; 9]))),
    );
    expect(
        &e,
        &[&file.display().to_string(), "key `trans`", "infinite"],
    );
    let tmp = tempfile::tempdir().unwrap();
    let (file, e) = import_error(tmp.path(), &motion(|a| a.retain(|e| e.0 != "root_orient")));
    expect(
        &e,
        &[&file.display().to_string(), "key `root_orient`", "missing"],
    );
}

#[test]
fn pickled_arrays_are_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let wd = waymo_dir(tmp.path());
    let root = fixture().join("bad/pickled");
    let e = skelmo::import_dirs(&root, &model_path(), &wd, &SkelmoOptions::default())
        .unwrap_err()
        .to_string();
    let file = root.join("validation/seg_val/ped_c.npz");
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `pose_body`",
            "pickled object array",
        ],
    );
    let bad = fixture().join("bad/smpl_sparse_j_regressor.npz");
    let e = SmplModel::load(&bad).unwrap_err().to_string();
    expect(
        &e,
        &[
            &bad.display().to_string(),
            "key `J_regressor`",
            "pickled",
            "dense",
        ],
    );
}

#[test]
fn model_errors_name_the_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope/SMPL_NEUTRAL.npz");
    let e = SmplModel::load(&missing).unwrap_err().to_string();
    expect(&e, &[&missing.display().to_string(), "SMPL model file"]);
    // A good small model, one with a NaN in v_template, one whose J_regressor has the
    // wrong width and one with a bad kinematic tree.
    let p = tmp.path().join("ok.npz");
    write_npz(&p, &model_arrays(|_| {}));
    assert!(SmplModel::load(&p).is_ok());
    let p = tmp.path().join("nan.npz");
    let mut vt = vec![0.1; 15];
    vt[4] = f64::NAN;
    write_npz(
        &p,
        &model_arrays(|a| set(a, "v_template", vec![5, 3], Data::F(vt))),
    );
    let e = SmplModel::load(&p).unwrap_err().to_string();
    expect(
        &e,
        &[
            &p.display().to_string(),
            "key `v_template`",
            "NaN at index [1, 1]",
        ],
    );
    let p = tmp.path().join("wide.npz");
    write_npz(
        &p,
        &model_arrays(|a| set(a, "J_regressor", vec![24, 6], Data::F(vec![0.2; 144]))),
    );
    let e = SmplModel::load(&p).unwrap_err().to_string();
    expect(
        &e,
        &[
            &p.display().to_string(),
            "key `J_regressor`",
            "shape [24, 6]",
            "expected [24, 5]",
        ],
    );
    let p = tmp.path().join("tree.npz");
    write_npz(
        &p,
        &model_arrays(|a| {
            let kt = vec![-1i64; 48];
            set(a, "kintree_table", vec![2, 24], Data::I(kt))
        }),
    );
    let e = SmplModel::load(&p).unwrap_err().to_string();
    expect(
        &e,
        &[
            &p.display().to_string(),
            "key `kintree_table`",
            "joint 1's parent is -1",
        ],
    );
}

#[test]
fn a_context_without_a_segment_and_an_empty_folder_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let wd = waymo_dir(tmp.path());
    let root = tmp.path().join("motion");
    let file = root.join("training/seg_elsewhere/ped.npz");
    write_npz(&file, &motion(|_| {}));
    let e = skelmo::import_dirs(&root, &model_path(), &wd, &SkelmoOptions::default())
        .unwrap_err()
        .to_string();
    expect(
        &e,
        &[
            &file.display().to_string(),
            "context \"seg_elsewhere\"",
            "no Waymo v2 segment of this name",
        ],
    );
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(empty.join("training/seg_train")).unwrap();
    let e = skelmo::import_dirs(&empty, &model_path(), &wd, &SkelmoOptions::default())
        .unwrap_err()
        .to_string();
    expect(&e, &[&empty.display().to_string(), "no motion files"]);
}

#[test]
fn a_30fps_timestamp_outside_the_segment_names_the_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let wd = waymo_dir(tmp.path());
    let root = tmp.path().join("motion");
    let file = root.join("training/seg_train/ped.npz");
    let t30 = vec![frame(0), frame(0) + 33_333, frame(3) + 33_333];
    write_npz(
        &file,
        &motion(|a| a.push(("30fps_timestamps", vec![3], Data::I(t30)))),
    );
    let o = opts(MotionFps::Thirty, BetasChoice::Zero);
    let e = skelmo::import_dirs(&root, &model_path(), &wd, &o)
        .unwrap_err()
        .to_string();
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `30fps_timestamps`, frame 2",
            "outside Waymo v2 segment",
        ],
    );
    // A 10 fps file read as 30 fps: the key is missing.
    write_npz(&file, &motion(|_| {}));
    let e = skelmo::import_dirs(&root, &model_path(), &wd, &o)
        .unwrap_err()
        .to_string();
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `30fps_timestamps`",
            "missing",
        ],
    );
}

/// A small valid SMPL-shaped model (5 vertices, the real tree), with `edit` applied.
fn model_arrays(edit: impl FnOnce(&mut Arrays)) -> Arrays {
    let mut kt: Vec<i64> = vec![4294967295, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12];
    kt.extend([13, 14, 16, 17, 18, 19, 20, 21]);
    kt.extend(0..24);
    let mut a = vec![
        ("v_template", vec![5, 3], Data::F(vec![0.1; 15])),
        ("shapedirs", vec![5, 3, 10], Data::F(vec![0.0; 150])),
        ("J_regressor", vec![24, 5], Data::F(vec![0.2; 120])),
        ("kintree_table", vec![2, 24], Data::I(kt)),
    ];
    edit(&mut a);
    a
}

#[test]
fn at_30fps_waymo_timestamps_must_be_the_segments_own_frames() {
    // ped1's 30 fps times join the time base; ped2 claims one of them as a Waymo frame.
    let tmp = tempfile::tempdir().unwrap();
    let wd = waymo_dir(tmp.path());
    let root = tmp.path().join("motion");
    let t30 = vec![frame(0), frame(0) + 33_333, frame(1)];
    let ok = motion(|a| a.push(("30fps_timestamps", vec![3], Data::I(t30.clone()))));
    write_npz(&root.join("training/seg_train/ped1.npz"), &ok);
    let file = root.join("training/seg_train/ped2.npz");
    let bad = motion(|a| {
        let ts = vec![frame(0), frame(0) + 33_333, frame(1)];
        set(a, "waymo_timestamps", vec![3], Data::I(ts));
        a.push(("30fps_timestamps", vec![3], Data::I(t30)));
    });
    write_npz(&file, &bad);
    let o = opts(MotionFps::Thirty, BetasChoice::Zero);
    let e = skelmo::import_dirs(&root, &model_path(), &wd, &o)
        .unwrap_err()
        .to_string();
    expect(
        &e,
        &[
            &file.display().to_string(),
            "key `waymo_timestamps`, frame 1",
            "matches no frame",
            "(4 frames,",
        ],
    );
    // Without ped2 the import goes through: 4 segment frames + 1 in-between time.
    std::fs::remove_file(&file).unwrap();
    let imp = skelmo::import_dirs(&root, &model_path(), &wd, &o).unwrap();
    assert_eq!(imp.scenes[0].num_frames(), 5);
}
