//! Reading validates: every bad input gives an error naming the file and the problem (the
//! bad files are written here with arrow directly), and a user-style folder without a
//! manifest opens.

use arrow::array::{
    ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int32Array, Int64Array, ListArray,
    RecordBatch, StringArray,
};
use arrow::datatypes::{DataType, Field, Float64Type};
use parquet::arrow::ArrowWriter;
use std::path::Path;
use std::sync::Arc;
use vehpose_data::format::{JOINT_COLUMNS, OpenOptions, SceneSet, WriteOptions, write_scenes};
use vehpose_data::{Error, PedestrianTrack, Pose, Scene, Split, VehicleBox, VehicleTrack};

/// One pedestrian row: scene, timestamp, agent, 45 values (`None` = null).
type Row = (&'static str, i64, &'static str, [Option<f64>; 45]);

/// One vehicle row: scene, timestamp, agent, category, box values.
type VehRow = (
    &'static str,
    i64,
    &'static str,
    Option<&'static str>,
    [f64; 7],
);

fn vals(seed: f64) -> [Option<f64>; 45] {
    std::array::from_fn(|k| Some(seed + k as f64 * 0.25))
}

fn pose_of(seed: f64) -> Pose {
    let v = vals(seed);
    std::array::from_fn(|j| std::array::from_fn(|a| v[j * 3 + a].unwrap()))
}

fn strs(v: impl IntoIterator<Item = &'static str>) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(v))
}

fn write(path: &Path, columns: Vec<(&str, ArrayRef)>) {
    let batch = RecordBatch::try_from_iter(columns).unwrap();
    let f = std::fs::File::create(path).unwrap();
    let mut w = ArrowWriter::try_new(f, batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

/// The key columns of `rows`.
fn keys(rows: &[Row]) -> Vec<(&'static str, ArrayRef)> {
    vec![
        ("scene_id", strs(rows.iter().map(|r| r.0))),
        (
            "timestamp_us",
            Arc::new(Int64Array::from_iter_values(rows.iter().map(|r| r.1))),
        ),
        ("agent_id", strs(rows.iter().map(|r| r.2))),
    ]
}

/// A pedestrians table in the flat layout, skipping the columns in `skip`.
fn pedestrians(path: &Path, rows: &[Row], skip: &[&str]) {
    let mut cols = keys(rows);
    for (k, name) in JOINT_COLUMNS.iter().enumerate() {
        if skip.contains(&name.as_str()) {
            continue;
        }
        let a: ArrayRef = Arc::new(Float64Array::from_iter(rows.iter().map(|r| r.3[k])));
        cols.push((name.as_str(), a));
    }
    write(path, cols);
}

fn vehicles(path: &Path, rows: &[VehRow]) {
    let mut cols = vec![
        ("scene_id", strs(rows.iter().map(|r| r.0))),
        (
            "timestamp_us",
            Arc::new(Int64Array::from_iter_values(rows.iter().map(|r| r.1))) as ArrayRef,
        ),
        ("agent_id", strs(rows.iter().map(|r| r.2))),
        (
            "category",
            Arc::new(StringArray::from_iter(rows.iter().map(|r| r.3))) as ArrayRef,
        ),
    ];
    for (k, name) in [
        "center_x", "center_y", "center_z", "length", "width", "height", "heading",
    ]
    .into_iter()
    .enumerate()
    {
        cols.push((
            name,
            Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.4[k]))),
        ));
    }
    write(path, cols);
}

fn good_rows() -> Vec<Row> {
    // Sorted by time, agents interleaved (as a user might write them).
    vec![
        ("s1", 0, "a", vals(0.0)),
        ("s1", 0, "b", vals(1.0)),
        ("s1", 100_000, "b", vals(2.0)),
        ("s2", 50, "a", vals(3.0)),
        ("s1", 300_000, "a", vals(4.0)),
    ]
}

/// The error of opening and reading everything in `dir`, as text.
fn read_err(dir: &Path) -> String {
    match SceneSet::open(dir).and_then(|s| s.read_all()) {
        Ok(_) => panic!("{} read without error", dir.display()),
        Err(e) => e.to_string(),
    }
}

