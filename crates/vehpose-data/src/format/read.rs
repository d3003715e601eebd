//! Reading a scene set, scene by scene, with every value checked on the way in: a bad row
//! gives an error naming the file, the row (index, scene, agent, timestamp) and the problem.

use super::manifest::{
    Counts, FORMAT_NAME, FORMAT_VERSION, MANIFEST_FILE, Manifest, SceneEntry, ShardFiles,
    content_hash,
};
use super::schema::{
    AGENT_ID, BOX_COLUMNS, JOINTS_LIST, JointColumns, Layout, POSE_VALUES, SCENE_ID, TIMESTAMP_US,
    Table, joint_columns, resolve,
};
use crate::error::{Error, Result};
use crate::geometry::VehicleBox;
use crate::interactions::Interactions;
use crate::scene::{BoxTrack, PedestrianTrack, Scene, SceneRoots, US_PER_S, VehicleTrack};
use crate::skeleton::{NUM_JOINTS, Pose, ROOT, Skeleton};
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::compute::cast;
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{
    ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder,
};
use rayon::prelude::*;
use std::collections::{BTreeSet, HashMap, HashSet};
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Rows per decoded batch: large enough to amortise per-batch work, small enough that a
/// batch of 48 columns stays a few megabytes.
const BATCH_ROWS: usize = 8192;

/// Options of [`SceneSet::open_with`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OpenOptions {
    /// Hash the data files and compare with the manifest's `content_hash` (default `true`;
    /// one sequential read of every file). Turn off only where the files are known good.
    pub verify_hash: bool,
}

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions { verify_hash: true }
    }
}

/// A data file of the set, its footer and layout loaded on first use.
#[derive(Debug)]
struct DataFile {
    path: PathBuf,
    table: Table,
    /// Row groups the manifest expects (native sets only).
    expected_row_groups: Option<usize>,
    /// The frames file of the same shard (native sets only), for error messages.
    frames_file: Option<usize>,
    loaded: OnceLock<Loaded>,
}

#[derive(Debug, Clone)]
struct Loaded {
    meta: ArrowReaderMetadata,
    layout: Layout,
    /// Index of each row group's first row in the file.
    row_offsets: Vec<u64>,
}

/// Where one scene's rows are.
#[derive(Debug, Clone, Default)]
struct Location {
    /// `(file index, row group)` per table, in [`Table::ALL`] order.
    parts: [Vec<(usize, usize)>; 4],
    /// The time base, when it was computed at open (sets without a manifest).
    time_base: Option<Vec<i64>>,
}

/// Per shard of a native set, the file index of each table ([`Table::ALL`] order; `None`
/// for a missing box-tracks file).
type ShardIndex = [Option<usize>; 4];

/// Per table ([`Table::ALL`] order) of a set without manifest, the (file index, path
/// relative to the set) of each of its data files.
type FilesByTable = [Vec<(usize, String)>; 4];

/// A scene set on disk, opened for reading scene by scene.
///
/// Native sets (with `manifest.json`) locate each scene by its row group. A folder without a
/// manifest — as a user converting their own data would write — is scanned at open: see
/// [`SceneSet::open`].
#[derive(Debug)]
pub struct SceneSet {
    dir: PathBuf,
    manifest: Manifest,
    files: Vec<DataFile>,
    locations: Vec<Location>,
    /// Opened from a manifest (row groups hold exactly one scene each).
    native: bool,
}

fn fmt_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn not_found(path: &Path, what: &str) -> Error {
    Error::io(
        path,
        io::Error::new(io::ErrorKind::NotFound, what.to_string()),
    )
}

impl SceneSet {
    /// Opens the scene set at `dir`, verifying the content hash (see [`OpenOptions`]).
    ///
    /// With `manifest.json`: reads it, checks the format, that every data file exists and
    /// the content hash. Without one: looks for `pedestrians.parquet`, `vehicles.parquet`,
    /// `frames.parquet` (single files) and/or the folders `pedestrians/`, `vehicles/`,
    /// `frames/` (every `*.parquet` inside, by name), at least one pedestrians or vehicles
    /// file; scans their key columns and builds the scene list: scenes grouped by
    /// `scene_id` in order of first appearance (frames, then pedestrians, then vehicles
    /// files), tracks in order of first appearance; the time base is the scene's rows of the
    /// frames table when there is one, else the union of the scene's timestamps; source
    /// `"native"`, split `None`; [`SceneEntry::shard`]/[`row_group`](SceneEntry::row_group)
    /// point at the scene's first rows, and the hash is computed from the files found.
    pub fn open(dir: &Path) -> Result<Self> {
        Self::open_with(dir, &OpenOptions::default())
    }

    /// [`open`](Self::open) with options.
    pub fn open_with(dir: &Path, opts: &OpenOptions) -> Result<Self> {
        if !dir.is_dir() {
            return Err(match std::fs::metadata(dir) {
                Err(e) => Error::io(dir, e),
                Ok(_) => not_found(dir, "not a folder (a scene set is a folder)"),
            });
        }
        let mpath = dir.join(MANIFEST_FILE);
        if mpath.exists() {
            Self::open_native(dir, &mpath, opts)
        } else {
            Self::open_scan(dir)
        }
    }

    /// Opens a native set from its manifest at `mpath`: checks the manifest and the data
    /// files, and the content hash with `opts.verify_hash`; each scene is a row group.
    fn open_native(dir: &Path, mpath: &Path, opts: &OpenOptions) -> Result<Self> {
        let manifest = Self::read_manifest(mpath)?;
        let per_shard = Self::scenes_per_shard(&manifest, mpath)?;
        let (files, shard_index) = Self::shard_files(dir, mpath, &manifest, &per_shard)?;
        if opts.verify_hash {
            Self::verify_content_hash(dir, mpath, &manifest)?;
        }
        let locations = manifest
            .scenes
            .iter()
            .map(|s| Location {
                parts: std::array::from_fn(|t| {
                    shard_index[s.shard][t]
                        .map(|fi| (fi, s.row_group))
                        .into_iter()
                        .collect()
                }),
                time_base: None,
            })
            .collect();
        Ok(SceneSet {
            dir: dir.to_path_buf(),
            manifest,
            files,
            locations,
            native: true,
        })
    }

    /// Reads `manifest.json` at `mpath` and checks its format and version, that every data
    /// file lies inside the set, and that its totals add up.
    fn read_manifest(mpath: &Path) -> Result<Manifest> {
        let bytes = std::fs::read(mpath).map_err(|e| Error::io(mpath, e))?;
        let manifest: Manifest = serde_json::from_slice(&bytes)
            .map_err(|e| fmt_err(mpath, format!("not a valid manifest: {e}")))?;
        if manifest.format != FORMAT_NAME {
            return Err(fmt_err(
                mpath,
                format!("format is {:?}, expected {FORMAT_NAME:?}", manifest.format),
            ));
        }
        if manifest.version != FORMAT_VERSION {
            return Err(fmt_err(
                mpath,
                format!(
                    "format version {} is not supported (this reader reads version {FORMAT_VERSION})",
                    manifest.version
                ),
            ));
        }
        // Every data file lies inside the set: a plain relative path, no `..`, no root.
        if let Some(bad) = manifest.data_files().find(|f| !inside_set(f)) {
            return Err(fmt_err(
                mpath,
                format!(
                    "data file {bad:?} is not a path inside the scene set (relative, without \
                     `..`)"
                ),
            ));
        }
        check_manifest_totals(&manifest).map_err(|m| fmt_err(mpath, m))?;
        Ok(manifest)
    }

