//! Waymo Open Dataset v2 perception components (SPEC §2): `lidar_box` (3D boxes in the
//! vehicle frame of each frame) and `vehicle_pose` (`world_from_vehicle`, 4×4 row-major) →
//! one scene per segment in the world frame.
//!
//! - The time base of a segment is its `vehicle_pose` timestamps (10 Hz); they must be
//!   strictly increasing in the file. A box at a timestamp without a pose is an error.
//! - Boxes to the world frame: center' = M[0:3,0:3]·c + M[0:3,3]; heading' = the yaw of
//!   M[0:3,0:3]·(cos h, sin h, 0) (the box's forward axis; pitch and roll of the vehicle
//!   tilt nothing else, as the scene model's boxes are upright). Length, width and height
//!   (`box.size.x|y|z`) are kept.
//! - Type 1 → vehicle (category `vehicle`; it includes motorcycles), 2 → box-only pedestrian,
//!   4 → box-only cyclist, 3 (sign) and anything else skipped and counted. Track ids are
//!   `key.laser_object_id`.
//! - Optional skeletons ([`import`]'s `skeletons`): a scene set in the native format whose
//!   scene ids are segment names and whose pedestrian ids are `laser_object_id`s, at the
//!   segments' frame timestamps (Waymo-3DSkelMo converted to 15 joints in the world frame).
//!   A pedestrian with a skeleton track becomes a [`PedestrianTrack`] (its box track is
//!   dropped); the others stay box-only. Skeleton timestamps must be frames of the segment.
//! - The recording vehicle itself is not added as a box (SPEC §2: an option, off by default;
//!   not implemented).

use super::columns::{check_type, f64s, finite, i64s, is_float, is_int, is_string, require, strs};
use super::{Class, Import, ImportReport, Observation, check_increasing, scene_from_observations};
use crate::error::{Error, Result};
use crate::format::SceneSet;
use crate::geometry::VehicleBox;
use crate::scene::{PedestrianTrack, Scene};
use crate::skeleton::Skeleton;
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::path::{Path, PathBuf};

/// Segment name column (both components).
pub const SEGMENT: &str = "key.segment_context_name";
/// Frame timestamp column, microseconds (both components).
pub const TIMESTAMP: &str = "key.frame_timestamp_micros";
/// Track id column (`lidar_box`).
pub const OBJECT_ID: &str = "key.laser_object_id";
/// Box center columns (`lidar_box`).
pub const CENTER: [&str; 3] = [
    "[LiDARBoxComponent].box.center.x",
    "[LiDARBoxComponent].box.center.y",
    "[LiDARBoxComponent].box.center.z",
];
/// Box size columns: length, width, height (`lidar_box`).
pub const SIZE: [&str; 3] = [
    "[LiDARBoxComponent].box.size.x",
    "[LiDARBoxComponent].box.size.y",
    "[LiDARBoxComponent].box.size.z",
];
/// Box heading column (`lidar_box`).
pub const HEADING: &str = "[LiDARBoxComponent].box.heading";
/// Object type column (`lidar_box`): 1 vehicle, 2 pedestrian, 3 sign, 4 cyclist.
pub const TYPE: &str = "[LiDARBoxComponent].type";
/// The 4×4 row-major `world_from_vehicle` transform (`vehicle_pose`).
pub const TRANSFORM: &str = "[VehiclePoseComponent].world_from_vehicle.transform";

/// The files of one or more segments: a `lidar_box` file and the `vehicle_pose` file of the
/// same segments (no `lidar_box`: scenes with a time base only).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SegmentFiles {
    pub lidar_box: Option<PathBuf>,
    pub vehicle_pose: PathBuf,
}