fn assert_has(msg: &str, needles: &[&str]) {
    for n in needles {
        assert!(msg.contains(n), "{n:?} not in error: {msg}");
    }
}

#[test]
fn user_folder_without_manifest_opens() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    pedestrians(&dir.join("pedestrians.parquet"), &good_rows(), &[]);
    let b = [1.0, 2.0, 0.5, 4.0, 1.8, 1.5, 0.1];
    vehicles(
        &dir.join("vehicles.parquet"),
        &[
            ("s1", 200_000, "car7", Some("car"), b),
            ("s3", 5, "bus", None, b),
        ],
    );
    let set = SceneSet::open(dir).unwrap();
    assert_eq!(set.scene_ids().collect::<Vec<_>>(), ["s1", "s2", "s3"]);
    let m = set.manifest();
    assert_eq!(m.counts.pedestrian_rows, 5);
    assert_eq!(m.counts.vehicle_rows, 2);
    assert_eq!(m.counts.pedestrian_tracks, 3);
    assert_eq!(m.scenes[0].frames, 4);
    assert_eq!(
        m.shards[0].pedestrians.as_deref(),
        Some("pedestrians.parquet")
    );
    assert_eq!(m.shards[0].frames, None);
    let vb = VehicleBox {
        center: [1.0, 2.0, 0.5],
        length: 4.0,
        width: 1.8,
        height: 1.5,
        heading: 0.1,
    };
    let expected = Scene {
        id: "s1".into(),
        source: "native".into(),
        split: None,
        // No frames table: the union of the scene's timestamps.
        timestamps_us: vec![0, 100_000, 200_000, 300_000],
        pedestrians: vec![
            PedestrianTrack {
                id: "a".into(),
                poses: vec![Some(pose_of(0.0)), None, None, Some(pose_of(4.0))],
            },
            PedestrianTrack {
                id: "b".into(),
                poses: vec![Some(pose_of(1.0)), Some(pose_of(2.0)), None, None],
            },
        ],
        vehicles: vec![VehicleTrack {
            id: "car7".into(),
            category: Some("car".into()),
            boxes: vec![None, None, Some(vb), None],
        }],
        box_tracks: vec![],
        interactions: Default::default(),
    };
    assert_eq!(set.read_scene(0).unwrap(), expected);
    let all = set.read_all().unwrap();
    assert_eq!(all[0], expected);
    assert_eq!(all[2].vehicles[0].category, None);
    assert_eq!(all.len(), 3);
    for (i, s) in all.iter().enumerate() {
        assert_eq!(&set.read_scene(i).unwrap(), s);
    }
    // Written natively, it reads back the same.
    let out = tmp.path().join("native");
    write_scenes(&out, &all, WriteOptions::default()).unwrap();
    assert_eq!(SceneSet::open(&out).unwrap().read_all().unwrap(), all);
}

#[test]
fn frames_table_gives_the_time_base() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    pedestrians(&dir.join("pedestrians.parquet"), &good_rows()[..3], &[]);
    write(
        &dir.join("frames.parquet"),
        vec![
            ("scene_id", strs(["s1"; 4])),
            (
                "timestamp_us",
                Arc::new(Int64Array::from(vec![0, 100_000, 200_000, 300_000])),
            ),
        ],
    );
    let s = SceneSet::open(dir).unwrap().read_scene(0).unwrap();
    assert_eq!(s.timestamps_us, [0, 100_000, 200_000, 300_000]);
    assert_eq!(s.pedestrians[0].poses[3], None);

    // A row whose timestamp is not a frame.
    let mut rows = good_rows()[..3].to_vec();
    rows[2].1 = 150_000;
    pedestrians(&dir.join("pedestrians.parquet"), &rows, &[]);
    let e = read_err(dir);
    assert_has(
        &e,
        &[
            "pedestrians.parquet",
            "row 2",
            "\"b\"",
            "timestamp_us 150000",
            "not in the frames table",
        ],
    );
}

