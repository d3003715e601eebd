//! The real evaluation set in one call ([`build_real_set`], `vehpose real-set`): every driving
//! log found under a folder of real data, its box-only pedestrians given motion-capture
//! bodies, resampled to 10 Hz, written as one scene set and segmented with every sample in
//! the test split — what `vehpose import womd|av2|waymo-v2`, `vehpose lift`,
//! `vehpose resample --fps 10` and `vehpose segment --protocol native10hz --stride 5
//! --split 0,0` do by hand, with the same library calls and options.
//!
//! # What is read
//!
//! The folder is searched (hidden entries skipped, at most [`MAX_DEPTH`] folders deep) for
//! the layout of `../shared/data/real` (see its README); any sub-folder of it, or a folder
//! holding such files in other places, works too:
//!
//! - *Waymo Open Motion*: every file whose name contains `.tfrecord` (`waymo/motion/`),
//!   one scene per `Scenario` ([`womd::import`]).
//! - *Argoverse 2*: every folder holding `annotations.feather` (`argoverse2/<log>/`), one
//!   scene per log ([`av2::import`]; `city_SE3_egovehicle.feather` must be beside it).
//! - *Waymo v2 perception*: every folder holding `vehicle_pose/` (`waymo/v2/`), its segments
//!   by [`waymo_v2::find_segments`]. A segment without its `lidar_box` file has an ego
//!   trajectory but no boxes, so no pedestrian to lift: it is left out and listed in
//!   [`RealSetReport::skipped`].
//! - *Motion capture* for the lift: every `.bvh` file (`cmu-mocap/`), except those in a
//!   [`TWO_PERSON_DIR`] folder (unless [`RealSetOptions::include_two_person`]): those are
//!   two people walking together holding hands (CMU subjects 22 and 23). Their gait is
//!   shaped by the partner — one arm held out sideways, steps matched to the other's — so
//!   their cycles would give lifted pedestrians, who walk alone, a held-out arm and a
//!   partner's cadence; the single-person files are the walking the lift assumes.
//!
//! No driving log, or no BVH file, is an error naming the folder and what is missing.
//!
//! # What is written
//!
//! ```text
//! OUT/real_set.json   the report (RealSetReport): inputs, logs, counts, samples per condition
//! OUT/scenes/         the lifted, 10 Hz scene set (sources `womd+lift`, `av2+lift`, ...)
//! OUT/samples/        its segmentation (segmentation.json, windows/, np*_k*/), all test
//! ```
//!
//! `OUT` is staged beside the target and renamed into place when complete, so it appears
//! whole or not at all; with `overwrite` only an earlier real set (marked by
//! `real_set.json`, holding nothing else than the above) is replaced. The same inputs give
//! byte-identical scene and sample files.

use crate::error::{Error, Result};
use crate::format::{SceneSet, WriteOptions, write_scenes};
use crate::import::bvh::{BvhOptions, CMU_UNIT_M};
use crate::import::waymo_v2::SegmentFiles;
use crate::import::{Import, ImportReport, av2, waymo_v2, womd};
use crate::lift::{LiftReport, MotionLibrary, lift_scene};
use crate::protocol::{Protocol, SegmentConfig};
use crate::resample::{MAX_GAP_S, ResampleOptions, resample_scene};
use crate::samples::{Condition, SampleSet};
use crate::scene::{BOX_CYCLIST, Scene, Split};
use crate::segment::{SegmentSetOptions, segment_set};
use crate::staging::{OutputKind, StagedDir};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};

/// The report file at the top of a real set (also its marker).
pub const REPORT_FILE: &str = "real_set.json";
/// The scene set inside a real set.
pub const SCENES_DIR: &str = "scenes";
/// The sample sets inside a real set.
pub const SAMPLES_DIR: &str = "samples";
/// Where `vehpose real-set` looks when `--real` is not given (relative to the current
/// folder: the shared sample data beside a checkout).
pub const DEFAULT_REAL_DIR: &str = "../shared/data/real";
/// The folder of two-person captures that is left out of the motion library by default.
pub const TWO_PERSON_DIR: &str = "two-person";
/// How many folders deep the search goes below the real data folder.
pub const MAX_DEPTH: usize = 16;