/// The segment files under a v2 dataset folder (`ROOT/vehicle_pose/*.parquet`, each with
/// `ROOT/lidar_box/<same name>` when present).
pub fn find_segments(root: &Path) -> Result<Vec<SegmentFiles>> {
    let poses = super::files_in(&root.join("vehicle_pose"), ".parquet")?;
    Ok(poses
        .into_iter()
        .map(|p| {
            let lb = root.join("lidar_box").join(p.file_name().expect("a file"));
            SegmentFiles {
                lidar_box: lb.is_file().then_some(lb),
                vehicle_pose: p,
            }
        })
        .collect())
}

/// A 4×4 row-major transform.
pub type Transform = [f64; 16];

/// The ego poses of one segment: strictly increasing timestamps and `world_from_vehicle`.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentPoses {
    pub segment: String,
    pub timestamps_us: Vec<i64>,
    pub world_from_vehicle: Vec<Transform>,
}

fn parquet_batches(path: &Path) -> Result<Vec<RecordBatch>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let not_parquet = |e: parquet::errors::ParquetError| Error::Format {
        path: path.to_path_buf(),
        message: format!("not a readable Parquet file: {e}"),
    };
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(file.try_clone().map_err(|e| Error::io(path, e))?)
            .map_err(not_parquet)?;
    crate::format::read::check_column_chunks(path, &file, builder.metadata())?;
    let reader = builder.with_batch_size(8192).build().map_err(not_parquet)?;
    reader
        .map(|b| {
            b.map_err(|e| Error::Format {
                path: path.to_path_buf(),
                message: e.to_string(),
            })
        })
        .collect()
}

fn is_transform(t: &DataType) -> bool {
    match t {
        DataType::FixedSizeList(item, 16) => is_float(item.data_type()),
        DataType::List(item) | DataType::LargeList(item) => is_float(item.data_type()),
        _ => false,
    }
}

/// Reads a `vehicle_pose` file: the poses of each segment in it, in file order of first
/// appearance. Errors: missing or mistyped columns, null or non-finite values, a transform
/// that is not 16 values, timestamps of a segment not strictly increasing.
pub fn read_vehicle_poses(path: &Path) -> Result<Vec<SegmentPoses>> {
    let batches = parquet_batches(path)?;
    let mut out: Vec<SegmentPoses> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut row0 = 0usize;
    let mut rows: Vec<Vec<usize>> = Vec::new();
    for batch in &batches {
        let schema = batch.schema();
        let what = "Waymo v2 vehicle_pose";
        let is = require(path, &schema, SEGMENT, what)?;
        let it = require(path, &schema, TIMESTAMP, what)?;
        let im = require(path, &schema, TRANSFORM, what)?;
        check_type(path, &schema, is, is_string, "Utf8")?;
        check_type(path, &schema, it, is_int, "Int64 (microseconds)")?;
        check_type(
            path,
            &schema,
            im,
            is_transform,
            "a list of 16 Float64 (or Float32)",
        )?;
        let seg = strs(path, batch, is)?;
        let ts = i64s(path, batch, it)?;
        let m = batch.column(im);
        let (values, spans): (_, Vec<Option<(usize, usize)>>) = match m.data_type() {
            DataType::FixedSizeList(_, n) => {
                let l = m.as_fixed_size_list();
                let spans = (0..l.len())
                    .map(|r| (!l.is_null(r)).then(|| (l.value_offset_at(r), *n as usize)))
                    .collect();
                (l.values().clone(), spans)
            }
            DataType::List(_) => {
                let l = m.as_list::<i32>();
                let o = l.value_offsets();
                let spans = (0..l.len())
                    .map(|r| (!l.is_null(r)).then(|| (o[r] as usize, (o[r + 1] - o[r]) as usize)))
                    .collect();
                (l.values().clone(), spans)
            }
            _ => {
                let l = m.as_list::<i64>();
                let o = l.value_offsets();
                let spans = (0..l.len())
                    .map(|r| (!l.is_null(r)).then(|| (o[r] as usize, (o[r + 1] - o[r]) as usize)))
                    .collect();
                (l.values().clone(), spans)
            }
        };
        let values =
            arrow::compute::cast(&values, &DataType::Float64).map_err(|e| Error::Format {
                path: path.to_path_buf(),
                message: format!("column `{TRANSFORM}`: {e}"),
            })?;
        let values = values.as_primitive::<arrow::datatypes::Float64Type>();
        for (r, span) in spans.iter().enumerate() {
            let row = row0 + r;
            let record = || format!("row {row}");
            let s = super::columns::non_null(path, &seg, r, SEGMENT, &record, || seg.value(r))?;
            let t = super::columns::non_null(path, &ts, r, TIMESTAMP, &record, || ts.value(r))?;
            let record = || format!("row {row} (segment {s:?}, timestamp {t} µs)");
            let Some((start, len)) = *span else {
                return Err(Error::record(
                    path,
                    record(),
                    format!("`{TRANSFORM}` is null"),
                ));
            };
            if len != 16 {
                return Err(Error::record(
                    path,
                    record(),
                    format!("`{TRANSFORM}` has {len} values, expected 16 (4×4 row-major)"),
                ));
            }
            let mut mat = [0.0; 16];
            for (k, v) in mat.iter_mut().enumerate() {
                *v = finite(
                    path,
                    values,
                    start + k,
                    &format!("{TRANSFORM}[{k}]"),
                    &record,
                )?;
            }
            let k = *index.entry(s.to_string()).or_insert_with(|| {
                out.push(SegmentPoses {
                    segment: s.to_string(),
                    timestamps_us: vec![],
                    world_from_vehicle: vec![],
                });
                rows.push(vec![]);
                out.len() - 1
            });
            out[k].timestamps_us.push(t);
            out[k].world_from_vehicle.push(mat);
            rows[k].push(row);
        }
        row0 += batch.num_rows();
    }
    for (p, rows) in out.iter().zip(&rows) {
        check_increasing(path, &p.timestamps_us, TIMESTAMP, |i| {
            format!("row {} (segment {:?})", rows[i], p.segment)
        })?;
    }
    Ok(out)
}