#[test]
fn shard_folders_without_manifest_open() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let scenes: Vec<Scene> = (0..5)
        .map(|i| Scene {
            id: format!("scene-{i}"),
            source: "synthetic".into(),
            split: Some(Split::Train),
            timestamps_us: vec![0, 40_000, 80_000],
            pedestrians: vec![PedestrianTrack {
                id: "p".into(),
                poses: vec![Some(pose_of(i as f64)), None, Some(pose_of(9.0))],
            }],
            vehicles: vec![],
            box_tracks: vec![],
            interactions: Default::default(),
        })
        .collect();
    write_scenes(
        &dir,
        &scenes,
        WriteOptions {
            scenes_per_shard: 2,
            ..Default::default()
        },
    )
    .unwrap();
    std::fs::remove_file(dir.join("manifest.json")).unwrap();
    let set = SceneSet::open(&dir).unwrap();
    assert_eq!(set.manifest().shards.len(), 3);
    let back = set.read_all().unwrap();
    for (a, b) in back.iter().zip(&scenes) {
        assert_eq!(a.source, "native");
        assert_eq!(a.split, None);
        assert_eq!(
            (&a.id, &a.timestamps_us, &a.pedestrians),
            (&b.id, &b.timestamps_us, &b.pedestrians)
        );
    }
    assert_eq!(set.read_scene(3).unwrap(), back[3]);
}

#[test]
fn missing_files_and_folders() {
    let tmp = tempfile::tempdir().unwrap();
    let e = SceneSet::open(&tmp.path().join("nope")).unwrap_err();
    assert!(matches!(e, Error::Io { .. }));
    assert_has(&e.to_string(), &["nope"]);
    let e = SceneSet::open(tmp.path()).unwrap_err().to_string();
    assert_has(&e, &["manifest.json", "pedestrians.parquet"]);

    let dir = tmp.path().join("set");
    let s = Scene {
        id: "x".into(),
        source: "t".into(),
        split: None,
        timestamps_us: vec![0, 1],
        pedestrians: vec![PedestrianTrack {
            id: "p".into(),
            poses: vec![Some(pose_of(0.0)), None],
        }],
        vehicles: vec![],
        box_tracks: vec![],
        interactions: Default::default(),
    };
    write_scenes(&dir, std::slice::from_ref(&s), WriteOptions::default()).unwrap();
    std::fs::remove_file(dir.join("vehicles/part-00000.parquet")).unwrap();
    let e = SceneSet::open(&dir).unwrap_err();
    assert!(matches!(e, Error::Io { .. }));
    assert_has(&e.to_string(), &["vehicles/part-00000.parquet", "missing"]);

    // Not Parquet at all.
    std::fs::write(dir.join("vehicles/part-00000.parquet"), b"not parquet").unwrap();
    let set = SceneSet::open_with(&dir, &OpenOptions { verify_hash: false }).unwrap();
    let e = set.read_scene(0).unwrap_err().to_string();
    assert_has(
        &e,
        &["vehicles/part-00000.parquet", "not a readable Parquet file"],
    );

    // A broken manifest.
    std::fs::write(dir.join("manifest.json"), b"{\"format\": 1").unwrap();
    let e = SceneSet::open(&dir).unwrap_err().to_string();
    assert_has(&e, &["manifest.json", "not a valid manifest"]);
}