    /// The number of scenes the manifest places in each shard; every scene in an existing
    /// shard, no scene id twice.
    fn scenes_per_shard(manifest: &Manifest, mpath: &Path) -> Result<Vec<usize>> {
        let mut per_shard = vec![0usize; manifest.shards.len()];
        let mut ids = HashSet::new();
        for s in &manifest.scenes {
            if s.shard >= manifest.shards.len() {
                return Err(fmt_err(
                    mpath,
                    format!(
                        "scene {:?} is in shard {}, but there are {} shards",
                        s.id,
                        s.shard,
                        manifest.shards.len()
                    ),
                ));
            }
            if !ids.insert(s.id.as_str()) {
                return Err(fmt_err(mpath, format!("scene id {:?} appears twice", s.id)));
            }
            per_shard[s.shard] += 1;
        }
        Ok(per_shard)
    }

    /// The data files of the manifest's shards (each must exist; only the box-tracks file is
    /// optional), each expecting one row group per scene of its shard, and per shard the
    /// file index of each table.
    fn shard_files(
        dir: &Path,
        mpath: &Path,
        manifest: &Manifest,
        per_shard: &[usize],
    ) -> Result<(Vec<DataFile>, Vec<ShardIndex>)> {
        let mut files = Vec::with_capacity(manifest.shards.len() * 3);
        // Per shard, the file index of each table (the box-tracks file is optional).
        let mut shard_index: Vec<ShardIndex> = Vec::with_capacity(manifest.shards.len());
        for (k, shard) in manifest.shards.iter().enumerate() {
            let mut index = [None; 4];
            let frames_file = files.len() + 2;
            for (table, rel) in Table::ALL.into_iter().zip(shard.by_table()) {
                let Some(rel) = rel else {
                    if table == Table::BoxTracks {
                        continue;
                    }
                    return Err(fmt_err(
                        mpath,
                        format!("shard {k} has no {} file", table.name()),
                    ));
                };
                let path = dir.join(rel);
                if !path.is_file() {
                    return Err(not_found(
                        &path,
                        &format!("data file listed in {MANIFEST_FILE} is missing"),
                    ));
                }
                index[table.index()] = Some(files.len());
                files.push(DataFile {
                    path,
                    table,
                    expected_row_groups: Some(per_shard[k]),
                    frames_file: Some(frames_file),
                    loaded: OnceLock::new(),
                });
            }
            for rel in [&shard.events, &shard.vehicle_effects]
                .into_iter()
                .flatten()
            {
                let path = dir.join(rel);
                if !path.is_file() {
                    return Err(not_found(
                        &path,
                        &format!("data file listed in {MANIFEST_FILE} is missing"),
                    ));
                }
            }
            shard_index.push(index);
        }
        Ok((files, shard_index))
    }

    /// Hashes the data files and compares with the manifest's `content_hash`.
    fn verify_content_hash(dir: &Path, mpath: &Path, manifest: &Manifest) -> Result<()> {
        let actual = content_hash(dir, manifest.data_files())?;
        if actual != manifest.content_hash {
            let names: Vec<&str> = manifest.data_files().collect();
            return Err(fmt_err(
                mpath,
                format!(
                    "content hash mismatch: the manifest records {} but the data files \
                     hash to {actual}; a data file changed since the set was written \
                     (files: {})",
                    manifest.content_hash,
                    names.join(", ")
                ),
            ));
        }
        Ok(())
    }

    /// Opens a folder without manifest by scanning the key columns of its data files and
    /// building the manifest from them (see [`SceneSet::open`]).
    fn open_scan(dir: &Path) -> Result<Self> {
        let (files, by_table) = Self::scan_data_files(dir)?;
        if by_table[0].is_empty() && by_table[1].is_empty() && by_table[3].is_empty() {
            return Err(not_found(
                &dir.join(MANIFEST_FILE),
                "no manifest, and no pedestrians.parquet, vehicles.parquet or \
                 pedestrians/ or vehicles/ folder of Parquet files",
            ));
        }
        let mut scan = Scan {
            has_frames: !by_table[2].is_empty(),
            ..Scan::default()
        };
        let mut set = SceneSet {
            dir: dir.to_path_buf(),
            manifest: Manifest::new(
                vec![],
                vec![],
                Counts::default(),
                String::new(),
                Skeleton::default(),
            ),
            files,
            locations: vec![],
            native: false,
        };
        // One pass over the key columns: scene order, locations, agents, time bases. Frames
        // tables first, so that the scene order follows the time bases.
        for t in [2usize, 0, 1, 3] {
            for &(fi, _) in &by_table[t] {
                set.scan_keys(fi, t, &mut scan)?;
            }
        }
        let (entries, locations, counts) = scan.into_entries(&by_table);
        let n = by_table.iter().map(Vec::len).max().unwrap_or(0);
        let shards: Vec<ShardFiles> = (0..n)
            .map(|i| ShardFiles {
                pedestrians: by_table[0].get(i).map(|f| f.1.clone()),
                vehicles: by_table[1].get(i).map(|f| f.1.clone()),
                frames: by_table[2].get(i).map(|f| f.1.clone()),
                box_tracks: by_table[3].get(i).map(|f| f.1.clone()),
                events: None,
                vehicle_effects: None,
            })
            .collect();
        let hash = content_hash(dir, shards.iter().flat_map(ShardFiles::iter))?;
        let skeleton = set.scanned_skeleton(&by_table[0])?;
        set.manifest = Manifest::new(shards, entries, counts, hash, skeleton);
        set.locations = locations;
        Ok(set)
    }

    /// The skeleton that the column names of a folder's pedestrians files give (all scanned
    /// already): one for all of them, the SPEC §1 one where none names its joints.
    fn scanned_skeleton(&self, peds: &[(usize, String)]) -> Result<Skeleton> {
        let mut seen: Option<(Skeleton, usize)> = None;
        for &(fi, _) in peds {
            let Some(sk) = self.load(fi)?.layout.skeleton() else {
                continue;
            };
            match seen {
                Some((first, other)) if first != sk => {
                    return Err(Error::schema(
                        &self.files[fi].path,
                        format!(
                            "its joint columns are those of the {sk} skeleton, but {} holds the \
                             {first} skeleton's: one scene set has one skeleton",
                            self.files[other].path.display()
                        ),
                    ));
                }
                Some(_) => {}
                None => seen = Some((sk, fi)),
            }
        }
        Ok(seen.map(|(sk, _)| sk).unwrap_or_default())
    }