/// A real set's folder: its report, scene set and samples.
pub const REAL_SET: OutputKind = OutputKind {
    name: "real evaluation set",
    marker: REPORT_FILE,
    entries: &[REPORT_FILE, SCENES_DIR, SAMPLES_DIR],
};

/// Options of [`build_real_set`].
#[derive(Debug, Clone, PartialEq)]
pub struct RealSetOptions {
    /// The folder of real data (default layout: that of `../shared/data/real`).
    pub real_dir: PathBuf,
    /// The frame rate the lifted scenes are resampled to, Hz (10).
    pub fps: f64,
    /// The segmentation: the native 10 Hz protocol (20 → 10 frames) with stride 5.
    pub segment: SegmentConfig,
    /// Seed of the split by scene (irrelevant with the default fractions).
    pub split_seed: u64,
    /// Fractions of scenes in train and validation: [0, 0], every sample is test.
    pub split_fractions: [f64; 2],
    /// Metres per BVH unit (CMU: [`CMU_UNIT_M`]).
    pub unit_scale: f64,
    /// Also take the BVH files of [`TWO_PERSON_DIR`] folders into the motion library (see
    /// the module docs for why they are left out by default).
    pub include_two_person: bool,
    /// Replace an earlier real set at the output folder.
    pub overwrite: bool,
}

impl RealSetOptions {
    /// The defaults for the real data folder `real_dir`.
    pub fn new(real_dir: impl Into<PathBuf>) -> Self {
        let mut segment = SegmentConfig::new(Protocol::native10hz());
        segment.stride = 5;
        RealSetOptions {
            real_dir: real_dir.into(),
            fps: 10.0,
            segment,
            split_seed: SegmentSetOptions::default().split_seed,
            split_fractions: [0.0, 0.0],
            unit_scale: CMU_UNIT_M,
            include_two_person: false,
            overwrite: false,
        }
    }
}

/// Samples of one condition (N_p, K) per split, at the segmentation's vehicle threshold.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConditionCount {
    pub np: usize,
    pub k: usize,
    pub train: usize,
    pub validation: usize,
    pub test: usize,
}

impl ConditionCount {
    fn add(&mut self, split: Split, n: usize) {
        match split {
            Split::Train => self.train += n,
            Split::Validation => self.validation += n,
            Split::Test => self.test += n,
        }
    }
}

/// One driving log (scene) of the set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogReport {
    /// `womd`, `av2` or `waymo-v2`.
    pub source: String,
    /// The scene id: the log folder's name (Argoverse 2), the scenario id (Waymo Open
    /// Motion), the segment name (Waymo v2).
    pub name: String,
    /// The file or folder it was read from, relative to the real data folder.
    pub input: String,
    /// The split its samples are in.
    pub split: Split,
    /// Frames after resampling.
    pub frames: usize,
    /// Vehicle and box-only cyclist tracks (after resampling).
    pub vehicles: usize,
    pub cyclists: usize,
    /// Box-only pedestrians given a body by the lift.
    pub pedestrians_lifted: usize,
    /// Lifted pedestrians left without a frame by the resampling (too short to reach a
    /// frame of the 10 Hz grid), so not in the scene set.
    pub pedestrians_dropped: usize,
    /// Pedestrians in at least one N_p = 1 sample (present for a whole window).
    pub pedestrians_in_samples: usize,
    /// Samples per condition.
    pub samples: Vec<ConditionCount>,
}