#[test]
fn changed_file_fails_the_hash() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let s = Scene {
        id: "x".into(),
        source: "t".into(),
        split: None,
        timestamps_us: vec![0, 100, 200],
        pedestrians: vec![PedestrianTrack {
            id: "p".into(),
            poses: vec![Some(pose_of(0.0)), None, Some(pose_of(1.0))],
        }],
        vehicles: vec![],
        box_tracks: vec![],
        interactions: Default::default(),
    };
    write_scenes(&dir, std::slice::from_ref(&s), WriteOptions::default()).unwrap();
    let frames = dir.join("frames/part-00000.parquet");
    // Rewrite the frames table without the middle frame: still valid Parquet.
    write(
        &frames,
        vec![
            ("scene_id", strs(["x"; 2])),
            ("timestamp_us", Arc::new(Int64Array::from(vec![0, 200]))),
        ],
    );
    let e = SceneSet::open(&dir).unwrap_err().to_string();
    assert_has(
        &e,
        &[
            "manifest.json",
            "content hash mismatch",
            "changed since",
            "frames/part-00000.parquet",
        ],
    );
    // Past the hash check, the row checks still catch it.
    let set = SceneSet::open_with(&dir, &OpenOptions { verify_hash: false }).unwrap();
    let e = set.read_scene(0).unwrap_err().to_string();
    assert_has(
        &e,
        &[
            "manifest.json",
            "should have 3 frames",
            "frames/part-00000.parquet",
        ],
    );
}

#[test]
fn timestamp_not_in_native_frames_table() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let s = Scene {
        id: "x".into(),
        source: "t".into(),
        split: None,
        timestamps_us: vec![0, 100, 200],
        pedestrians: vec![PedestrianTrack {
            id: "p".into(),
            poses: vec![Some(pose_of(0.0)), Some(pose_of(1.0)), None],
        }],
        vehicles: vec![],
        box_tracks: vec![],
        interactions: Default::default(),
    };
    write_scenes(&dir, std::slice::from_ref(&s), WriteOptions::default()).unwrap();
    write(
        &dir.join("frames/part-00000.parquet"),
        vec![
            ("scene_id", strs(["x"; 3])),
            (
                "timestamp_us",
                Arc::new(Int64Array::from(vec![0, 150, 200])),
            ),
        ],
    );
    let set = SceneSet::open_with(&dir, &OpenOptions { verify_hash: false }).unwrap();
    let e = set.read_scene(0).unwrap_err().to_string();
    assert_has(
        &e,
        &[
            "pedestrians/part-00000.parquet",
            "row 1",
            "timestamp_us 100",
            "not in the frames table",
            "frames/part-00000.parquet",
        ],
    );
}

#[test]
fn schema_errors_name_the_column() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let p = dir.join("pedestrians.parquet");
    let rows = good_rows();

    // A missing key column.
    let mut cols = keys(&rows);
    cols.remove(2);
    for (k, name) in JOINT_COLUMNS.iter().enumerate() {
        cols.push((
            name.as_str(),
            Arc::new(Float64Array::from_iter(rows.iter().map(|r| r.3[k]))),
        ));
    }
    write(&p, cols);
    assert_has(
        &read_err(dir),
        &["pedestrians.parquet", "missing column `agent_id`"],
    );

    // A wrong type.
    let mut cols = keys(&rows);
    cols[1].1 = strs(rows.iter().map(|_| "0"));
    for (k, name) in JOINT_COLUMNS.iter().enumerate() {
        cols.push((
            name.as_str(),
            Arc::new(Float64Array::from_iter(rows.iter().map(|r| r.3[k]))),
        ));
    }
    write(&p, cols);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "column `timestamp_us`",
            "expected Int64",
            "found Utf8",
        ],
    );

    let mut cols = keys(&rows);
    for name in JOINT_COLUMNS.iter() {
        let a: ArrayRef = if name == "neck_y" {
            strs(rows.iter().map(|_| "1"))
        } else {
            Arc::new(Float64Array::from(vec![1.0; rows.len()]))
        };
        cols.push((name.as_str(), a));
    }
    write(&p, cols);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "column `neck_y`",
            "expected Float64",
            "found Utf8",
        ],
    );

    // 14 joints.
    pedestrians(
        &p,
        &rows,
        &["right_wrist_x", "right_wrist_y", "right_wrist_z"],
    );
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "found 14 of 15 joints",
            "42 of 45",
            "`right_wrist_x`",
        ],
    );

    // Vehicles: a missing box column.
    std::fs::remove_file(&p).unwrap();
    write(
        &dir.join("vehicles.parquet"),
        vec![
            ("scene_id", strs(["s"])),
            ("timestamp_us", Arc::new(Int64Array::from(vec![0]))),
            ("agent_id", strs(["v"])),
            ("center_x", Arc::new(Float64Array::from(vec![0.0]))),
        ],
    );
    assert_has(
        &read_err(dir),
        &["vehicles.parquet", "missing column `center_y`"],
    );
}