    /// The data files of a folder without manifest, per table (in [`Table::ALL`] order): the
    /// single `<table>.parquet`, then the `*.parquet` files of the `<table>/` folder by
    /// name; and per table the (file index, path relative to `dir`) of each.
    fn scan_data_files(dir: &Path) -> Result<(Vec<DataFile>, FilesByTable)> {
        let mut files = Vec::new();
        let mut by_table = FilesByTable::default();
        for (t, table) in Table::ALL.into_iter().enumerate() {
            let mut rels = Vec::new();
            let single = format!("{}.parquet", table.name());
            if dir.join(&single).is_file() {
                rels.push(single);
            }
            let sub = dir.join(table.name());
            if sub.is_dir() {
                let mut names: Vec<String> = std::fs::read_dir(&sub)
                    .map_err(|e| Error::io(&sub, e))?
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().is_file())
                    .filter_map(|e| e.file_name().into_string().ok())
                    .filter(|n| n.ends_with(".parquet") && !n.starts_with('.'))
                    .collect();
                names.sort();
                rels.extend(names.into_iter().map(|n| format!("{}/{n}", table.name())));
            }
            for rel in rels {
                by_table[t].push((files.len(), rel.clone()));
                files.push(DataFile {
                    path: dir.join(&rel),
                    table,
                    expected_row_groups: None,
                    frames_file: None,
                    loaded: OnceLock::new(),
                });
            }
        }
        Ok((files, by_table))
    }

    /// Scans the key columns of every row group of data file `fi` (of table index `t`) into
    /// `scan`.
    fn scan_keys(&self, fi: usize, t: usize, scan: &mut Scan) -> Result<()> {
        let loaded = self.load(fi)?.clone();
        let path = self.files[fi].path.clone();
        for rg in 0..loaded.row_offsets.len() {
            self.for_each_batch(
                fi,
                rg,
                Some(loaded.layout.key_columns()),
                |batch, first_row| {
                    let keys = KeyColumns::of(&path, batch, t != 2)?;
                    for r in 0..batch.num_rows() {
                        scan.add_row(&path, &keys, r, first_row + r as u64, (fi, rg), t)?;
                    }
                    match t {
                        0 => scan.counts.pedestrian_rows += batch.num_rows() as u64,
                        1 => scan.counts.vehicle_rows += batch.num_rows() as u64,
                        3 => scan.counts.box_rows += batch.num_rows() as u64,
                        _ => {}
                    }
                    Ok(())
                },
            )?;
        }
        Ok(())
    }

    /// The joint layout of the set's poses: the manifest's, or for a folder without one
    /// what its pedestrians files' column names say.
    pub fn skeleton(&self) -> Skeleton {
        self.manifest.skeleton
    }

    /// The manifest (read from `manifest.json`, or built by the scan).
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The set's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of scenes.
    pub fn len(&self) -> usize {
        self.manifest.scenes.len()
    }

    /// Whether the set has no scene.
    pub fn is_empty(&self) -> bool {
        self.manifest.scenes.is_empty()
    }

    /// Scene ids in set order.
    pub fn scene_ids(&self) -> impl Iterator<Item = &str> {
        self.manifest.scenes.iter().map(|s| s.id.as_str())
    }

    /// Reads scene `i` alone (its row groups only: memory bounded by the scene), checking
    /// every row.
    pub fn read_scene(&self, i: usize) -> Result<Scene> {
        let (entry, acc) = self.read_scene_acc::<Pose>(i, false)?;
        self.finish_scene(entry, &self.locations[i], acc)
    }

    /// Reads scene `i` with only the root (pelvis) trajectory of each pedestrian: just the
    /// key, root and box columns are read and checked (a 15× smaller read where only root
    /// trajectories matter, as for counting segments). Files with a `joints` list column are
    /// read whole.
    pub fn read_scene_roots(&self, i: usize) -> Result<SceneRoots> {
        let (entry, acc) = self.read_scene_acc::<[f64; 3]>(i, true)?;
        if self.native && acc.peds.list.len() != entry.pedestrians {
            return Err(fmt_err(
                &self.dir.join(MANIFEST_FILE),
                format!(
                    "scene {:?} should have {} pedestrian tracks, but its files hold {}",
                    entry.id,
                    entry.pedestrians,
                    acc.peds.list.len()
                ),
            ));
        }
        Ok(SceneRoots {
            id: entry.id.clone(),
            split: entry.split,
            timestamps_us: acc.time_base,
            pedestrians: acc.peds.list.into_iter().map(|a| (a.id, a.slots)).collect(),
            vehicles: vehicle_tracks(acc.vehs),
        })
    }

    fn read_scene_acc<P: PedValue>(
        &self,
        i: usize,
        roots_only: bool,
    ) -> Result<(&SceneEntry, SceneAcc<P>)> {
        let entry = self.manifest.scenes.get(i).ok_or_else(|| {
            Error::Invalid(format!(
                "scene index {i} out of range ({} scenes)",
                self.len()
            ))
        })?;
        let loc = &self.locations[i];
        let time_base = match &loc.time_base {
            Some(tb) => tb.clone(),
            None => self.read_frames(entry, loc)?,
        };
        let mut accs = vec![SceneAcc::new(time_base)];
        let router = Router {
            ids: HashMap::from([(entry.id.as_str(), 0)]),
            strict: self.native,
        };
        // Root trajectories are for segmentation, which ignores box-only tracks.
        let tables: &[usize] = if roots_only { &[0, 1] } else { &[0, 1, 3] };
        for &t in tables {
            for &(fi, rg) in &loc.parts[t] {
                self.decode_row_group(fi, rg, &router, &mut accs, roots_only)?;
            }
        }
        Ok((entry, accs.pop().expect("one accumulator")))
    }

    /// Reads every scene, in set order (scenes in parallel for a native set; one pass over
    /// the files for a scanned one).
    pub fn read_all(&self) -> Result<Vec<Scene>> {
        if self.native {
            return (0..self.len())
                .into_par_iter()
                .map(|i| self.read_scene(i))
                .collect();
        }
        let mut accs: Vec<SceneAcc<Pose>> = self
            .locations
            .iter()
            .map(|l| SceneAcc::new(l.time_base.clone().unwrap_or_default()))
            .collect();
        let router = Router {
            ids: self
                .manifest
                .scenes
                .iter()
                .enumerate()
                .map(|(k, s)| (s.id.as_str(), k))
                .collect(),
            strict: false,
        };
        for fi in 0..self.files.len() {
            if self.files[fi].table == Table::Frames {
                continue;
            }
            let groups = self.load(fi)?.row_offsets.len();
            for rg in 0..groups {
                self.decode_row_group(fi, rg, &router, &mut accs, false)?;
            }
        }
        accs.into_iter()
            .enumerate()
            .map(|(i, acc)| self.finish_scene(&self.manifest.scenes[i], &self.locations[i], acc))
            .collect()
    }

    /// The footer and checked layout of file `fi`, loaded once.
    fn load(&self, fi: usize) -> Result<&Loaded> {
        let f = &self.files[fi];
        if let Some(l) = f.loaded.get() {
            return Ok(l);
        }
        let file = File::open(&f.path).map_err(|e| Error::io(&f.path, e))?;
        let meta = ArrowReaderMetadata::load(&file, ArrowReaderOptions::new())
            .map_err(|e| fmt_err(&f.path, format!("not a readable Parquet file: {e}")))?;
        check_column_chunks(&f.path, &file, meta.metadata())?;
        let layout = resolve(&f.path, f.table, meta.schema())?;
        if self.native
            && let Some(sk) = layout.skeleton()
            && sk != self.manifest.skeleton
        {
            return Err(Error::schema(
                &f.path,
                format!(
                    "its joint columns are those of the {sk} skeleton, but {MANIFEST_FILE} says \
                     the set holds the {} skeleton",
                    self.manifest.skeleton
                ),
            ));
        }
        let groups = meta.metadata().row_groups();
        if let Some(n) = f.expected_row_groups
            && groups.len() != n
        {
            return Err(fmt_err(
                &f.path,
                format!(
                    "has {} row groups, but {MANIFEST_FILE} places {n} scenes in this shard",
                    groups.len()
                ),
            ));
        }
        let mut row_offsets = Vec::with_capacity(groups.len());
        let mut total = 0u64;
        for g in groups {
            row_offsets.push(total);
            total += g.num_rows() as u64;
        }
        let _ = f.loaded.set(Loaded {
            meta,
            layout,
            row_offsets,
        });
        Ok(f.loaded.get().expect("just set"))
    }

    /// Calls `f(batch, index of the batch's first row in the file)` for each batch of row
    /// group `rg` of file `fi`; `columns` (file column indices) reads just those.
    fn for_each_batch(
        &self,
        fi: usize,
        rg: usize,
        columns: Option<Vec<usize>>,
        mut f: impl FnMut(&RecordBatch, u64) -> Result<()>,
    ) -> Result<()> {
        let loaded = self.load(fi)?;
        let path = &self.files[fi].path;
        if rg >= loaded.row_offsets.len() {
            return Err(fmt_err(
                path,
                format!(
                    "row group {rg} does not exist ({} row groups)",
                    loaded.row_offsets.len()
                ),
            ));
        }
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let mut builder =
            ParquetRecordBatchReaderBuilder::new_with_metadata(file, loaded.meta.clone())
                .with_row_groups(vec![rg])
                .with_batch_size(BATCH_ROWS);
        if let Some(columns) = columns {
            let mask = ProjectionMask::roots(loaded.meta.parquet_schema(), columns);
            builder = builder.with_projection(mask);
        }
        let reader = builder.build().map_err(|e| fmt_err(path, e))?;
        let mut row = loaded.row_offsets[rg];
        for batch in reader {
            let batch = batch.map_err(|e| fmt_err(path, format!("row group {rg}: {e}")))?;
            f(&batch, row)?;
            row += batch.num_rows() as u64;
        }
        Ok(())
    }

    /// The time base of a native scene from its frames row group.
    fn read_frames(&self, entry: &SceneEntry, loc: &Location) -> Result<Vec<i64>> {
        let mut out = Vec::with_capacity(entry.frames);
        for &(fi, rg) in &loc.parts[2] {
            let path = &self.files[fi].path;
            self.for_each_batch(fi, rg, None, |batch, first_row| {
                let keys = KeyColumns::of(path, batch, false)?;
                for r in 0..batch.num_rows() {
                    let row = first_row + r as u64;
                    let sid = keys.scene(path, r, row)?;
                    if sid != entry.id {
                        return Err(misplaced(path, row, sid, &entry.id));
                    }
                    let ts = keys.time(path, r, row, sid)?;
                    if let Some(&prev) = out.last()
                        && ts <= prev
                    {
                        return Err(Error::record(
                            path,
                            format!("row {row} (scene {sid:?}, timestamp_us {ts})"),
                            format!(
                                "frame timestamps must be strictly increasing, but {ts} follows \
                                 {prev}{}",
                                if ts == prev { " (duplicate)" } else { "" }
                            ),
                        ));
                    }
                    out.push(ts);
                }
                Ok(())
            })?;
        }
        Ok(out)
    }

    /// Decodes row group `rg` of pedestrians/vehicles file `fi` into the accumulators;
    /// `roots_only` reads just the root joint's columns of a flat pedestrian table and puts
    /// the root at every joint.
    fn decode_row_group<P: PedValue>(
        &self,
        fi: usize,
        rg: usize,
        router: &Router<'_>,
        accs: &mut [SceneAcc<P>],
        roots_only: bool,
    ) -> Result<()> {
        let table = self.files[fi].table;
        let path = &self.files[fi].path;
        let mut layout = self.load(fi)?.layout.clone();
        let mut columns = None;
        if roots_only
            && table == Table::Pedestrians
            && let Some(JointColumns::Flat(idx, skeleton)) = &layout.joints
        {
            let skeleton = *skeleton;
            let root = &idx[ROOT * 3..ROOT * 3 + 3];
            let mut selected = layout.key_columns();
            selected.extend_from_slice(root);
            selected.sort_unstable();
            selected.dedup();
            // Column positions in the projected batch.
            let pos = |c: usize| selected.binary_search(&c).expect("selected column");
            layout.joints = Some(JointColumns::Flat(
                root.iter().map(|&c| pos(c)).collect(),
                skeleton,
            ));
            columns = Some(selected);
        }
        let frames_path = self.frames_hint(fi);
        self.for_each_batch(fi, rg, columns, |batch, first_row| match table {
            Table::Pedestrians => {
                decode_pedestrians(path, &frames_path, &layout, batch, first_row, router, accs)
            }
            Table::Vehicles | Table::BoxTracks => decode_boxes(
                path,
                &frames_path,
                &layout,
                batch,
                first_row,
                router,
                accs,
                table == Table::BoxTracks,
            ),
            Table::Frames => Ok(()),
        })
    }

    /// What to call the time base in errors about file `fi`.
    fn frames_hint(&self, fi: usize) -> String {
        if let Some(frames) = self.files[fi].frames_file {
            let frames = &self.files[frames].path;
            format!("the frames table ({}) of the scene", frames.display())
        } else if self.files.iter().any(|f| f.table == Table::Frames) {
            "the frames table of the scene".to_string()
        } else {
            "the scene's time base".to_string()
        }
    }

    /// The interactions of the scene of `entry` (its tracks read into `scene`) from its
    /// shard's optional tables; the manifest's counts must match them.
    fn read_interactions(&self, entry: &SceneEntry, scene: &Scene) -> Result<Interactions> {
        let mpath = self.dir.join(MANIFEST_FILE);
        let shard = &self.manifest.shards[entry.shard];
        let missing = |what: &str| {
            fmt_err(
                &mpath,
                format!(
                    "scene {:?} has {what}, but its shard {} lists no {what} file",
                    entry.id, entry.shard
                ),
            )
        };
        if entry.events > 0 && shard.events.is_none() {
            return Err(missing("interaction events"));
        }
        if entry.effect_horizon.is_some() && shard.vehicle_effects.is_none() {
            return Err(missing("vehicle effects"));
        }
        if entry.events == 0 && entry.effect_horizon.is_none() {
            return Ok(Interactions::default());
        }
        let events = shard.events.as_ref().map(|r| self.dir.join(r));
        let effects = shard.vehicle_effects.as_ref().map(|r| self.dir.join(r));
        let got = super::interactions::read_interactions(
            scene,
            events.as_deref(),
            effects.as_deref(),
            entry.row_group,
            entry.effect_horizon,
        )?;
        if got.events.len() != entry.events {
            return Err(fmt_err(
                &mpath,
                format!(
                    "scene {:?} should have {} interaction events, but {} holds {}",
                    entry.id,
                    entry.events,
                    events.as_deref().unwrap_or(Path::new("")).display(),
                    got.events.len()
                ),
            ));
        }
        Ok(got)
    }

    /// Turns an accumulator into the scene, checking it against the manifest entry.
    fn finish_scene(
        &self,
        entry: &SceneEntry,
        loc: &Location,
        acc: SceneAcc<Pose>,
    ) -> Result<Scene> {
        let mut scene = Scene {
            id: entry.id.clone(),
            source: entry.source.clone(),
            split: entry.split,
            timestamps_us: acc.time_base,
            pedestrians: acc
                .peds
                .list
                .into_iter()
                .map(|a| PedestrianTrack {
                    id: a.id,
                    poses: a.slots,
                })
                .collect(),
            vehicles: vehicle_tracks(acc.vehs),
            box_tracks: acc
                .boxes
                .list
                .into_iter()
                .map(|a| BoxTrack {
                    id: a.id,
                    category: a.category,
                    boxes: a.slots,
                })
                .collect(),
            interactions: Default::default(),
        };
        if self.native {
            scene.interactions = self.read_interactions(entry, &scene)?;
            let file = |t: usize| {
                loc.parts[t]
                    .first()
                    .map(|&(fi, rg)| format!("{} row group {rg}", self.files[fi].path.display()))
                    .unwrap_or_default()
            };
            let checks = [
                ("frames", entry.frames, scene.num_frames(), 2),
                (
                    "pedestrian tracks",
                    entry.pedestrians,
                    scene.pedestrians.len(),
                    0,
                ),
                ("vehicle tracks", entry.vehicles, scene.vehicles.len(), 1),
                (
                    "box-only tracks",
                    entry.box_tracks,
                    scene.box_tracks.len(),
                    3,
                ),
            ];
            for (what, expected, found, t) in checks {
                if expected != found {
                    return Err(fmt_err(
                        &self.dir.join(MANIFEST_FILE),
                        format!(
                            "scene {:?} should have {expected} {what}, but {} holds {found}",
                            entry.id,
                            file(t)
                        ),
                    ));
                }
            }
        }
        scene.validate().map_err(|d| {
            fmt_err(
                &self.dir,
                format!("scene {:?} read back invalid: {d}", entry.id),
            )
        })?;
        Ok(scene)
    }
}