/// A box in the vehicle frame put into the world frame by `m` (see the module docs).
pub fn box_to_world(m: &Transform, b: &VehicleBox) -> VehicleBox {
    let c = b.center;
    let center = [
        m[0] * c[0] + m[1] * c[1] + m[2] * c[2] + m[3],
        m[4] * c[0] + m[5] * c[1] + m[6] * c[2] + m[7],
        m[8] * c[0] + m[9] * c[1] + m[10] * c[2] + m[11],
    ];
    let (s, co) = b.heading.sin_cos();
    let fx = m[0] * co + m[1] * s;
    let fy = m[4] * co + m[5] * s;
    VehicleBox {
        center,
        heading: fy.atan2(fx),
        ..*b
    }
}

/// Reads a `lidar_box` file: per segment, the boxes (in the vehicle frame) with their
/// timestamps, ids and classes; skipped classes are counted in `report`.
fn read_lidar_boxes(
    path: &Path,
    report: &mut ImportReport,
) -> Result<BTreeMap<String, Vec<Observation>>> {
    let batches = parquet_batches(path)?;
    let mut out: BTreeMap<String, Vec<Observation>> = BTreeMap::new();
    // (segment, track, class) of the tracks not imported.
    let mut skipped: HashSet<(String, String, String)> = HashSet::new();
    let mut row0 = 0usize;
    for batch in &batches {
        let schema = batch.schema();
        let what = "Waymo v2 lidar_box";
        let is = require(path, &schema, SEGMENT, what)?;
        let it = require(path, &schema, TIMESTAMP, what)?;
        let io = require(path, &schema, OBJECT_ID, what)?;
        let ity = require(path, &schema, TYPE, what)?;
        check_type(path, &schema, is, is_string, "Utf8")?;
        check_type(path, &schema, it, is_int, "Int64 (microseconds)")?;
        check_type(path, &schema, io, is_string, "Utf8")?;
        check_type(path, &schema, ity, is_int, "Int8 (an integer)")?;
        let mut vals = Vec::with_capacity(7);
        for name in CENTER.iter().chain(&SIZE).chain(std::iter::once(&HEADING)) {
            let i = require(path, &schema, name, what)?;
            check_type(path, &schema, i, is_float, "Float64 (or Float32)")?;
            vals.push((*name, f64s(path, batch, i)?));
        }
        let seg = strs(path, batch, is)?;
        let ts = i64s(path, batch, it)?;
        let oid = strs(path, batch, io)?;
        let ty = i64s(path, batch, ity)?;
        for r in 0..batch.num_rows() {
            let row = row0 + r;
            let rec0 = || format!("row {row}");
            use super::columns::non_null;
            let s = non_null(path, &seg, r, SEGMENT, &rec0, || seg.value(r))?;
            let t = non_null(path, &ts, r, TIMESTAMP, &rec0, || ts.value(r))?;
            let id = non_null(path, &oid, r, OBJECT_ID, &rec0, || oid.value(r))?;
            let record =
                format!("row {row} (segment {s:?}, timestamp {t} µs, laser_object_id {id:?})");
            let rec = || record.clone();
            let kind = non_null(path, &ty, r, TYPE, &rec, || ty.value(r))?;
            let class = match kind {
                1 => Class::Vehicle,
                2 => Class::Pedestrian,
                4 => Class::Cyclist,
                other => {
                    let name = match other {
                        3 => "sign".to_string(),
                        0 => "unknown".to_string(),
                        _ => format!("type {other}"),
                    };
                    skipped.insert((s.to_string(), id.to_string(), name));
                    continue;
                }
            };
            let mut v = [0.0; 7];
            for (k, (name, a)) in vals.iter().enumerate() {
                v[k] = finite(path, a, r, name, &rec)?;
            }
            out.entry(s.to_string()).or_default().push(Observation {
                timestamp_us: t,
                id: id.to_string(),
                class,
                category: "vehicle".into(),
                bbox: VehicleBox {
                    center: [v[0], v[1], v[2]],
                    length: v[3],
                    width: v[4],
                    height: v[5],
                    heading: v[6],
                },
                record,
            });
        }
        row0 += batch.num_rows();
    }
    report.records += row0;
    for (_, _, class) in skipped {
        *report.skipped.entry(class).or_default() += 1;
    }
    Ok(out)
}

