//! Importers of real data into the scene model (SPEC §2): Waymo Open Dataset v2 perception
//! Parquet ([`waymo_v2`]), Waymo Open Motion `Scenario` TFRecords ([`womd`]), Argoverse 2
//! sensor logs ([`av2`]), MRT/TBIFormer `.npy` arrays ([`mrt`]), BVH motion capture
//! ([`bvh`]), the SMPL 24-joint layout ([`smpl`]), and Waymo-3DSkelMo's SMPL motion files
//! joined with their Waymo v2 segments ([`skelmo`]).
//!
//! Every importer reads all of its input and checks it before anything is written: a bad
//! value gives an [`Error`] naming the file, the record and the problem, and
//! [`write_import`] then writes the scenes through the staged writer of the native format,
//! so an output folder appears whole or not at all.
//!
//! # Classes
//!
//! Vehicles (SPEC §2: Waymo type 1, `TYPE_VEHICLE`, the Argoverse 2 motorised-vehicle
//! categories) become [`VehicleTrack`]s with the source's class as category. Pedestrians
//! and cyclists of driving logs have boxes but no skeleton: they become [`BoxTrack`]s with
//! category [`BOX_PEDESTRIAN`] or [`BOX_CYCLIST`] (kept so that counts and the cyclists'
//! positions survive; `vehpose lift` gives the pedestrians a body). Everything else (signs,
//! `TYPE_OTHER`, bollards, strollers, ...) is skipped and counted in the [`ImportReport`].

pub mod av2;
pub mod bvh;
mod columns;
pub mod mrt;
pub mod skelmo;
pub mod smpl;
pub mod waymo_v2;
pub mod womd;

use crate::error::{Error, Result};
use crate::format::{Manifest, WriteOptions, write_scenes};
use crate::geometry::VehicleBox;
use crate::scene::{BOX_CYCLIST, BOX_PEDESTRIAN, BoxTrack, Scene, VehicleTrack};
use crate::skeleton::Skeleton;
use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

/// What an import read: the scenes and a report of what was kept and skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct Import {
    pub scenes: Vec<Scene>,
    pub report: ImportReport,
    /// The joint layout of the scenes' poses (written into the set's manifest).
    pub skeleton: Skeleton,
}

/// Counts of an import, printed by `vehpose import`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImportReport {
    /// The source (`waymo-v2`, `waymo-3dskelmo`, `womd`, `av2`, `mrt`, `bvh`).
    pub source: String,
    /// Input files read.
    pub files: usize,
    /// Records read (TFRecord records, Parquet/Feather rows, array entries, BVH frames).
    pub records: usize,
    /// Vehicle tracks kept.
    pub vehicles: usize,
    /// Pedestrian tracks with a skeleton.
    pub pedestrians: usize,
    /// Box-only pedestrian tracks (no skeleton).
    pub box_pedestrians: usize,
    /// Box-only cyclist tracks.
    pub cyclists: usize,
    /// Tracks not imported, by the source's class name.
    pub skipped: BTreeMap<String, usize>,
    /// Anything else worth telling (one line each).
    pub notes: Vec<String>,
}

impl fmt::Display for ImportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: {} file(s), {} record(s)",
            self.source, self.files, self.records
        )?;
        writeln!(
            f,
            "  kept: {} vehicle, {} pedestrian (skeleton), {} pedestrian (box only), {} cyclist \
             (box only) tracks",
            self.vehicles, self.pedestrians, self.box_pedestrians, self.cyclists
        )?;
        if !self.skipped.is_empty() {
            let s: Vec<String> = self
                .skipped
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect();
            writeln!(
                f,
                "  skipped tracks (not vehicles, pedestrians or cyclists): {}",
                s.join(", ")
            )?;
        }
        for n in &self.notes {
            writeln!(f, "  note: {n}")?;
        }
        Ok(())
    }
}

impl ImportReport {
    pub(crate) fn new(source: &str) -> Self {
        ImportReport {
            source: source.to_string(),
            ..Default::default()
        }
    }

    /// Adds the track counts of `scene`.
    pub(crate) fn count(&mut self, scene: &Scene) {
        self.vehicles += scene.vehicles.len();
        self.pedestrians += scene.pedestrians.len();
        for b in &scene.box_tracks {
            match b.category.as_deref() {
                Some(BOX_PEDESTRIAN) => self.box_pedestrians += 1,
                Some(BOX_CYCLIST) => self.cyclists += 1,
                _ => {}
            }
        }
    }
}