/// The vehicle tracks of a scene that was read, in order of first appearance.
fn vehicle_tracks(vehs: Agents<VehicleBox>) -> Vec<VehicleTrack> {
    vehs.list
        .into_iter()
        .map(|a| VehicleTrack {
            id: a.id,
            category: a.category,
            boxes: a.slots,
        })
        .collect()
}

fn misplaced(path: &Path, row: u64, found: &str, expected: &str) -> Error {
    Error::record(
        path,
        format!("row {row} (scene {found:?})"),
        format!(
            "the row belongs to scene {found:?}, but {MANIFEST_FILE} places scene {expected:?} \
             in this row group"
        ),
    )
}

/// Mean frame rate of a time base, as [`Scene::frame_rate_hz`].
fn frame_rate(tb: &[i64]) -> Option<f64> {
    let n = tb.len();
    if n < 2 {
        return None;
    }
    let d = (tb[n - 1] - tb[0]) as f64 / US_PER_S;
    (d > 0.0).then(|| (n - 1) as f64 / d)
}

/// Which accumulator a row's scene goes to. `strict`: a row of another scene is an error
/// (native sets); otherwise it is skipped.
struct Router<'a> {
    ids: HashMap<&'a str, usize>,
    strict: bool,
}

impl Router<'_> {
    fn route(&self, path: &Path, row: u64, sid: &str) -> Result<Option<usize>> {
        match self.ids.get(sid) {
            Some(&k) => Ok(Some(k)),
            None if self.strict => {
                let expected = self.ids.keys().next().copied().unwrap_or_default();
                Err(misplaced(path, row, sid, expected))
            }
            None => Ok(None),
        }
    }
}