/// One source (importer) of the set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceReport {
    /// `womd`, `av2` or `waymo-v2`.
    pub source: String,
    /// The files or log folders read, relative to the real data folder.
    pub inputs: Vec<String>,
    /// Files and records the importer read.
    pub files: usize,
    pub records: usize,
    /// Scenes (logs) it gave.
    pub scenes: usize,
    /// Tracks imported: vehicles, box-only pedestrians, box-only cyclists.
    pub vehicles: usize,
    pub box_pedestrians: usize,
    pub cyclists: usize,
    /// Tracks not imported, by the source's class.
    pub skipped_tracks: BTreeMap<String, usize>,
    /// The lift: pedestrians given a body and their walking and standing frames.
    pub pedestrians_lifted: usize,
    pub walking_frames: usize,
    pub standing_frames: usize,
    /// Of the lifted pedestrians: dropped by the resampling, in at least one sample.
    pub pedestrians_dropped: usize,
    pub pedestrians_in_samples: usize,
    /// Samples per condition.
    pub samples: Vec<ConditionCount>,
    /// The importer's notes.
    pub notes: Vec<String>,
}

/// An input found but not used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedInput {
    pub source: String,
    /// Relative to the real data folder.
    pub input: String,
    pub reason: String,
}

/// The motion library of the lift.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionReport {
    /// The BVH files used, relative to the real data folder.
    pub files: Vec<String>,
    /// Gait cycles (and their speeds, m/s) and standing clips cut from them.
    pub cycles: usize,
    pub cycle_speeds_m_s: Vec<f64>,
    pub standing_clips: usize,
    /// The library's median head-top height, m.
    pub body_height_m: f64,
}

/// What [`build_real_set`] read and wrote (also `OUT/real_set.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealSetReport {
    /// Always `vehpose-real-set`.
    pub format: String,
    pub version: u32,
    /// The real data folder, as given.
    pub real_dir: String,
    /// The scenes' frame rate after resampling, Hz.
    pub fps: f64,
    /// The segmentation's settings and split.
    pub config: SegmentConfig,
    pub split_seed: u64,
    pub split_fractions: [f64; 2],
    /// The scene set's content hash (the samples' `source_manifest_hash`).
    pub scenes_hash: String,
    /// Per source, in the order Waymo Open Motion, Argoverse 2, Waymo v2.
    pub sources: Vec<SourceReport>,
    /// Every log (scene) in the set, by scene id.
    pub logs: Vec<LogReport>,
    /// Inputs found and left out, with why.
    pub skipped: Vec<SkippedInput>,
    pub motion: MotionReport,
    /// Scenes and frames of the scene set.
    pub scenes: usize,
    pub frames: u64,
    /// Samples per condition (N_p 1..=max_peds, K 0..=max_vehicles), all logs.
    pub samples: Vec<ConditionCount>,
    /// The segmentation's notes.
    pub notes: Vec<String>,
}

impl RealSetReport {
    /// The counts of condition (`np`, `k`), all logs.
    pub fn condition(&self, np: usize, k: usize) -> Option<&ConditionCount> {
        self.samples.iter().find(|c| c.np == np && c.k == k)
    }

    /// Test samples of condition (`np`, `k`), all logs.
    pub fn test_samples(&self, np: usize, k: usize) -> usize {
        self.condition(np, k).map_or(0, |c| c.test)
    }

    /// The names of the logs in the set.
    pub fn log_names(&self) -> Vec<&str> {
        self.logs.iter().map(|l| l.name.as_str()).collect()
    }
}

fn condition_of(v: &[ConditionCount], np: usize, k: usize) -> usize {
    v.iter()
        .find(|c| c.np == np && c.k == k)
        .map_or(0, |c| c.train + c.validation + c.test)
}

