//! Argoverse 2 sensor logs (SPEC §2): a log folder with `annotations.feather` (3D cuboids
//! in the ego frame, 10 Hz) and `city_SE3_egovehicle.feather` (the ego pose per sensor
//! timestamp), both Arrow IPC files (Feather v2, LZ4-compressed) → one scene per log in
//! the city frame.
//!
//! - Time base: the log's annotation timestamps (`timestamp_ns`, to microseconds by
//!   rounding; they must stay distinct). Each needs an ego pose at exactly that timestamp.
//! - Box to the city frame: center = R_ego·t + t_ego; yaw = the heading of R_ego·R_box·x̂
//!   (quaternions `qw, qx, qy, qz`, normalised); `length_m`, `width_m`, `height_m` kept.
//! - Categories (SPEC §2): REGULAR_VEHICLE, LARGE_VEHICLE, BUS, ARTICULATED_BUS,
//!   SCHOOL_BUS, BOX_TRUCK, TRUCK, TRUCK_CAB, VEHICULAR_TRAILER, MOTORCYCLE → vehicles (the
//!   category kept); PEDESTRIAN → box-only pedestrian; BICYCLIST (a person riding) →
//!   box-only cyclist; every other category (BICYCLE, MOTORCYCLIST, STROLLER, BOLLARD,
//!   signs, ...) skipped and counted. Track ids are `track_uuid`.
//! - Within the files, timestamps need not be sorted (annotations are grouped by track);
//!   the ego poses must be strictly increasing.

use super::columns::{
    check_type, f64s, finite, i64s, is_float, is_int, is_string, non_null, require, strs,
};
use super::{Class, Import, ImportReport, Observation, check_increasing, scene_from_observations};
use crate::error::{Error, Result};
use crate::geometry::VehicleBox;
use crate::skeleton::Skeleton;
use arrow::array::{Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::ipc::reader::FileReader;
use std::collections::{BTreeSet, HashMap, HashSet};
use std::fs::File;
use std::path::Path;

/// The annotations file of a log.
pub const ANNOTATIONS: &str = "annotations.feather";
/// The ego poses file of a log.
pub const EGO_POSES: &str = "city_SE3_egovehicle.feather";

/// The Argoverse 2 categories that are vehicles (SPEC §2).
pub const VEHICLE_CATEGORIES: [&str; 10] = [
    "REGULAR_VEHICLE",
    "LARGE_VEHICLE",
    "BUS",
    "ARTICULATED_BUS",
    "SCHOOL_BUS",
    "BOX_TRUCK",
    "TRUCK",
    "TRUCK_CAB",
    "VEHICULAR_TRAILER",
    "MOTORCYCLE",
];

/// Reads all record batches of an Arrow IPC (Feather v2) file.
pub fn read_feather(path: &Path) -> Result<Vec<RecordBatch>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let reader = FileReader::try_new(file, None).map_err(|e| Error::Format {
        path: path.to_path_buf(),
        message: format!("not a readable Arrow IPC (Feather v2) file: {e}"),
    })?;
    reader
        .map(|b| {
            b.map_err(|e| Error::Format {
                path: path.to_path_buf(),
                message: e.to_string(),
            })
        })
        .collect()
}

/// A pose: rotation matrix (row-major) and translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl Se3 {
    /// `R·p + t`.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        std::array::from_fn(|i| {
            r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + self.translation[i]
        })
    }

    /// `R·v` (a direction).
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
    }
}

/// The rotation matrix of the quaternion (w, x, y, z), normalised first (`None` for a zero
/// quaternion).
pub fn quat_to_matrix(q: [f64; 4]) -> Option<[[f64; 3]; 3]> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n.is_nan() || n <= 1e-12 {
        return None;
    }
    let [w, x, y, z] = q.map(|v| v / n);
    Some([
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ])
}

const QUAT: [&str; 4] = ["qw", "qx", "qy", "qz"];
const TRANS: [&str; 3] = ["tx_m", "ty_m", "tz_m"];

/// Reads the float columns `names` of `batch` (each required and Float64/32).
fn float_columns(
    path: &Path,
    batch: &RecordBatch,
    names: &[&str],
    what: &str,
) -> Result<Vec<arrow::array::Float64Array>> {
    let schema = batch.schema();
    names
        .iter()
        .map(|n| {
            let i = require(path, &schema, n, what)?;
            check_type(path, &schema, i, is_float, "Float64 (or Float32)")?;
            f64s(path, batch, i)
        })
        .collect()
}