/// One agent being read: its slots on the time base and its last row (for the order check).
struct AgentAcc<T> {
    id: String,
    category: Option<String>,
    slots: Vec<Option<T>>,
    /// Timestamp, row index and frame of the agent's previous row.
    last: Option<(i64, u64, usize)>,
}

/// The agents of one kind in a scene being read, in order of first appearance.
struct Agents<T> {
    list: Vec<AgentAcc<T>>,
    index: HashMap<String, usize>,
    /// The agent of the previous row (rows usually come agent by agent).
    recent: Option<usize>,
}

impl<T: Clone> Agents<T> {
    fn new() -> Self {
        Agents {
            list: Vec::new(),
            index: HashMap::new(),
            recent: None,
        }
    }

    /// The agent `id` (created on first sight), after checking that `ts` follows the
    /// agent's previous row and is on the time base; returns the agent and the frame index.
    #[allow(clippy::too_many_arguments)]
    fn place(
        &mut self,
        time_base: &[i64],
        id: &str,
        ts: i64,
        row: u64,
        path: &Path,
        record: &dyn Fn() -> String,
        frames_hint: &str,
    ) -> Result<(&mut AgentAcc<T>, usize)> {
        let k = match self.recent {
            Some(k) if self.list[k].id == id => k,
            _ => match self.index.get(id) {
                Some(&k) => k,
                None => {
                    self.index.insert(id.to_string(), self.list.len());
                    self.list.push(AgentAcc {
                        id: id.to_string(),
                        category: None,
                        slots: vec![None; time_base.len()],
                        last: None,
                    });
                    self.list.len() - 1
                }
            },
        };
        self.recent = Some(k);
        let a = &mut self.list[k];
        if let Some((prev, prev_row, _)) = a.last
            && ts <= prev
        {
            return Err(Error::record(
                path,
                record(),
                format!(
                    "timestamp_us {ts} does not follow this agent's previous row {prev_row} \
                     (timestamp_us {prev}){}: the rows of one (scene, agent) must be strictly \
                     increasing in time",
                    if ts == prev {
                        ", a duplicate timestamp"
                    } else {
                        ""
                    }
                ),
            ));
        }
        // Usually the next frame; else search the rest of the time base (times increase).
        let from = a.last.map_or(0, |(_, _, f)| f + 1).min(time_base.len());
        let frame = match time_base.get(from) {
            Some(&t) if t == ts => Ok(from),
            _ => time_base[from..].binary_search(&ts).map(|i| i + from),
        }
        .map_err(|_| {
            Error::record(
                path,
                record(),
                format!("timestamp_us {ts} is not in {frames_hint}"),
            )
        })?;
        a.last = Some((ts, row, frame));
        Ok((a, frame))
    }
}

/// One scene being read, with pedestrian rows decoded into `P`.
struct SceneAcc<P> {
    time_base: Vec<i64>,
    peds: Agents<P>,
    vehs: Agents<VehicleBox>,
    /// Box-only tracks.
    boxes: Agents<VehicleBox>,
}