impl fmt::Display for RealSetReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "real evaluation set from {}", self.real_dir)?;
        for s in &self.sources {
            writeln!(
                f,
                "  {}: {} input(s) ({} file(s), {} record(s)): {}",
                s.source,
                s.inputs.len(),
                s.files,
                s.records,
                s.inputs.join(", ")
            )?;
            writeln!(
                f,
                "    {} scene(s); {} vehicle, {} pedestrian (box only), {} cyclist tracks; \
                 lifted {} pedestrian(s) ({} walking, {} standing frames), {} in samples{}",
                s.scenes,
                s.vehicles,
                s.box_pedestrians,
                s.cyclists,
                s.pedestrians_lifted,
                s.walking_frames,
                s.standing_frames,
                s.pedestrians_in_samples,
                if s.pedestrians_dropped > 0 {
                    format!(", {} dropped by the resampling", s.pedestrians_dropped)
                } else {
                    String::new()
                }
            )?;
            if !s.skipped_tracks.is_empty() {
                let k: Vec<String> = s
                    .skipped_tracks
                    .iter()
                    .map(|(c, n)| format!("{c} {n}"))
                    .collect();
                writeln!(f, "    skipped tracks: {}", k.join(", "))?;
            }
            for n in &s.notes {
                writeln!(f, "    note: {n}")?;
            }
        }
        for l in &self.logs {
            writeln!(
                f,
                "  log {} ({}, {}): {} frames at {} Hz, {} vehicles, {} pedestrians, \
                 N_p=1 K=2 {}: {}",
                l.name,
                l.source,
                l.input,
                l.frames,
                self.fps,
                l.vehicles,
                l.pedestrians_lifted - l.pedestrians_dropped,
                l.split,
                condition_of(&l.samples, 1, 2)
            )?;
        }
        for s in &self.skipped {
            writeln!(f, "  left out ({}): {}: {}", s.source, s.input, s.reason)?;
        }
        let m = &self.motion;
        writeln!(
            f,
            "  motion: {} BVH file(s) ({}): {} gait cycle(s) at {} m/s, {} standing clip(s), \
             body height {:.2} m",
            m.files.len(),
            m.files.join(", "),
            m.cycles,
            m.cycle_speeds_m_s
                .iter()
                .map(|v| format!("{v:.2}"))
                .collect::<Vec<_>>()
                .join("/"),
            m.standing_clips,
            m.body_height_m
        )?;
        writeln!(
            f,
            "  scene set: {} scene(s), {} frames; segmented by {} (stride {}), split \
             train {} / validation {} / test the rest",
            self.scenes,
            self.frames,
            self.config.protocol.name,
            self.config.stride,
            self.split_fractions[0],
            self.split_fractions[1]
        )?;
        for n in &self.notes {
            writeln!(f, "  note: {n}")?;
        }
        let max_k = self.samples.iter().map(|c| c.k).max().unwrap_or(0);
        let max_np = self.samples.iter().map(|c| c.np).max().unwrap_or(0);
        writeln!(
            f,
            "  samples (train / validation / test) at th = {} m:",
            self.config.vehicle_radius
        )?;
        write!(f, "    N_p \\ K")?;
        for k in 0..=max_k {
            write!(f, " | {k:>14}")?;
        }
        writeln!(f)?;
        for np in 1..=max_np {
            write!(f, "    {np:>7}")?;
            for k in 0..=max_k {
                let c = self.condition(np, k);
                let cell = c.map_or_else(
                    || "-".to_string(),
                    |c| format!("{}/{}/{}", c.train, c.validation, c.test),
                );
                write!(f, " | {cell:>14}")?;
            }
            writeln!(f)?;
        }
        Ok(())
    }
}

/// The inputs found under the real data folder.
#[derive(Debug, Default)]
struct Inputs {
    womd: Vec<PathBuf>,
    av2: Vec<PathBuf>,
    waymo_v2: Vec<PathBuf>,
    bvh: Vec<PathBuf>,
    bvh_left_out: Vec<PathBuf>,
}