/// A row's pose from its quaternion and translation columns.
fn pose_at(
    path: &Path,
    q: &[arrow::array::Float64Array],
    t: &[arrow::array::Float64Array],
    r: usize,
    record: &dyn Fn() -> String,
) -> Result<Se3> {
    let mut qv = [0.0; 4];
    for k in 0..4 {
        qv[k] = finite(path, &q[k], r, QUAT[k], record)?;
    }
    let mut tv = [0.0; 3];
    for k in 0..3 {
        tv[k] = finite(path, &t[k], r, TRANS[k], record)?;
    }
    let rotation = quat_to_matrix(qv).ok_or_else(|| {
        Error::record(
            path,
            record(),
            "the rotation quaternion (qw, qx, qy, qz) is zero",
        )
    })?;
    Ok(Se3 {
        rotation,
        translation: tv,
    })
}

/// Reads `city_SE3_egovehicle.feather`: timestamp (ns) → ego pose, timestamps strictly
/// increasing.
pub fn read_ego_poses(path: &Path) -> Result<Vec<(i64, Se3)>> {
    let mut out = Vec::new();
    let mut row0 = 0;
    for batch in read_feather(path)? {
        let schema = batch.schema();
        let what = "Argoverse 2 city_SE3_egovehicle";
        let it = require(path, &schema, "timestamp_ns", what)?;
        check_type(path, &schema, it, is_int, "Int64 (nanoseconds)")?;
        let ts = i64s(path, &batch, it)?;
        let q = float_columns(path, &batch, &QUAT, what)?;
        let t = float_columns(path, &batch, &TRANS, what)?;
        for r in 0..batch.num_rows() {
            let row = row0 + r;
            let record = || format!("row {row}");
            let tns = non_null(path, &ts, r, "timestamp_ns", &record, || ts.value(r))?;
            let record = || format!("row {row} (timestamp_ns {tns})");
            out.push((tns, pose_at(path, &q, &t, r, &record)?));
        }
        row0 += batch.num_rows();
    }
    let times: Vec<i64> = out.iter().map(|p| p.0).collect();
    check_increasing(path, &times, "timestamp_ns", |i| format!("row {i}"))?;
    Ok(out)
}

/// Imports the Argoverse 2 log folders `logs` (see the module docs).
pub fn import(logs: &[std::path::PathBuf]) -> Result<Import> {
    let mut report = ImportReport::new("av2");
    let mut scenes = Vec::new();
    for log in logs {
        let ann = log.join(ANNOTATIONS);
        let ego_path = log.join(EGO_POSES);
        for p in [&ann, &ego_path] {
            if !p.is_file() {
                return Err(Error::io(
                    p,
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "missing: an Argoverse 2 log folder has annotations.feather and \
                         city_SE3_egovehicle.feather",
                    ),
                ));
            }
        }
        let ego: HashMap<i64, Se3> = read_ego_poses(&ego_path)?.into_iter().collect();
        report.files += 2;
        let mut labels = LogLabels::new(&ann, &ego_path, &ego);
        for batch in read_feather(&ann)? {
            labels.read_batch(&batch)?;
        }
        report.records += labels.rows;
        for (_, c) in labels.skipped {
            *report.skipped.entry(c).or_default() += 1;
        }
        let id = log
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| log.display().to_string());
        scenes.push(scene_from_observations(
            &ann,
            &id,
            "av2",
            labels.times.into_iter().collect(),
            labels.obs,
        )?);
    }
    for s in &scenes {
        report.count(s);
    }
    Ok(Import {
        scenes,
        report,
        skeleton: Skeleton::Mrt,
    })
}

/// The columns of one batch of an annotations file, checked and cast.
struct AnnotationColumns {
    ts: Int64Array,
    uuid: StringArray,
    cat: StringArray,
    /// `length_m`, `width_m`, `height_m`.
    size: Vec<Float64Array>,
    q: Vec<Float64Array>,
    t: Vec<Float64Array>,
}

/// The labels of one log as its annotations file is read, batch by batch: the boxes of the
/// imported classes in the city frame, every annotated sweep's time, the skipped tracks.
struct LogLabels<'a> {
    ann: &'a Path,
    ego_path: &'a Path,
    /// The ego pose at each sensor timestamp (ns).
    ego: &'a HashMap<i64, Se3>,
    obs: Vec<Observation>,
    /// The time base (µs), and the nanosecond timestamp each microsecond came from.
    times: BTreeSet<i64>,
    ns_of_us: HashMap<i64, i64>,
    /// (track, category) of the tracks not imported.
    skipped: HashSet<(String, String)>,
    /// Rows read so far.
    rows: usize,
}