/// What a pedestrian row is decoded into: a whole pose, or its root joint only.
trait PedValue: Clone {
    /// Values used per row: the first `VALUES` of the row's joint values (the root joint's
    /// come first).
    const VALUES: usize;
    fn from_values(v: &[f64; POSE_VALUES]) -> Self;
}

const _: () = assert!(ROOT == 0, "the root joint's columns come first");

impl PedValue for Pose {
    const VALUES: usize = POSE_VALUES;
    fn from_values(v: &[f64; POSE_VALUES]) -> Self {
        std::array::from_fn(|j| [v[3 * j], v[3 * j + 1], v[3 * j + 2]])
    }
}

impl PedValue for [f64; 3] {
    const VALUES: usize = 3;
    fn from_values(v: &[f64; POSE_VALUES]) -> Self {
        [v[0], v[1], v[2]]
    }
}

impl<P: PedValue> SceneAcc<P> {
    fn new(time_base: Vec<i64>) -> Self {
        SceneAcc {
            time_base,
            peds: Agents::new(),
            vehs: Agents::new(),
            boxes: Agents::new(),
        }
    }
}

/// One scene of a folder without manifest, as its scan finds it.
#[derive(Default)]
struct ScanScene {
    loc: Location,
    /// Agent ids per table (the frames slot stays empty).
    agents: [HashSet<String>; 4],
    times: BTreeSet<i64>,
    frames: Vec<i64>,
}

/// What the scan of a folder without manifest collects: the scenes in order of first
/// appearance and the row counts.
#[derive(Default)]
struct Scan {
    /// Whether the folder has frames files (then they give the time bases).
    has_frames: bool,
    order: Vec<String>,
    index: HashMap<String, usize>,
    scenes: Vec<ScanScene>,
    counts: Counts,
}

impl Scan {
    /// Adds row `r` (row `row` of its file, in row group `part`) of a batch of table index
    /// `t` with key columns `keys`: its scene, location, agent and time, or frame time
    /// (strictly increasing per scene).
    fn add_row(
        &mut self,
        path: &Path,
        keys: &KeyColumns,
        r: usize,
        row: u64,
        part: (usize, usize),
        t: usize,
    ) -> Result<()> {
        let sid = keys.scene(path, r, row)?;
        let k = match self.index.get(sid) {
            Some(&k) => k,
            None => {
                self.index.insert(sid.to_string(), self.scenes.len());
                self.order.push(sid.to_string());
                self.scenes.push(ScanScene::default());
                self.scenes.len() - 1
            }
        };
        let s = &mut self.scenes[k];
        let ts = keys.time(path, r, row, sid)?;
        let parts = &mut s.loc.parts[t];
        if parts.last() != Some(&part) {
            parts.push(part);
        }
        if t == 2 {
            if let Some(&prev) = s.frames.last()
                && ts <= prev
            {
                return Err(Error::record(
                    path,
                    format!("row {row} (scene {sid:?}, timestamp_us {ts})"),
                    format!(
                        "frame timestamps of a scene must be strictly \
                         increasing, but {ts} follows {prev}{}",
                        if ts == prev { " (duplicate)" } else { "" }
                    ),
                ));
            }
            s.frames.push(ts);
        } else {
            let agent = keys.agent(path, r, row, sid)?;
            if !s.agents[t].contains(agent) {
                s.agents[t].insert(agent.to_string());
            }
            if !self.has_frames {
                s.times.insert(ts);
            }
        }
        Ok(())
    }

    /// The manifest entries and locations of the scanned scenes, and the totals. A scene's
    /// time base is its frames rows, else the union of its timestamps; its shard and row
    /// group are those of its first rows (the shard: the file's position in its table).
    fn into_entries(self, by_table: &FilesByTable) -> (Vec<SceneEntry>, Vec<Location>, Counts) {
        let mut counts = self.counts;
        let position = |fi: usize| -> (usize, usize) {
            for list in by_table {
                if let Some(p) = list.iter().position(|&(f, _)| f == fi) {
                    return (p, 0);
                }
            }
            (0, 0)
        };
        let mut entries = Vec::with_capacity(self.scenes.len());
        let mut locations = Vec::with_capacity(self.scenes.len());
        for (id, s) in self.order.into_iter().zip(self.scenes) {
            let time_base: Vec<i64> = if self.has_frames {
                s.frames
            } else {
                s.times.into_iter().collect()
            };
            let (shard, row_group) = s
                .loc
                .parts
                .iter()
                .find_map(|p| p.first())
                .map(|&(fi, rg)| (position(fi).0, rg))
                .unwrap_or((0, 0));
            counts.pedestrian_tracks += s.agents[0].len() as u64;
            counts.vehicle_tracks += s.agents[1].len() as u64;
            counts.box_tracks += s.agents[3].len() as u64;
            counts.frames += time_base.len() as u64;
            entries.push(SceneEntry {
                id,
                source: "native".into(),
                split: None,
                shard,
                row_group,
                frames: time_base.len(),
                start_us: time_base.first().copied(),
                end_us: time_base.last().copied(),
                frame_rate_hz: frame_rate(&time_base),
                pedestrians: s.agents[0].len(),
                vehicles: s.agents[1].len(),
                box_tracks: s.agents[3].len(),
                events: 0,
                effect_horizon: None,
            });
            locations.push(Location {
                parts: s.loc.parts,
                time_base: Some(time_base),
            });
        }
        (entries, locations, counts)
    }
}

/// The key columns of a batch, as canonical arrays (ids as Utf8, time as Int64).
struct KeyColumns {
    scene: StringArray,
    time: Int64Array,
    agent: Option<StringArray>,
}

impl KeyColumns {
    fn of(path: &Path, batch: &RecordBatch, agent: bool) -> Result<Self> {
        let col = |name: &str| {
            batch
                .column_by_name(name)
                .ok_or_else(|| Error::schema(path, format!("missing column `{name}`")))
        };
        Ok(KeyColumns {
            scene: strings(path, SCENE_ID, col(SCENE_ID)?)?,
            time: int64s(path, TIMESTAMP_US, col(TIMESTAMP_US)?)?,
            agent: if agent {
                Some(strings(path, AGENT_ID, col(AGENT_ID)?)?)
            } else {
                None
            },
        })
    }

    fn scene(&self, path: &Path, r: usize, row: u64) -> Result<&str> {
        if self.scene.is_null(r) {
            return Err(Error::record(
                path,
                format!("row {row}"),
                "scene_id is null",
            ));
        }
        Ok(self.scene.value(r))
    }

    fn time(&self, path: &Path, r: usize, row: u64, sid: &str) -> Result<i64> {
        if self.time.is_null(r) {
            return Err(Error::record(
                path,
                format!("row {row} (scene {sid:?})"),
                "timestamp_us is null",
            ));
        }
        Ok(self.time.value(r))
    }

    fn agent(&self, path: &Path, r: usize, row: u64, sid: &str) -> Result<&str> {
        let a = self.agent.as_ref().expect("agent column");
        if a.is_null(r) {
            return Err(Error::record(
                path,
                format!("row {row} (scene {sid:?})"),
                "agent_id is null",
            ));
        }
        Ok(a.value(r))
    }
}