/// Searches `dir` (`depth` folders below the root; `two_person`: inside a
/// [`TWO_PERSON_DIR`] folder) for the inputs of a real set (see the module docs).
fn discover(
    dir: &Path,
    depth: usize,
    two_person: bool,
    opts: &RealSetOptions,
    found: &mut Inputs,
) -> Result<()> {
    if dir.join(av2::ANNOTATIONS).is_file() {
        found.av2.push(dir.to_path_buf());
        return Ok(());
    }
    let v2_root = dir.join("vehicle_pose").is_dir();
    if v2_root {
        found.waymo_v2.push(dir.to_path_buf());
    }
    let mut entries = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        entries.push(e.map_err(|e| Error::io(dir, e))?.path());
    }
    entries.sort();
    for p in entries {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with('.') {
            continue;
        }
        if p.is_dir() {
            // A Waymo v2 root's component folders are read by `find_segments`.
            if v2_root && (name == "vehicle_pose" || name == "lidar_box") {
                continue;
            }
            if depth < MAX_DEPTH {
                discover(
                    &p,
                    depth + 1,
                    two_person || name == TWO_PERSON_DIR,
                    opts,
                    found,
                )?;
            }
        } else if p.is_file() {
            if name.contains(".tfrecord") {
                found.womd.push(p);
            } else if name.to_ascii_lowercase().ends_with(".bvh") {
                if two_person && !opts.include_two_person {
                    found.bvh_left_out.push(p);
                } else {
                    found.bvh.push(p);
                }
            }
        }
    }
    Ok(())
}

/// The BVH files under `real_dir` that a real set's lift leaves out (those of
/// [`TWO_PERSON_DIR`] folders): captures of other people than the bodies the real set's
/// pedestrians get, so a network can train on motion-capture bodies
/// ([`crate::lift::rebody_training_scenes`]) without training on the evaluation's bodies.
pub fn other_motion(real_dir: &Path) -> Result<Vec<PathBuf>> {
    let mut found = Inputs::default();
    if !real_dir.is_dir() {
        return Ok(Vec::new());
    }
    discover(
        real_dir,
        0,
        false,
        &RealSetOptions::new(real_dir),
        &mut found,
    )?;
    Ok(found.bvh_left_out)
}

/// `p` relative to `root` for the report (the root's own name when `p` is the root).
fn rel(root: &Path, p: &Path) -> String {
    match p.strip_prefix(root) {
        Ok(r) if !r.as_os_str().is_empty() => r.display().to_string(),
        Ok(_) => root
            .file_name()
            .map_or_else(|| ".".to_string(), |n| n.to_string_lossy().into_owned()),
        Err(_) => p.display().to_string(),
    }
}

fn not_found(dir: &Path, message: String) -> Error {
    Error::io(
        dir,
        std::io::Error::new(std::io::ErrorKind::NotFound, message),
    )
}

/// One imported scene, with where it came from and what its lift did.
struct Log {
    source: &'static str,
    input: String,
    scene: Scene,
    lift: LiftReport,
    dropped: usize,
}

/// An importer's output for one input, kept per source.
fn add_import(
    sources: &mut BTreeMap<&'static str, (Vec<String>, ImportReport)>,
    source: &'static str,
    input: String,
    report: &ImportReport,
) {
    let (inputs, r) = sources
        .entry(source)
        .or_insert_with(|| (Vec::new(), ImportReport::default()));
    inputs.push(input);
    r.source = report.source.clone();
    r.files += report.files;
    r.records += report.records;
    r.vehicles += report.vehicles;
    r.box_pedestrians += report.box_pedestrians;
    r.cyclists += report.cyclists;
    for (k, v) in &report.skipped {
        *r.skipped.entry(k.clone()).or_default() += v;
    }
    r.notes.extend(report.notes.iter().cloned());
}

/// The order of the sources in the report.
const SOURCES: [&str; 3] = ["womd", "av2", "waymo-v2"];

fn empty_counts(cfg: &SegmentConfig) -> Vec<ConditionCount> {
    let mut v = Vec::new();
    for np in 1..=cfg.max_peds {
        for k in 0..=cfg.max_vehicles {
            v.push(ConditionCount {
                np,
                k,
                train: 0,
                validation: 0,
                test: 0,
            });
        }
    }
    v
}