#[test]
fn float32_and_integer_ids_are_accepted() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let mut cols: Vec<(&str, ArrayRef)> = vec![
        ("scene_id", Arc::new(Int32Array::from(vec![7, 7]))),
        ("timestamp_us", Arc::new(Int32Array::from(vec![0, 100_000]))),
        ("agent_id", Arc::new(Int64Array::from(vec![3, 3]))),
    ];
    for name in JOINT_COLUMNS.iter() {
        cols.push((
            name.as_str(),
            Arc::new(Float32Array::from(vec![0.5f32, -1.25])),
        ));
    }
    write(&dir.join("pedestrians.parquet"), cols);
    let s = SceneSet::open(dir).unwrap().read_scene(0).unwrap();
    assert_eq!(s.id, "7");
    assert_eq!(s.pedestrians[0].id, "3");
    assert_eq!(s.pedestrians[0].poses[1].unwrap()[14][2], -1.25);
}

fn list_values(rows: usize, per_row: usize) -> Float64Array {
    Float64Array::from_iter_values((0..rows * per_row).map(|k| k as f64 / 8.0))
}

#[test]
fn joints_list_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let p = dir.join("pedestrians.parquet");
    let item = Arc::new(Field::new("item", DataType::Float64, true));
    let key_cols = |n: usize| -> Vec<(&'static str, ArrayRef)> {
        vec![
            ("scene_id", strs(std::iter::repeat_n("s", n))),
            (
                "timestamp_us",
                Arc::new(Int64Array::from_iter_values((0..n as i64).map(|t| t * 10))),
            ),
            ("agent_id", strs(std::iter::repeat_n("p", n))),
        ]
    };
    // Fixed-size list of 45: accepted; values joint-major.
    let mut cols = key_cols(2);
    let fsl = FixedSizeListArray::new(item.clone(), 45, Arc::new(list_values(2, 45)), None);
    cols.push(("joints", Arc::new(fsl)));
    write(&p, cols);
    let s = SceneSet::open(dir).unwrap().read_scene(0).unwrap();
    let pose = s.pedestrians[0].poses[1].unwrap();
    assert_eq!(pose[0][0], 45.0 / 8.0);
    assert_eq!(pose[1][2], 50.0 / 8.0);

    // Fixed-size list of 42: a schema error with the count.
    let mut cols = key_cols(2);
    let fsl = FixedSizeListArray::new(item.clone(), 42, Arc::new(list_values(2, 42)), None);
    cols.push(("joints", Arc::new(fsl)));
    write(&p, cols);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "`joints`",
            "42 values",
            "expected 45",
        ],
    );

    // Variable lists: a null row is absent, a row of 42 is an error.
    let mut cols = key_cols(3);
    let lists = ListArray::from_iter_primitive::<Float64Type, _, _>([
        Some((0..45).map(|k| Some(k as f64)).collect::<Vec<_>>()),
        None,
        Some((0..45).map(|k| Some(-(k as f64))).collect::<Vec<_>>()),
    ]);
    cols.push(("joints", Arc::new(lists)));
    write(&p, cols);
    let s = SceneSet::open(dir).unwrap().read_scene(0).unwrap();
    assert_eq!(s.pedestrians[0].poses[1], None);
    assert_eq!(s.pedestrians[0].poses[2].unwrap()[14][2], -44.0);
    let mut cols = key_cols(2);
    let lists = ListArray::from_iter_primitive::<Float64Type, _, _>([
        Some((0..45).map(|k| Some(k as f64)).collect::<Vec<_>>()),
        Some((0..42).map(|k| Some(k as f64)).collect::<Vec<_>>()),
    ]);
    cols.push(("joints", Arc::new(lists)));
    write(&p, cols);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "row 1",
            "holds 42 values",
            "expected 45",
        ],
    );
}