impl<'a> LogLabels<'a> {
    fn new(ann: &'a Path, ego_path: &'a Path, ego: &'a HashMap<i64, Se3>) -> Self {
        LogLabels {
            ann,
            ego_path,
            ego,
            obs: Vec::new(),
            times: BTreeSet::new(),
            ns_of_us: HashMap::new(),
            skipped: HashSet::new(),
            rows: 0,
        }
    }

    /// Checks the batch's columns and reads its rows.
    fn read_batch(&mut self, batch: &RecordBatch) -> Result<()> {
        let ann = self.ann;
        let schema = batch.schema();
        let what = "Argoverse 2 annotations";
        let it = require(ann, &schema, "timestamp_ns", what)?;
        check_type(ann, &schema, it, is_int, "Int64 (nanoseconds)")?;
        let iu = require(ann, &schema, "track_uuid", what)?;
        check_type(ann, &schema, iu, is_string, "Utf8")?;
        let ic = require(ann, &schema, "category", what)?;
        check_type(ann, &schema, ic, is_string, "Utf8")?;
        let cols = AnnotationColumns {
            ts: i64s(ann, batch, it)?,
            uuid: strs(ann, batch, iu)?,
            cat: strs(ann, batch, ic)?,
            size: float_columns(ann, batch, &["length_m", "width_m", "height_m"], what)?,
            q: float_columns(ann, batch, &QUAT, what)?,
            t: float_columns(ann, batch, &TRANS, what)?,
        };
        for r in 0..batch.num_rows() {
            self.read_row(&cols, r)?;
        }
        self.rows += batch.num_rows();
        Ok(())
    }

    /// Row `r` of the batch: its sweep is a frame (with an ego pose, its microsecond
    /// distinct), and a vehicle, pedestrian or cyclist box is moved to the city frame.
    fn read_row(&mut self, cols: &AnnotationColumns, r: usize) -> Result<()> {
        let ann = self.ann;
        let AnnotationColumns {
            ts,
            uuid,
            cat,
            size,
            q,
            t,
        } = cols;
        let row = self.rows + r;
        let rec0 = || format!("row {row}");
        let tns = non_null(ann, ts, r, "timestamp_ns", &rec0, || ts.value(r))?;
        let id = non_null(ann, uuid, r, "track_uuid", &rec0, || uuid.value(r))?;
        let category = non_null(ann, cat, r, "category", &rec0, || cat.value(r))?;
        let record = format!("row {row} (timestamp_ns {tns}, track_uuid {id:?})");
        let rec = || record.clone();
        // Every annotated sweep is a frame, whatever is labelled in it.
        let us = (tns as f64 / 1000.0).round() as i64;
        if let Some(&other) = self.ns_of_us.get(&us)
            && other != tns
        {
            return Err(Error::record(
                ann,
                rec(),
                format!("timestamp_ns {tns} and {other} round to the same microsecond"),
            ));
        }
        self.ns_of_us.insert(us, tns);
        self.times.insert(us);
        // Every frame needs its ego pose, whatever is labelled in it (a sweep holding
        // only skipped categories was accepted without one).
        let Some(e) = self.ego.get(&tns) else {
            return Err(Error::record(
                ann,
                rec(),
                format!(
                    "no ego pose at timestamp_ns {tns} in {}",
                    self.ego_path.display()
                ),
            ));
        };
        let class = if VEHICLE_CATEGORIES.contains(&category) {
            Class::Vehicle
        } else if category == "PEDESTRIAN" {
            Class::Pedestrian
        } else if category == "BICYCLIST" {
            Class::Cyclist
        } else {
            self.skipped.insert((id.to_string(), category.to_string()));
            return Ok(());
        };
        let pose = pose_at(ann, q, t, r, &rec)?;
        let mut dims = [0.0; 3];
        for (k, n) in ["length_m", "width_m", "height_m"].iter().enumerate() {
            dims[k] = finite(ann, &size[k], r, n, &rec)?;
        }
        let center = e.apply(pose.translation);
        let fwd = e.rotate(pose.rotate([1.0, 0.0, 0.0]));
        self.obs.push(Observation {
            timestamp_us: us,
            id: id.to_string(),
            class,
            category: category.to_string(),
            bbox: VehicleBox {
                center,
                length: dims[0],
                width: dims[1],
                height: dims[2],
                heading: fwd[1].atan2(fwd[0]),
            },
            record,
        });
        Ok(())
    }
}