/// Builds the real evaluation set of `opts.real_dir` into `out` (see the module docs):
/// imports every driving log found, lifts its box-only pedestrians with the BVH motion
/// found, resamples to `opts.fps`, writes `out/scenes`, segments it into `out/samples` and
/// writes `out/real_set.json`; `out` appears whole or not at all.
///
/// Errors: the folder absent, no driving log or no BVH file in it (naming the folder and
/// what is missing), the importers', the lift's and the writers' errors (naming the file,
/// the record and the problem), two inputs giving one scene id, an output folder that is
/// not replaceable.
pub fn build_real_set(opts: &RealSetOptions, out: &Path) -> Result<RealSetReport> {
    let root = opts.real_dir.as_path();
    let resample = ResampleOptions {
        fps: opts.fps,
        max_gap_s: MAX_GAP_S,
    };
    resample.validate()?;
    opts.segment.validate()?;
    let seg_opts = SegmentSetOptions {
        split_seed: opts.split_seed,
        split_fractions: opts.split_fractions,
        overwrite: false,
        ..SegmentSetOptions::default()
    };
    seg_opts.validate()?;
    if !root.is_dir() {
        return Err(not_found(
            root,
            "the real data folder does not exist (or is not a folder)".into(),
        ));
    }

    // 1. What is there.
    let mut found = Inputs::default();
    discover(root, 0, false, opts, &mut found)?;
    let mut skipped = Vec::new();
    let mut v2_segments: Vec<SegmentFiles> = Vec::new();
    for r in &found.waymo_v2 {
        for seg in waymo_v2::find_segments(r)? {
            if seg.lidar_box.is_some() {
                v2_segments.push(seg);
            } else {
                skipped.push(SkippedInput {
                    source: "waymo-v2".into(),
                    input: rel(root, &seg.vehicle_pose),
                    reason: "a vehicle_pose file without its lidar_box file: the ego \
                             trajectory only, no boxes and so no pedestrian to lift"
                        .into(),
                });
            }
        }
    }
    for p in &found.bvh_left_out {
        skipped.push(SkippedInput {
            source: "bvh".into(),
            input: rel(root, p),
            reason: format!(
                "in a {TWO_PERSON_DIR}/ folder: two people walking hand in hand, not the \
                 single walker the lift gives every pedestrian"
            ),
        });
    }
    if found.womd.is_empty() && found.av2.is_empty() && v2_segments.is_empty() {
        let v2_note = if found.waymo_v2.is_empty() {
            String::new()
        } else {
            format!(
                " (found {} Waymo v2 segment(s) with only vehicle_pose, which have no boxes)",
                skipped.iter().filter(|s| s.source == "waymo-v2").count()
            )
        };
        return Err(not_found(
            root,
            format!(
                "no driving log in this folder: looked for Waymo Open Motion *.tfrecord files, \
                 Argoverse 2 log folders (annotations.feather) and Waymo v2 segments \
                 (vehicle_pose/ with lidar_box/){v2_note}"
            ),
        ));
    }
    if found.bvh.is_empty() {
        let left = if found.bvh_left_out.is_empty() {
            String::new()
        } else {
            format!(
                " (only {} in {TWO_PERSON_DIR}/ folders, left out)",
                found.bvh_left_out.len()
            )
        };
        return Err(not_found(
            root,
            format!(
                "no BVH motion capture (*.bvh) in this folder{left}: the lift needs walking \
                 people's motion (cmu-mocap/*.bvh) to give the logs' pedestrians a body"
            ),
        ));
    }
    // Checked before the work, so that an output that may not be replaced fails at once.
    let staged = StagedDir::create(out, opts.overwrite, &REAL_SET)?;

    // 2. Import every log, one input at a time (to know which input gave which scene).
    let mut imports: Vec<(&'static str, String, Import)> = Vec::new();
    for p in &found.womd {
        imports.push(("womd", rel(root, p), womd::import(std::slice::from_ref(p))?));
    }
    for p in &found.av2 {
        imports.push(("av2", rel(root, p), av2::import(std::slice::from_ref(p))?));
    }
    for seg in &v2_segments {
        imports.push((
            "waymo-v2",
            rel(root, seg.lidar_box.as_deref().unwrap_or(&seg.vehicle_pose)),
            waymo_v2::import(std::slice::from_ref(seg), None)?,
        ));
    }

    // 3. The motion library and the lift, then the resampling.
    let bvh_opts = BvhOptions {
        unit_scale: opts.unit_scale,
        y_up: true,
    };
    let lib = MotionLibrary::build(&found.bvh, &bvh_opts)?;
    let mut per_source: BTreeMap<&'static str, (Vec<String>, ImportReport)> = BTreeMap::new();
    let mut logs: Vec<Log> = Vec::new();
    let mut seen: BTreeMap<String, String> = BTreeMap::new();
    for (source, input, imported) in imports {
        add_import(&mut per_source, source, input.clone(), &imported.report);
        for scene in &imported.scenes {
            if let Some(first) = seen.insert(scene.id.clone(), input.clone()) {
                return Err(Error::Scene {
                    scene: scene.id.clone(),
                    message: format!(
                        "two inputs give a scene with this id: {first} and {input} (a log \
                         copied twice under {}?)",
                        root.display()
                    ),
                });
            }
            let mut lift = LiftReport::default();
            let mut lifted = lift_scene(scene, &lib, &mut lift)?;
            lifted.source = format!("{}+lift", lifted.source);
            let mut s = resample_scene(&lifted, &resample)?;
            // As `resample_set`: a track without a frame on the new grid cannot be written.
            let before = s.pedestrians.len();
            s.pedestrians
                .retain(|p| p.poses.iter().any(Option::is_some));
            s.vehicles.retain(|v| v.boxes.iter().any(Option::is_some));
            s.box_tracks.retain(|b| b.boxes.iter().any(Option::is_some));
            logs.push(Log {
                source,
                input: input.clone(),
                dropped: before - s.pedestrians.len(),
                scene: s,
                lift,
            });
        }
    }
    logs.sort_by(|a, b| a.scene.id.cmp(&b.scene.id));

    // 4. One scene set, segmented.
    let scenes_dir = staged.path().join(SCENES_DIR);
    let scenes: Vec<Scene> = logs.iter().map(|l| l.scene.clone()).collect();
    let manifest = write_scenes(&scenes_dir, &scenes, WriteOptions::default())?;
    drop(scenes);
    let set = SceneSet::open(&scenes_dir)?;
    let samples_dir = staged.path().join(SAMPLES_DIR);
    let seg = segment_set(&set, &opts.segment, &samples_dir, &seg_opts)?;

    // 5. Samples per log and condition, from the written sample sets.
    let cfg = &opts.segment;
    let th = cfg.vehicle_radius;
    let mut per_log: BTreeMap<String, Vec<ConditionCount>> = logs
        .iter()
        .map(|l| (l.scene.id.clone(), empty_counts(cfg)))
        .collect();
    let mut in_samples: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut totals = empty_counts(cfg);
    for (ci, c) in totals.iter_mut().enumerate() {
        for split in [Split::Train, Split::Validation, Split::Test] {
            let n = seg.count(c.np, c.k, split, th);
            c.add(split, n);
            if n == 0 {
                continue;
            }
            let samples = SampleSet::open(&samples_dir, Condition { np: c.np, k: c.k }, split)?;
            for i in 0..samples.len() {
                let key = samples.key(i)?;
                if let Some(v) = per_log.get_mut(&key.scene) {
                    v[ci].add(split, 1);
                }
                if c.np == 1 && c.k == 0 {
                    in_samples
                        .entry(key.scene.clone())
                        .or_default()
                        .extend(key.pedestrians.iter().cloned());
                }
            }
        }
    }

    // 6. The report.
    // The split of each log, as the segmentation decides it: its own, else the assigned one.
    let ids: Vec<String> = logs.iter().map(|l| l.scene.id.clone()).collect();
    let assigned = crate::segment::assign_splits(&ids, opts.split_seed, opts.split_fractions);
    let mut log_reports = Vec::with_capacity(logs.len());
    for l in &logs {
        let id = &l.scene.id;
        let split = l
            .scene
            .split
            .or_else(|| assigned.get(id).copied())
            .unwrap_or(Split::Train);
        log_reports.push(LogReport {
            source: l.source.to_string(),
            name: id.clone(),
            input: l.input.clone(),
            split,
            frames: l.scene.num_frames(),
            vehicles: l.scene.vehicles.len(),
            cyclists: l
                .scene
                .box_tracks
                .iter()
                .filter(|b| b.category.as_deref() == Some(BOX_CYCLIST))
                .count(),
            pedestrians_lifted: l.lift.pedestrians,
            pedestrians_dropped: l.dropped,
            pedestrians_in_samples: in_samples.get(id).map_or(0, BTreeSet::len),
            samples: per_log.remove(id).unwrap_or_default(),
        });
    }
    let mut sources = Vec::new();
    for name in SOURCES {
        let Some((inputs, r)) = per_source.remove(name) else {
            continue;
        };
        let mine: Vec<(&Log, &LogReport)> = logs
            .iter()
            .zip(&log_reports)
            .filter(|(l, _)| l.source == name)
            .collect();
        let mut samples = empty_counts(cfg);
        for (_, lr) in &mine {
            for (c, lc) in samples.iter_mut().zip(&lr.samples) {
                c.train += lc.train;
                c.validation += lc.validation;
                c.test += lc.test;
            }
        }
        let sum = |f: &dyn Fn(&Log, &LogReport) -> usize| -> usize {
            mine.iter().map(|(l, lr)| f(l, lr)).sum()
        };
        sources.push(SourceReport {
            source: name.to_string(),
            inputs,
            files: r.files,
            records: r.records,
            scenes: mine.len(),
            vehicles: r.vehicles,
            box_pedestrians: r.box_pedestrians,
            cyclists: r.cyclists,
            skipped_tracks: r.skipped,
            pedestrians_lifted: sum(&|l, _| l.lift.pedestrians),
            walking_frames: sum(&|l, _| l.lift.walking_frames),
            standing_frames: sum(&|l, _| l.lift.standing_frames),
            pedestrians_dropped: sum(&|l, _| l.dropped),
            pedestrians_in_samples: sum(&|_, lr| lr.pedestrians_in_samples),
            samples,
            notes: r.notes,
        });
    }
    let report = RealSetReport {
        format: "vehpose-real-set".into(),
        version: 1,
        real_dir: root.display().to_string(),
        fps: opts.fps,
        config: cfg.clone(),
        split_seed: opts.split_seed,
        split_fractions: opts.split_fractions,
        scenes_hash: manifest.content_hash.clone(),
        sources,
        logs: log_reports,
        skipped,
        motion: MotionReport {
            files: found.bvh.iter().map(|p| rel(root, p)).collect(),
            cycles: lib.cycles.len(),
            cycle_speeds_m_s: lib.cycles.iter().map(|c| c.speed()).collect(),
            standing_clips: lib.standing.len(),
            body_height_m: lib.body_height_m,
        },
        scenes: manifest.scenes.len(),
        frames: manifest.counts.frames,
        samples: totals,
        notes: seg.notes.clone(),
    };
    let path = staged.path().join(REPORT_FILE);
    let mut json = serde_json::to_vec_pretty(&report).expect("the report serialises");
    json.push(b'\n');
    std::fs::write(&path, json).map_err(|e| Error::io(&path, e))?;
    staged.publish()?;
    Ok(report)
}

/// Reads the report of the real set at `dir`.
pub fn read_report(dir: &Path) -> Result<RealSetReport> {
    let path = dir.join(REPORT_FILE);
    let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| Error::Format {
        path,
        message: format!("not a vehpose real set report: {e}"),
    })
}