/// Imports segments: boxes into the world frame, one scene per segment (see the module
/// docs), with optional skeletons from a native scene set joined by track id.
pub fn import(segments: &[SegmentFiles], skeletons: Option<&Path>) -> Result<Import> {
    let mut report = ImportReport::new("waymo-v2");
    let mut scenes = Vec::new();
    for seg in segments {
        let poses = read_vehicle_poses(&seg.vehicle_pose)?;
        report.files += 1;
        report.records += poses.iter().map(|p| p.timestamps_us.len()).sum::<usize>();
        let mut boxes = match &seg.lidar_box {
            Some(lb) => {
                report.files += 1;
                read_lidar_boxes(lb, &mut report)?
            }
            None => {
                report.notes.push(format!(
                    "{}: no lidar_box file; scenes with a time base only",
                    seg.vehicle_pose.display()
                ));
                BTreeMap::new()
            }
        };
        let lb_path = seg.lidar_box.clone().unwrap_or_default();
        for p in poses {
            let frame_of: HashMap<i64, usize> = p
                .timestamps_us
                .iter()
                .enumerate()
                .map(|(f, &t)| (t, f))
                .collect();
            let mut obs = boxes.remove(&p.segment).unwrap_or_default();
            for o in &mut obs {
                let Some(&f) = frame_of.get(&o.timestamp_us) else {
                    return Err(Error::record(
                        &lb_path,
                        &o.record,
                        format!(
                            "no vehicle pose at timestamp {} µs in {} (a box needs the pose of \
                             its frame)",
                            o.timestamp_us,
                            seg.vehicle_pose.display()
                        ),
                    ));
                };
                super::check_box(&lb_path, &o.record, &o.bbox)?;
                o.bbox = box_to_world(&p.world_from_vehicle[f], &o.bbox);
            }
            scenes.push(scene_from_observations(
                &lb_path,
                &p.segment,
                "waymo-v2",
                p.timestamps_us,
                obs,
            )?);
        }
        if let Some((s, obs)) = boxes.into_iter().next() {
            return Err(Error::record(
                &lb_path,
                &obs[0].record,
                format!(
                    "segment {s:?} has boxes but no pose in {}",
                    seg.vehicle_pose.display()
                ),
            ));
        }
    }
    // The poses are the joined set's, so its skeleton is the import's.
    let skeleton = match skeletons {
        Some(dir) => join_skeletons(dir, &mut scenes, &mut report)?,
        None => Skeleton::Mrt,
    };
    for s in &scenes {
        report.count(s);
    }
    Ok(Import {
        scenes,
        report,
        skeleton,
    })
}