#[test]
fn bad_values_name_row_agent_and_column() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let p = dir.join("pedestrians.parquet");
    let left_knee_y = JOINT_COLUMNS
        .iter()
        .position(|c| c == "left_knee_y")
        .unwrap();

    let mut rows = good_rows();
    rows[1].3[left_knee_y] = Some(f64::NAN);
    pedestrians(&p, &rows, &[]);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "row 1",
            "agent \"b\"",
            "timestamp_us 0",
            "`left_knee_y` is NaN",
        ],
    );

    let mut rows = good_rows();
    rows[4].3[44] = Some(f64::NEG_INFINITY);
    pedestrians(&p, &rows, &[]);
    assert_has(
        &read_err(dir),
        &["row 4", "agent \"a\"", "`right_wrist_z` is infinite"],
    );

    // A partially null pose names the joint; an all-null row is absent.
    let mut rows = good_rows();
    rows[2].3[left_knee_y] = None;
    pedestrians(&p, &rows, &[]);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "row 2",
            "`left_knee_y` is null",
            "44 other values",
        ],
    );
    let mut rows = good_rows();
    rows[2].3 = [None; 45];
    pedestrians(&p, &rows, &[]);
    let s = SceneSet::open(dir).unwrap().read_scene(0).unwrap();
    assert_eq!(
        s.timestamps_us,
        [0, 100_000, 300_000],
        "the absent row's time is still a frame"
    );
    assert_eq!(s.pedestrians[1].poses, [Some(pose_of(1.0)), None, None]);

    // Vehicles: partial nulls, negative sizes, changing categories.
    std::fs::remove_file(&p).unwrap();
    let v = dir.join("vehicles.parquet");
    let b = [0.0, 0.0, 0.0, 4.0, 2.0, 1.5, 0.0];
    let mut bad = b;
    bad[4] = -2.0;
    vehicles(&v, &[("s", 0, "car", None, b), ("s", 10, "car", None, bad)]);
    assert_has(
        &read_err(dir),
        &[
            "vehicles.parquet",
            "row 1",
            "agent \"car\"",
            "`width` is negative",
        ],
    );
    vehicles(
        &v,
        &[
            ("s", 0, "car", Some("car"), b),
            ("s", 10, "car", Some("bus"), b),
        ],
    );
    assert_has(
        &read_err(dir),
        &["vehicles.parquet", "row 1", "category \"bus\" differs"],
    );
    write(
        &v,
        vec![
            ("scene_id", strs(["s"])),
            ("timestamp_us", Arc::new(Int64Array::from(vec![0]))),
            ("agent_id", strs(["v"])),
            ("center_x", Arc::new(Float64Array::from(vec![Some(1.0)]))),
            ("center_y", Arc::new(Float64Array::from(vec![None]))),
            ("center_z", Arc::new(Float64Array::from(vec![Some(1.0)]))),
            ("length", Arc::new(Float64Array::from(vec![Some(1.0)]))),
            ("width", Arc::new(Float64Array::from(vec![Some(1.0)]))),
            ("height", Arc::new(Float64Array::from(vec![Some(1.0)]))),
            (
                "heading",
                Arc::new(Float64Array::from(vec![Some(f64::NAN)])),
            ),
        ],
    );
    assert_has(
        &read_err(dir),
        &["vehicles.parquet", "row 0", "`center_y` is null"],
    );
}