/// Writes the imported scenes as a scene set at `out` (staged, then renamed: nothing is
/// left at `out` on error). Scenes are sorted by id so the output does not depend on the
/// order of the inputs.
pub fn write_import(out: &Path, import: &Import, overwrite: bool) -> Result<Manifest> {
    // An input that holds nothing (a zero-length TFRecord, an empty table, a zero-frame
    // array) is an error, not an empty scene set.
    let r = &import.report;
    if import.scenes.iter().all(|s| s.timestamps_us.is_empty()) {
        return Err(Error::Invalid(format!(
            "the {} input ({} file(s), {} record(s)) holds no frames: nothing to import",
            r.source, r.files, r.records
        )));
    }
    let mut scenes: Vec<&Scene> = import.scenes.iter().collect();
    scenes.sort_by(|a, b| a.id.cmp(&b.id));
    if let Some(w) = scenes.windows(2).find(|w| w[0].id == w[1].id) {
        return Err(Error::Scene {
            scene: w[0].id.clone(),
            message: "two inputs give a scene with this id".into(),
        });
    }
    let scenes: Vec<Scene> = scenes.into_iter().cloned().collect();
    write_scenes(
        out,
        &scenes,
        WriteOptions {
            overwrite,
            skeleton: import.skeleton,
            ..Default::default()
        },
    )
}

/// What a box of a driving log is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Class {
    Vehicle,
    Pedestrian,
    Cyclist,
}

/// One labelled box of a driving log, already in the world frame.
#[derive(Debug, Clone)]
pub(crate) struct Observation {
    pub timestamp_us: i64,
    pub id: String,
    pub class: Class,
    /// The source's class name (vehicle category).
    pub category: String,
    pub bbox: VehicleBox,
    /// How to name the record in an error.
    pub record: String,
}

/// Builds a scene from labelled boxes on the time base `timestamps_us` (strictly
/// increasing): one track per id, tracks in order of first appearance. Errors name `path`
/// and the record: a timestamp not on the time base, an id seen twice at one timestamp,
/// an id whose class changes, a NaN or negative size.
pub(crate) fn scene_from_observations(
    path: &Path,
    id: &str,
    source: &str,
    timestamps_us: Vec<i64>,
    observations: Vec<Observation>,
) -> Result<Scene> {
    let frame_of: HashMap<i64, usize> = timestamps_us
        .iter()
        .enumerate()
        .map(|(f, &t)| (t, f))
        .collect();
    let n = timestamps_us.len();
    let mut vehicles: Vec<VehicleTrack> = Vec::new();
    let mut boxes: Vec<BoxTrack> = Vec::new();
    // id -> (class, index in its list)
    let mut index: HashMap<String, (Class, usize)> = HashMap::new();
    for o in observations {
        check_box(path, &o.record, &o.bbox)?;
        let Some(&f) = frame_of.get(&o.timestamp_us) else {
            return Err(Error::record(
                path,
                &o.record,
                format!(
                    "timestamp {} µs is not a frame of scene {id:?} (no pose of the recording \
                     vehicle at that time)",
                    o.timestamp_us
                ),
            ));
        };
        let (class, k) = match index.get(&o.id) {
            Some(&v) => v,
            None => {
                let k = match o.class {
                    Class::Vehicle => {
                        vehicles.push(VehicleTrack {
                            id: o.id.clone(),
                            category: Some(o.category.clone()),
                            boxes: vec![None; n],
                        });
                        vehicles.len() - 1
                    }
                    Class::Pedestrian | Class::Cyclist => {
                        boxes.push(BoxTrack {
                            id: o.id.clone(),
                            category: Some(
                                if o.class == Class::Pedestrian {
                                    BOX_PEDESTRIAN
                                } else {
                                    BOX_CYCLIST
                                }
                                .to_string(),
                            ),
                            boxes: vec![None; n],
                        });
                        boxes.len() - 1
                    }
                };
                index.insert(o.id.clone(), (o.class, k));
                (o.class, k)
            }
        };
        if class != o.class {
            return Err(Error::record(
                path,
                &o.record,
                format!(
                    "track {:?} is a {:?} here but a {class:?} in earlier records",
                    o.id, o.class
                ),
            ));
        }
        let slot = match class {
            Class::Vehicle => &mut vehicles[k].boxes[f],
            _ => &mut boxes[k].boxes[f],
        };
        if slot.is_some() {
            return Err(Error::record(
                path,
                &o.record,
                format!(
                    "track {:?} has a second box at timestamp {} µs",
                    o.id, o.timestamp_us
                ),
            ));
        }
        *slot = Some(o.bbox);
    }
    let scene = Scene {
        id: id.to_string(),
        source: source.to_string(),
        split: None,
        timestamps_us,
        pedestrians: vec![],
        vehicles,
        box_tracks: boxes,
        interactions: Default::default(),
    };
    scene
        .validate()
        .map_err(|d| Error::record(path, format!("scene {id:?}"), d.to_string()))?;
    Ok(scene)
}