/// Puts the skeleton tracks of the native set at `dir` into the scenes of the same id (see
/// the module docs); returns the set's skeleton.
fn join_skeletons(dir: &Path, scenes: &mut [Scene], report: &mut ImportReport) -> Result<Skeleton> {
    let set = SceneSet::open(dir)?;
    let mut by_id: HashMap<String, usize> = HashMap::new();
    for (k, s) in scenes.iter().enumerate() {
        by_id.insert(s.id.clone(), k);
    }
    let mut unmatched = 0;
    for i in 0..set.len() {
        let sk = set.read_scene(i)?;
        let Some(&k) = by_id.get(&sk.id) else {
            unmatched += 1;
            continue;
        };
        let scene = &mut scenes[k];
        let frame_of: HashMap<i64, usize> = scene
            .timestamps_us
            .iter()
            .enumerate()
            .map(|(f, &t)| (t, f))
            .collect();
        for track in sk.pedestrians {
            let mut poses = vec![None; scene.num_frames()];
            for (f, pose) in track.poses.iter().enumerate() {
                if let Some(pose) = pose {
                    let t = sk.timestamps_us[f];
                    let Some(&g) = frame_of.get(&t) else {
                        return Err(Error::record(
                            dir,
                            format!(
                                "scene {:?}, pedestrian {:?}, timestamp {t} µs",
                                sk.id, track.id
                            ),
                            "the skeleton's timestamp is not a frame of the segment (skeletons \
                             must be at the segment's frame timestamps)",
                        ));
                    };
                    poses[g] = Some(*pose);
                }
            }
            let record = format!("scene {:?}, pedestrian {:?}", sk.id, track.id);
            add_skeleton_track(
                scene,
                PedestrianTrack {
                    id: track.id,
                    poses,
                },
                dir,
                &record,
                report,
            )?;
        }
    }
    if unmatched > 0 {
        report.notes.push(format!(
            "{unmatched} skeleton scene(s) in {} match no imported segment",
            dir.display()
        ));
    }
    Ok(set.skeleton())
}

/// Puts `track` (on `scene`'s time base) into `scene` as a pedestrian with a skeleton: the
/// box-only track of the same id is dropped (a note when there is none), and an id that is a
/// vehicle track of the scene is an error naming `path` and `record`.
pub(crate) fn add_skeleton_track(
    scene: &mut Scene,
    track: PedestrianTrack,
    path: &Path,
    record: &str,
    report: &mut ImportReport,
) -> Result<()> {
    let before = scene.box_tracks.len();
    scene.box_tracks.retain(|b| b.id != track.id);
    if scene.box_tracks.len() == before {
        report.notes.push(format!(
            "scene {:?}: skeleton track {:?} has no lidar box track",
            scene.id, track.id
        ));
    }
    if scene.vehicles.iter().any(|v| v.id == track.id) {
        return Err(Error::record(
            path,
            record,
            "this id is a vehicle track of the segment",
        ));
    }
    scene.pedestrians.push(track);
    Ok(())
}