#[test]
fn timestamps_must_increase_per_agent() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let p = dir.join("pedestrians.parquet");
    let mut rows = good_rows();
    rows.push(("s1", 200_000, "a", vals(5.0)));
    pedestrians(&p, &rows, &[]);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "row 5",
            "agent \"a\"",
            "timestamp_us 200000",
            "does not follow",
            "row 4",
            "strictly increasing",
        ],
    );
    let mut rows = good_rows();
    rows.insert(3, ("s1", 100_000, "b", vals(5.0)));
    pedestrians(&p, &rows, &[]);
    assert_has(
        &read_err(dir),
        &[
            "pedestrians.parquet",
            "row 3",
            "agent \"b\"",
            "duplicate timestamp",
        ],
    );
    // The same timestamp for different agents or scenes is fine.
    pedestrians(&p, &good_rows(), &[]);
    assert!(SceneSet::open(dir).unwrap().read_all().is_ok());

    // Frames tables must increase too.
    write(
        &dir.join("frames.parquet"),
        vec![
            ("scene_id", strs(["s1", "s1"])),
            ("timestamp_us", Arc::new(Int64Array::from(vec![5, 5]))),
        ],
    );
    assert_has(
        &read_err(dir),
        &[
            "frames.parquet",
            "row 1",
            "strictly increasing",
            "duplicate",
        ],
    );
}

/// A manifest whose shard paths leave the set (`../../etc/passwd`, an absolute path) is
/// refused when the set is opened: nothing outside the folder is read.
#[test]
fn manifest_paths_outside_the_set_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    write_one_pedestrian_set(&dir, vec![0, 100, 200]);
    let manifest = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    for evil in [
        "../../etc/passwd",
        "/etc/passwd",
        "vehicles/../../x.parquet",
    ] {
        let bad = manifest.replace("vehicles/part-00000.parquet", evil);
        assert_ne!(bad, manifest);
        std::fs::write(dir.join("manifest.json"), bad).unwrap();
        for verify_hash in [false, true] {
            let e = SceneSet::open_with(&dir, &OpenOptions { verify_hash })
                .unwrap_err()
                .to_string();
            assert_has(
                &e,
                &["manifest.json", evil, "not a path inside the scene set"],
            );
        }
    }
}

/// Edited totals and rates in a manifest are refused when the set opens (they were
/// accepted): counts against the scene entries, an entry's frames against its span and
/// rate, the nominal rate against the entries'.
#[test]
fn manifest_totals_and_rates_must_agree_with_its_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    write_one_pedestrian_set(&dir, vec![0, 100_000, 200_000]);
    let path = dir.join("manifest.json");
    let good: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    type Edit = fn(&mut serde_json::Value);
    let edits: [(Edit, &str); 5] = [
        (|m| m["counts"]["frames"] = 7.into(), "counts.frames is 7"),
        (|m| m["counts"]["scenes"] = 2.into(), "counts.scenes is 2"),
        (
            |m| m["counts"]["pedestrian_tracks"] = 5.into(),
            "counts.pedestrian_tracks",
        ),
        (
            |m| m["frame_rate_hz"] = 25.0.into(),
            "frame_rate_hz is Some(25.0)",
        ),
        (
            |m| {
                m["scenes"][0]["frames"] = 0.into();
                m["counts"]["frames"] = 0.into();
            },
            "do not fit",
        ),
    ];
    for (edit, needle) in edits {
        let mut m = good.clone();
        edit(&mut m);
        std::fs::write(&path, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
        let e = SceneSet::open_with(&dir, &OpenOptions { verify_hash: false })
            .unwrap_err()
            .to_string();
        assert_has(&e, &["manifest.json", needle]);
    }
    std::fs::write(&path, serde_json::to_vec_pretty(&good).unwrap()).unwrap();
    assert!(SceneSet::open(&dir).is_ok());
}

/// A one-pedestrian scene `x` at `timestamps_us` (present at the first and the last frame
/// of three), written as the set `dir`.
fn write_one_pedestrian_set(dir: &std::path::Path, timestamps_us: Vec<i64>) {
    let poses = (0..timestamps_us.len())
        .map(|f| (f != 1).then(|| pose_of(f as f64)))
        .collect();
    let s = Scene {
        id: "x".into(),
        source: "t".into(),
        split: None,
        timestamps_us,
        pedestrians: vec![PedestrianTrack {
            id: "p".into(),
            poses,
        }],
        vehicles: vec![],
        box_tracks: vec![],
        interactions: Default::default(),
    };
    write_scenes(dir, std::slice::from_ref(&s), WriteOptions::default()).unwrap();
}