/// Checks a box's values (finite, non-negative sizes).
pub(crate) fn check_box(path: &Path, record: &str, b: &VehicleBox) -> Result<()> {
    let named = [
        ("center x", b.center[0]),
        ("center y", b.center[1]),
        ("center z", b.center[2]),
        ("length", b.length),
        ("width", b.width),
        ("height", b.height),
        ("heading", b.heading),
    ];
    for (name, v) in named {
        if !v.is_finite() {
            return Err(Error::record(
                path,
                record,
                format!(
                    "box {name} is {}",
                    if v.is_nan() { "NaN" } else { "infinite" }
                ),
            ));
        }
    }
    for (name, v) in &named[3..6] {
        if *v < 0.0 {
            return Err(Error::record(
                path,
                record,
                format!("box {name} is negative ({v})"),
            ));
        }
    }
    Ok(())
}

/// Checks that `times` (of records named by `record(i)`) strictly increase.
pub(crate) fn check_increasing(
    path: &Path,
    times: &[i64],
    what: &str,
    record: impl Fn(usize) -> String,
) -> Result<()> {
    if let Some(i) = (1..times.len()).find(|&i| times[i] <= times[i - 1]) {
        return Err(Error::record(
            path,
            record(i),
            format!(
                "{what} {} does not follow the previous record's {}{}: timestamps must be \
                 strictly increasing",
                times[i],
                times[i - 1],
                if times[i] == times[i - 1] {
                    " (a duplicate)"
                } else {
                    ""
                }
            ),
        ));
    }
    Ok(())
}

/// A y-up point (x right, y up, z towards the viewer: BVH, MRT, SMPL) in the z-up world
/// frame: a rotation by +90° about x, (x, y, z) → (x, −z, y), right-handed kept.
pub fn y_up_to_z_up(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[2], p[1]]
}

/// The files of `input`: itself if it is a file, else the files in it whose name contains
/// `pattern` (`.bvh`; `.tfrecord` also matches Waymo's `training.tfrecord-00000-of-01000`),
/// sorted by name (an error if there are none).
pub fn files_in(input: &Path, pattern: &str) -> Result<Vec<PathBuf>> {
    if input.is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    let rd = std::fs::read_dir(input).map_err(|e| Error::io(input, e))?;
    let mut out: Vec<PathBuf> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.contains(pattern) && !n.starts_with('.'))
        })
        .collect();
    out.sort();
    if out.is_empty() {
        return Err(Error::io(
            input,
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("no file named *{pattern}* in this folder"),
            ),
        ));
    }
    Ok(out)
}

/// The file stem of `path` as text, for scene and agent ids.
pub(crate) fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_up_is_rotated_right_handed() {
        assert_eq!(y_up_to_z_up([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(y_up_to_z_up([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0]);
        // x × y = z is kept: the images of x and y cross to the image of z.
        let (x, y, z) = (
            y_up_to_z_up([1.0, 0.0, 0.0]),
            y_up_to_z_up([0.0, 1.0, 0.0]),
            y_up_to_z_up([0.0, 0.0, 1.0]),
        );
        let cross = [
            x[1] * y[2] - x[2] * y[1],
            x[2] * y[0] - x[0] * y[2],
            x[0] * y[1] - x[1] * y[0],
        ];
        assert_eq!(cross, z);
    }
}