fn strings(path: &Path, name: &str, a: &ArrayRef) -> Result<StringArray> {
    if a.data_type() == &DataType::Utf8 {
        return Ok(a.as_string::<i32>().clone());
    }
    let c = cast(a, &DataType::Utf8).map_err(|e| fmt_err(path, format!("column `{name}`: {e}")))?;
    Ok(c.as_string::<i32>().clone())
}

fn int64s(path: &Path, name: &str, a: &ArrayRef) -> Result<Int64Array> {
    primitives::<Int64Type>(path, name, a)
}

fn float64s(path: &Path, name: &str, a: &ArrayRef) -> Result<Float64Array> {
    primitives::<Float64Type>(path, name, a)
}

/// Column `a` as an array of `T`, cast when stored as another type (an error names the
/// column when the cast is impossible).
fn primitives<T: arrow::datatypes::ArrowPrimitiveType>(
    path: &Path,
    name: &str,
    a: &ArrayRef,
) -> Result<arrow::array::PrimitiveArray<T>> {
    if a.data_type() == &T::DATA_TYPE {
        return Ok(a.as_primitive::<T>().clone());
    }
    let c = cast(a, &T::DATA_TYPE).map_err(|e| fmt_err(path, format!("column `{name}`: {e}")))?;
    Ok(c.as_primitive::<T>().clone())
}

/// Checks one row's first `n` values (named by `name(k)`): all null → `None` (absent), some
/// null → error naming the first, any NaN/infinite → error naming it.
fn complete_row<const N: usize>(
    n: usize,
    get: impl Fn(usize) -> Option<f64>,
    name: &dyn Fn(usize) -> String,
    path: &Path,
    record: &dyn Fn() -> String,
    what: &str,
) -> Result<Option<[f64; N]>> {
    let mut out = [0.0; N];
    let mut first_null = None;
    let mut nulls = 0;
    for (k, slot) in out[..n].iter_mut().enumerate() {
        match get(k) {
            Some(v) => *slot = v,
            None => {
                nulls += 1;
                first_null.get_or_insert(k);
            }
        }
    }
    if nulls == n {
        return Ok(None);
    }
    if let Some(k) = first_null {
        return Err(Error::record(
            path,
            record(),
            format!(
                "{} is null but {} other value{} of the row {} set: a {what} is either complete \
                 or absent (all values null)",
                name(k),
                n - nulls,
                if n - nulls == 1 { "" } else { "s" },
                if n - nulls == 1 { "is" } else { "are" },
            ),
        ));
    }
    if let Some(k) = out[..n].iter().position(|v| !v.is_finite()) {
        return Err(non_finite(path, record, &name(k), out[k]));
    }
    Ok(Some(out))
}

fn non_finite(path: &Path, record: &dyn Fn() -> String, name: &str, v: f64) -> Error {
    Error::record(
        path,
        record(),
        format!("{name} is {}", if v.is_nan() { "NaN" } else { "infinite" }),
    )
}

/// The joint values of a batch, in either layout.
enum JointData {
    Flat(Vec<Float64Array>),
    /// Values and, per row, the start and length in them (`None` for a null row).
    List {
        values: Float64Array,
        spans: Vec<Option<(usize, usize)>>,
    },
}

fn joint_data(path: &Path, batch: &RecordBatch, cols: &JointColumns) -> Result<JointData> {
    match cols {
        JointColumns::Flat(idx, skeleton) => Ok(JointData::Flat(
            idx.iter()
                .zip(joint_columns(*skeleton))
                .map(|(&i, name)| float64s(path, name, batch.column(i)))
                .collect::<Result<_>>()?,
        )),
        JointColumns::List(i) => {
            let a = batch.column(*i);
            let n = a.len();
            let (values, spans) = match a.data_type() {
                DataType::FixedSizeList(_, size) => {
                    let l = a.as_fixed_size_list();
                    let spans = (0..n)
                        .map(|r| (!l.is_null(r)).then(|| (l.value_offset_at(r), *size as usize)))
                        .collect();
                    (l.values().clone(), spans)
                }
                DataType::List(_) => list_spans(a.as_list::<i32>()),
                DataType::LargeList(_) => list_spans(a.as_list::<i64>()),
                other => {
                    return Err(Error::schema(
                        path,
                        format!("column `{JOINTS_LIST}`: expected a list, found {other}"),
                    ));
                }
            };
            Ok(JointData::List {
                values: float64s(path, JOINTS_LIST, &values)?,
                spans,
            })
        }
    }
}

/// The child values of a variable-size list column and each row's (offset, length), `None`
/// for a null row.
fn list_spans<O: arrow::array::OffsetSizeTrait>(
    l: &arrow::array::GenericListArray<O>,
) -> (ArrayRef, Vec<Option<(usize, usize)>>) {
    let o = l.value_offsets();
    let spans = (0..l.len())
        .map(|r| (!l.is_null(r)).then(|| (o[r].as_usize(), (o[r + 1] - o[r]).as_usize())))
        .collect();
    (l.values().clone(), spans)
}

fn get(a: &Float64Array, i: usize) -> Option<f64> {
    (!a.is_null(i)).then(|| a.value(i))
}

fn record_of(row: u64, sid: &str, agent: &str, ts: i64) -> String {
    format!("row {row} (scene {sid:?}, agent {agent:?}, timestamp_us {ts})")
}

#[allow(clippy::too_many_arguments)]
fn decode_pedestrians<P: PedValue>(
    path: &Path,
    frames_hint: &str,
    layout: &Layout,
    batch: &RecordBatch,
    first_row: u64,
    router: &Router<'_>,
    accs: &mut [SceneAcc<P>],
) -> Result<()> {
    let keys = KeyColumns::of(path, batch, true)?;
    let names = joint_columns(layout.skeleton().unwrap_or_default());
    let joints = joint_data(
        path,
        batch,
        layout.joints.as_ref().expect("pedestrian layout"),
    )?;
    // No null anywhere in the batch's joint columns: skip the per-value null checks.
    let flat_nulls = match &joints {
        JointData::Flat(cols) => cols.iter().any(|c| c.null_count() > 0),
        JointData::List { .. } => true,
    };
    for r in 0..batch.num_rows() {
        let row = first_row + r as u64;
        let sid = keys.scene(path, r, row)?;
        let Some(k) = router.route(path, row, sid)? else {
            continue;
        };
        let agent = keys.agent(path, r, row, sid)?;
        let ts = keys.time(path, r, row, sid)?;
        let record = || record_of(row, sid, agent, ts);
        let values: Option<[f64; POSE_VALUES]> = match &joints {
            JointData::Flat(cols) if !flat_nulls => {
                let mut v = [0.0; POSE_VALUES];
                for (x, col) in v.iter_mut().zip(cols) {
                    *x = col.values()[r];
                }
                if let Some(c) = v[..P::VALUES].iter().position(|x| !x.is_finite()) {
                    return Err(non_finite(
                        path,
                        &record,
                        &format!("column `{}`", names[c]),
                        v[c],
                    ));
                }
                Some(v)
            }
            JointData::Flat(cols) => complete_row(
                P::VALUES,
                |c| get(&cols[c], r),
                &|c| format!("column `{}`", names[c]),
                path,
                &record,
                "pose",
            )?,
            JointData::List { values, spans } => match spans[r] {
                None => None,
                Some((start, len)) => {
                    if len != POSE_VALUES {
                        return Err(Error::record(
                            path,
                            record(),
                            format!(
                                "column `{JOINTS_LIST}` holds {len} values, expected {POSE_VALUES} \
                                 ({NUM_JOINTS} joints × x, y, z)"
                            ),
                        ));
                    }
                    complete_row(
                        P::VALUES,
                        |c| get(values, start + c),
                        &|c| format!("column `{JOINTS_LIST}` value {c} ({})", names[c]),
                        path,
                        &record,
                        "pose",
                    )?
                }
            },
        };
        let acc = &mut accs[k];
        let (a, frame) =
            acc.peds
                .place(&acc.time_base, agent, ts, row, path, &record, frames_hint)?;
        if let Some(v) = values {
            a.slots[frame] = Some(P::from_values(&v));
        }
    }
    Ok(())
}

