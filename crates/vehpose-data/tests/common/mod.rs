//! Fixtures shared by the test files: a Waymo Perception v2 `lidar_box` + `vehicle_pose`
//! pair with the exact Waymo column names.
#![allow(dead_code)]

use arrow::array::{
    ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int8Array, Int64Array, StringArray,
};
use arrow::datatypes::{DataType, Field, Schema};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use std::f64::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use vehpose_data::import::waymo_v2::{self, SegmentFiles};

pub fn write_parquet(path: &Path, columns: Vec<(&str, ArrayRef)>) {
    let fields: Vec<Field> = columns
        .iter()
        .map(|(n, a)| Field::new(*n, a.data_type().clone(), true))
        .collect();
    let schema = Arc::new(Schema::new(fields));
    let batch =
        RecordBatch::try_new(schema.clone(), columns.into_iter().map(|c| c.1).collect()).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(path).unwrap(), schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

pub const SEG: &str = "seg_0001";

/// `world_from_vehicle` of frame `f`: yaw 90° (+ 0.1 rad per frame) and a translation.
pub fn pose_matrix(f: usize) -> [f64; 16] {
    let yaw = FRAC_PI_2 + 0.1 * f as f64;
    let (s, c) = yaw.sin_cos();
    [
        c,
        -s,
        0.0,
        100.0 + f as f64,
        s,
        c,
        0.0,
        200.0,
        0.0,
        0.0,
        1.0,
        5.0,
        0.0,
        0.0,
        0.0,
        1.0,
    ]
}

pub fn transform_column(rows: &[[f64; 16]], f32s: bool) -> ArrayRef {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    if f32s {
        let values = Float32Array::from(flat.iter().map(|&v| v as f32).collect::<Vec<_>>());
        let item = Arc::new(Field::new("item", DataType::Float32, true));
        Arc::new(FixedSizeListArray::new(item, 16, Arc::new(values), None))
    } else {
        let item = Arc::new(Field::new("item", DataType::Float64, true));
        Arc::new(FixedSizeListArray::new(
            item,
            16,
            Arc::new(Float64Array::from(flat)),
            None,
        ))
    }
}

pub fn times(n: usize) -> Vec<i64> {
    (0..n as i64)
        .map(|f| 1_600_000_000_000_000 + f * 100_000)
        .collect()
}

pub fn write_vehicle_pose(path: &Path, ts: &[i64], f32s: bool) {
    let m: Vec<[f64; 16]> = (0..ts.len()).map(pose_matrix).collect();
    write_parquet(
        path,
        vec![
            (
                waymo_v2::SEGMENT,
                Arc::new(StringArray::from(vec![SEG; ts.len()])),
            ),
            (waymo_v2::TIMESTAMP, Arc::new(Int64Array::from(ts.to_vec()))),
            (waymo_v2::TRANSFORM, transform_column(&m, f32s)),
        ],
    );
}

/// Boxes: vehicle "car" at (10, 0, 1) heading 0 in the vehicle frame at frames 0..3, a
/// pedestrian "ped" at (0, 5, 0.9) heading 0.5 at frames 1, 2, a sign at frame 0.
pub fn lidar_rows() -> Vec<(usize, &'static str, i8, [f64; 7])> {
    vec![
        (0, "car", 1, [10.0, 0.0, 1.0, 4.5, 1.9, 1.6, 0.0]),
        (1, "car", 1, [10.0, 0.0, 1.0, 4.5, 1.9, 1.6, 0.0]),
        (2, "car", 1, [10.0, 0.0, 1.0, 4.5, 1.9, 1.6, 0.0]),
        (1, "ped", 2, [0.0, 5.0, 0.9, 0.6, 0.6, 1.8, 0.5]),
        (2, "ped", 2, [0.0, 5.0, 0.9, 0.6, 0.6, 1.8, 0.5]),
        (0, "sign", 3, [3.0, 3.0, 2.0, 0.1, 0.5, 0.5, 0.0]),
    ]
}

pub fn lidar_columns(ts: &[i64]) -> Vec<(&'static str, ArrayRef)> {
    let rows: Vec<_> = lidar_rows()
        .into_iter()
        .map(|(f, id, ty, b)| (ts[f], id, ty, b))
        .collect();
    lidar_box_columns(SEG, &rows)
}

/// The `lidar_box` columns of `segment` for boxes given as (timestamp µs, id, type,
/// [cx, cy, cz, l, w, h, heading]) in the vehicle frame.
pub fn lidar_box_columns(
    segment: &str,
    rows: &[(i64, &str, i8, [f64; 7])],
) -> Vec<(&'static str, ArrayRef)> {
    let col = |k: usize| -> ArrayRef {
        Arc::new(Float64Array::from(
            rows.iter().map(|r| r.3[k]).collect::<Vec<_>>(),
        ))
    };
    let mut cols: Vec<(&str, ArrayRef)> = vec![
        (
            waymo_v2::SEGMENT,
            Arc::new(StringArray::from(vec![segment; rows.len()])),
        ),
        (
            waymo_v2::TIMESTAMP,
            Arc::new(Int64Array::from(
                rows.iter().map(|r| r.0).collect::<Vec<_>>(),
            )),
        ),
        (
            waymo_v2::OBJECT_ID,
            Arc::new(StringArray::from(
                rows.iter().map(|r| r.1).collect::<Vec<_>>(),
            )),
        ),
        (
            waymo_v2::TYPE,
            Arc::new(Int8Array::from(
                rows.iter().map(|r| r.2).collect::<Vec<_>>(),
            )),
        ),
    ];
    for (k, name) in waymo_v2::CENTER.iter().enumerate() {
        cols.push((name, col(k)));
    }
    for (k, name) in waymo_v2::SIZE.iter().enumerate() {
        cols.push((name, col(3 + k)));
    }
    cols.push((waymo_v2::HEADING, col(6)));
    cols
}

pub fn waymo_fixture(dir: &Path, f32s: bool) -> SegmentFiles {
    let ts = times(4);
    std::fs::create_dir_all(dir.join("vehicle_pose")).unwrap();
    std::fs::create_dir_all(dir.join("lidar_box")).unwrap();
    let vp = dir.join("vehicle_pose").join(format!("{SEG}.parquet"));
    let lb = dir.join("lidar_box").join(format!("{SEG}.parquet"));
    write_vehicle_pose(&vp, &ts, f32s);
    write_parquet(&lb, lidar_columns(&ts));
    SegmentFiles {
        lidar_box: Some(lb),
        vehicle_pose: vp,
    }
}

/// `../shared/data/real` beside the repository, located from this crate's folder, or
/// `None` (saying so) when it is absent: tests that read it skip.
pub fn real() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipped: the real sample data folder {} is absent",
            dir.display()
        );
        None
    }
}