/// Decodes a batch of a box table: the vehicles, or (`box_only`) the box-only tracks.
#[allow(clippy::too_many_arguments)]
fn decode_boxes<P>(
    path: &Path,
    frames_hint: &str,
    layout: &Layout,
    batch: &RecordBatch,
    first_row: u64,
    router: &Router<'_>,
    accs: &mut [SceneAcc<P>],
    box_only: bool,
) -> Result<()> {
    let keys = KeyColumns::of(path, batch, true)?;
    let category = layout
        .category
        .map(|i| strings(path, super::schema::CATEGORY, batch.column(i)))
        .transpose()?;
    let boxes = layout.boxes.expect("vehicle layout");
    let cols: Vec<Float64Array> = boxes
        .iter()
        .zip(BOX_COLUMNS)
        .map(|(&i, name)| float64s(path, name, batch.column(i)))
        .collect::<Result<_>>()?;
    for r in 0..batch.num_rows() {
        let row = first_row + r as u64;
        let sid = keys.scene(path, r, row)?;
        let Some(k) = router.route(path, row, sid)? else {
            continue;
        };
        let agent = keys.agent(path, r, row, sid)?;
        let ts = keys.time(path, r, row, sid)?;
        let record = || record_of(row, sid, agent, ts);
        let values: Option<[f64; 7]> = complete_row(
            7,
            |c| get(&cols[c], r),
            &|c| format!("column `{}`", BOX_COLUMNS[c]),
            path,
            &record,
            "box",
        )?;
        if let Some(v) = &values
            && let Some(c) = (3..6).find(|&c| v[c] < 0.0)
        {
            return Err(Error::record(
                path,
                record(),
                format!("column `{}` is negative ({})", BOX_COLUMNS[c], v[c]),
            ));
        }
        let cat = category
            .as_ref()
            .and_then(|c| (!c.is_null(r)).then(|| c.value(r)));
        let acc = &mut accs[k];
        let agents = if box_only {
            &mut acc.boxes
        } else {
            &mut acc.vehs
        };
        let (a, frame) =
            agents.place(&acc.time_base, agent, ts, row, path, &record, frames_hint)?;
        if let Some(cat) = cat {
            match &a.category {
                None => a.category = Some(cat.to_string()),
                Some(prev) if prev != cat => {
                    return Err(Error::record(
                        path,
                        record(),
                        format!(
                            "category {cat:?} differs from this agent's earlier rows ({prev:?}); \
                             a track has one category"
                        ),
                    ));
                }
                Some(_) => {}
            }
        }
        if let Some(v) = values {
            a.slots[frame] = Some(VehicleBox {
                center: [v[0], v[1], v[2]],
                length: v[3],
                width: v[4],
                height: v[5],
                heading: v[6],
            });
        }
    }
    Ok(())
}

/// The manifest's totals and rates against its own scene entries (an edited count or
/// rate was accepted): the scene, track and frame counts are the entries' sums, each
/// entry's time span and rate fit its frame count, and the nominal rate is theirs.
fn check_manifest_totals(m: &Manifest) -> std::result::Result<(), String> {
    let c = &m.counts;
    let sum = |f: fn(&SceneEntry) -> usize| -> u64 { m.scenes.iter().map(|s| f(s) as u64).sum() };
    for (name, recorded, entries) in [
        ("scenes", c.scenes, m.scenes.len() as u64),
        (
            "pedestrian_tracks",
            c.pedestrian_tracks,
            sum(|s| s.pedestrians),
        ),
        ("vehicle_tracks", c.vehicle_tracks, sum(|s| s.vehicles)),
        ("box_tracks", c.box_tracks, sum(|s| s.box_tracks)),
        ("frames", c.frames, sum(|s| s.frames)),
    ] {
        if recorded != entries {
            return Err(format!(
                "counts.{name} is {recorded}, but the scene entries add up to {entries}"
            ));
        }
    }
    for s in &m.scenes {
        let span_ok = match (s.frames, s.start_us, s.end_us) {
            (0, None, None) => true,
            (n, Some(a), Some(b)) if n > 0 => a <= b && (n > 1 || a == b),
            _ => false,
        };
        let rate_ok = match s.frame_rate_hz {
            None => s.frames < 2,
            Some(r) => r.is_finite() && r > 0.0 && s.frames >= 2,
        };
        if !span_ok || !rate_ok {
            return Err(format!(
                "scene {:?}: {} frames do not fit its start {:?}, end {:?} and rate {:?}",
                s.id, s.frames, s.start_us, s.end_us, s.frame_rate_hz
            ));
        }
    }
    let nominal =
        super::manifest::nominal_frame_rate(m.scenes.iter().filter_map(|s| s.frame_rate_hz));
    if nominal != m.frame_rate_hz {
        return Err(format!(
            "frame_rate_hz is {:?}, but the scenes' rates give {nominal:?}",
            m.frame_rate_hz
        ));
    }
    Ok(())
}

/// Whether a manifest's data file path names a file inside the set's folder.
fn inside_set(rel: &str) -> bool {
    use std::path::Component;
    let p = Path::new(rel);
    !rel.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)))
}

/// Checks that every column chunk the footer of the Parquet file `path` declares lies inside
/// the file: the parquet crate asserts this (a panic) where a damaged footer gives a negative
/// offset or size, and reads past the end where it is too large.
pub(crate) fn check_column_chunks(
    path: &Path,
    file: &File,
    meta: &parquet::file::metadata::ParquetMetaData,
) -> Result<()> {
    let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    for (g, group) in meta.row_groups().iter().enumerate() {
        for (c, col) in group.columns().iter().enumerate() {
            let start = col
                .dictionary_page_offset()
                .unwrap_or(col.data_page_offset());
            let size = col.compressed_size();
            let end = start.checked_add(size);
            let inside = start >= 0
                && size >= 0
                && end.is_some_and(|e| u64::try_from(e).is_ok_and(|e| e <= len));
            if !inside {
                return Err(fmt_err(
                    path,
                    format!(
                        "row group {g}, column {c} ({}): the footer places {size} bytes at \
                         offset {start}, outside the file's {len} bytes (a damaged file)",
                        col.column_path()
                    ),
                ));
            }
        }
    }
    Ok(())
}
