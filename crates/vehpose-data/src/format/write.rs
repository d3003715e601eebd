//! Writing a scene set: shards written in parallel into a hidden staging folder beside the
//! target, then the manifest, then one rename into place — so a reader never sees a
//! partial set, and a failed or abandoned write leaves nothing behind.

use super::interactions;
use super::manifest::{Counts, MANIFEST_FILE, Manifest, SceneEntry, ShardFiles, content_hash};
use super::schema::{
    BOX_TRACK_SCHEMA, FRAME_SCHEMA, POSE_VALUES, Table, VEHICLE_SCHEMA, pedestrian_schema,
};
use crate::error::{Error, Result};
use crate::geometry::VehicleBox;
use crate::scene::Scene;
use crate::skeleton::{NUM_JOINTS, Skeleton};
use crate::staging::{OutputKind, StagedDir};
use arrow::array::{ArrayRef, Float64Array, Int64Array, StringArray, StringBuilder};
use arrow::datatypes::SchemaRef;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_writer::{ArrowRowGroupWriterFactory, compute_leaves};
use parquet::basic::{Compression, Encoding};
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::ColumnPath;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashSet};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::Mutex;

/// The Parquet `created_by` of every file: fixed, so the bytes depend on the data alone.
pub const CREATED_BY: &str = "vehpose-scenes 1";

/// Options of [`SceneSetWriter`] and [`write_scenes`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriteOptions {
    /// Scenes per shard file triple ([`write_scenes`] only; default 16). Shards are the unit
    /// of parallel writing.
    pub scenes_per_shard: usize,
    /// Replace an existing scene set at the target (default `false`: a non-empty target is
    /// an error). A non-empty folder without `manifest.json` is never replaced.
    pub overwrite: bool,
    /// The joint layout of the scenes' poses (default: the SPEC §1 skeleton): it names the
    /// pedestrians table's columns and is recorded in the manifest.
    pub skeleton: Skeleton,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            scenes_per_shard: 16,
            overwrite: false,
            skeleton: Skeleton::Mrt,
        }
    }
}

/// What one written shard contributes to the manifest.
#[derive(Debug)]
struct ShardRecord {
    files: ShardFiles,
    scenes: Vec<SceneEntry>,
    counts: Counts,
}

/// A scene set folder: its manifest and the tables' shard folders.
pub const SCENE_SET: OutputKind = OutputKind {
    name: "scene set",
    marker: MANIFEST_FILE,
    entries: &[
        MANIFEST_FILE,
        "pedestrians",
        "vehicles",
        "frames",
        "box_tracks",
        interactions::EVENTS,
        interactions::VEHICLE_EFFECTS,
    ],
};

/// Writes a scene set shard by shard (shards may be written concurrently from several
/// threads), then [`finish`](Self::finish) publishes it atomically. Dropping the writer
/// without `finish` removes everything it wrote.
#[derive(Debug)]
pub struct SceneSetWriter {
    staged: StagedDir,
    /// Shard index → record; `None` while the shard is being written.
    shards: Mutex<BTreeMap<usize, Option<ShardRecord>>>,
    skeleton: Skeleton,
}

impl SceneSetWriter {
    /// Starts a scene set at `dir`: checks `dir` (absent, empty, or — with `opts.overwrite`
    /// — an existing scene set) and creates the staging folder `.<name>.staging-<pid>-<n>`
    /// beside it.
    pub fn create(dir: &Path, opts: WriteOptions) -> Result<Self> {
        let staged = StagedDir::create(dir, opts.overwrite, &SCENE_SET)?;
        // The box-tracks folder is made by the first shard that has such tracks.
        for t in [Table::Pedestrians, Table::Vehicles, Table::Frames] {
            let sub = staged.path().join(t.name());
            std::fs::create_dir_all(&sub).map_err(|e| Error::io(&sub, e))?;
        }
        Ok(SceneSetWriter {
            staged,
            shards: Mutex::new(BTreeMap::new()),
            skeleton: opts.skeleton,
        })
    }

    /// Writes shard `index` (its three files) from `scenes`, one row group per scene, after
    /// validating every scene. Safe to call concurrently for different indices; each index
    /// once.
    pub fn write_shard(&self, index: usize, scenes: &[Scene]) -> Result<()> {
        for s in scenes {
            check_scene(s)?;
        }
        let mut ids = HashSet::new();
        if let Some(s) = scenes.iter().find(|s| !ids.insert(s.id.as_str())) {
            return Err(Error::Scene {
                scene: s.id.clone(),
                message: format!("scene id appears twice in shard {index}"),
            });
        }
        {
            let mut shards = self.shards.lock().expect("shard table lock");
            if shards.contains_key(&index) {
                return Err(Error::Invalid(format!("shard {index} is written twice")));
            }
            shards.insert(index, None);
        }
        let result = write_shard_files(self.staged.path(), index, scenes, self.skeleton);
        let mut shards = self.shards.lock().expect("shard table lock");
        match result {
            Ok(record) => {
                shards.insert(index, Some(record));
                Ok(())
            }
            Err(e) => {
                shards.remove(&index);
                for t in Table::ALL {
                    let _ = std::fs::remove_file(self.staged.path().join(shard_file(t, index)));
                }
                Err(e)
            }
        }
    }

    /// Checks that shards `0..n` were all written and scene ids are unique, writes and syncs
    /// `manifest.json` (with the content hash), and renames the staging folder to the
    /// target. With `overwrite`, an existing folder is first renamed aside, then removed.
    pub fn finish(self) -> Result<Manifest> {
        let shards = std::mem::take(&mut *self.shards.lock().expect("shard table lock"));
        let mut files = Vec::with_capacity(shards.len());
        let mut scenes = Vec::new();
        let mut counts = Counts::default();
        for (expected, (index, record)) in shards.into_iter().enumerate() {
            if index != expected {
                return Err(Error::Invalid(format!(
                    "shard {expected} was not written (shards 0..={index} expected)"
                )));
            }
            let record = record
                .ok_or_else(|| Error::Invalid(format!("shard {index} is still being written")))?;
            files.push(record.files);
            scenes.extend(record.scenes);
            counts.add(&record.counts);
        }
        let mut ids = HashSet::new();
        if let Some(s) = scenes.iter().find(|s| !ids.insert(s.id.as_str())) {
            return Err(Error::Scene {
                scene: s.id.clone(),
                message: "scene id appears twice in the set".into(),
            });
        }
        let hash = content_hash(self.staged.path(), files.iter().flat_map(ShardFiles::iter))?;
        let manifest = Manifest::new(files, scenes, counts, hash, self.skeleton);
        let mpath = self.staged.path().join(MANIFEST_FILE);
        write_synced(&mpath, &manifest.to_json_bytes())?;
        self.staged.publish()?;
        Ok(manifest)
    }
}

/// Writes `scenes` as a scene set at `dir`: `opts.scenes_per_shard` scenes per shard, shards
/// written in parallel (rayon). On any error nothing is left at `dir`.
pub fn write_scenes(dir: &Path, scenes: &[Scene], opts: WriteOptions) -> Result<Manifest> {
    if opts.scenes_per_shard == 0 {
        return Err(Error::Invalid("scenes_per_shard must be at least 1".into()));
    }
    let per = opts.scenes_per_shard;
    let writer = SceneSetWriter::create(dir, opts)?;
    scenes
        .par_chunks(per)
        .enumerate()
        .try_for_each(|(i, chunk)| writer.write_shard(i, chunk))?;
    writer.finish()
}

/// The invariants a scene must meet to be written: [`Scene::validate`], and every track
/// present in at least one frame (a track without a present frame has no row, so it could
/// not be read back: rejected rather than silently dropped).
fn check_scene(scene: &Scene) -> Result<()> {
    scene.validate().map_err(|d| Error::Scene {
        scene: scene.id.clone(),
        message: d.to_string(),
    })?;
    let empty = |what: &str, id: &str| Error::Scene {
        scene: scene.id.clone(),
        message: format!(
            "{what} track {id:?} is not present in any frame; such a track has no row in the \
             files and cannot be stored (drop it first)"
        ),
    };
    if let Some(t) = scene
        .pedestrians
        .iter()
        .find(|t| t.poses.iter().all(Option::is_none))
    {
        return Err(empty("pedestrian", &t.id));
    }
    if let Some(t) = scene
        .vehicles
        .iter()
        .find(|t| t.boxes.iter().all(Option::is_none))
    {
        return Err(empty("vehicle", &t.id));
    }
    if let Some(t) = scene
        .box_tracks
        .iter()
        .find(|t| t.boxes.iter().all(Option::is_none))
    {
        return Err(empty("box-only", &t.id));
    }
    Ok(())
}

/// The relative path of a shard's file for `table`.
pub(crate) fn shard_file(table: Table, index: usize) -> String {
    format!("{}/part-{index:05}.parquet", table.name())
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let mut f = File::create(path).map_err(|e| Error::io(path, e))?;
    f.write_all(bytes).map_err(|e| Error::io(path, e))?;
    f.sync_all().map_err(|e| Error::io(path, e))
}

/// Writer properties of a table: fixed `created_by`; dictionary encoding for the string
/// ids (few distinct values), none for coordinates (nearly all distinct); timestamps
/// delta-encoded (runs of constant steps per agent); floats `BYTE_STREAM_SPLIT` +
/// [`COMPRESSION`]; chunk-level statistics only (page statistics cost write time and no
/// reader here uses them).
fn writer_properties(schema: &SchemaRef) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_created_by(CREATED_BY.to_string())
        .set_writer_version(WriterVersion::PARQUET_1_0)
        .set_compression(COMPRESSION)
        .set_dictionary_enabled(true)
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_max_row_group_row_count(None);
    for f in schema.fields() {
        let col = ColumnPath::from(f.name().as_str());
        match f.data_type() {
            arrow::datatypes::DataType::Float64 => {
                b = b
                    .set_column_dictionary_enabled(col.clone(), false)
                    .set_column_encoding(col, FLOAT_ENCODING);
            }
            arrow::datatypes::DataType::Int64 => {
                b = b
                    .set_column_dictionary_enabled(col.clone(), false)
                    .set_column_encoding(col, Encoding::DELTA_BINARY_PACKED);
            }
            _ => {}
        }
    }
    b.build()
}

/// Compression of every column (see the module docs for the measurements).
pub const COMPRESSION: Compression = Compression::SNAPPY;
/// Encoding of the coordinate columns.
const FLOAT_ENCODING: Encoding = Encoding::BYTE_STREAM_SPLIT;

/// One Parquet file being written row group by row group, through the low-level writer so
/// that a scene with no rows still gets its (empty) row group and row group `i` is scene
/// `i` in all three files.
struct TableWriter {
    path: PathBuf,
    schema: SchemaRef,
    writer: SerializedFileWriter<File>,
    factory: ArrowRowGroupWriterFactory,
    row_groups: usize,
}

impl TableWriter {
    fn create(path: PathBuf, schema: &SchemaRef) -> Result<Self> {
        let file = File::create(&path).map_err(|e| Error::io(&path, e))?;
        let props = writer_properties(schema);
        let fmt = |e: parquet::errors::ParquetError| Error::Format {
            path: path.clone(),
            message: e.to_string(),
        };
        let (writer, factory) = ArrowWriter::try_new(file, schema.clone(), Some(props))
            .and_then(ArrowWriter::into_serialized_writer)
            .map_err(fmt)?;
        Ok(TableWriter {
            path,
            schema: schema.clone(),
            writer,
            factory,
            row_groups: 0,
        })
    }

    fn fmt_err(&self, e: parquet::errors::ParquetError) -> Error {
        Error::Format {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    /// Appends one row group made of `columns` (in schema order).
    fn write_row_group(&mut self, columns: &[ArrayRef]) -> Result<()> {
        let mut writers = self
            .factory
            .create_column_writers(self.row_groups)
            .map_err(|e| self.fmt_err(e))?;
        {
            let mut it = writers.iter_mut();
            for (field, array) in self.schema.fields().iter().zip(columns) {
                for leaf in compute_leaves(field, array).map_err(|e| self.fmt_err(e))? {
                    let w = it.next().expect("one writer per leaf");
                    w.write(&leaf).map_err(|e| self.fmt_err(e))?;
                }
            }
        }
        let mut chunks = Vec::with_capacity(writers.len());
        for w in writers {
            chunks.push(w.close().map_err(|e| self.fmt_err(e))?);
        }
        let path = &self.path;
        let fmt = |e: parquet::errors::ParquetError| Error::Format {
            path: path.clone(),
            message: e.to_string(),
        };
        let mut rg = self.writer.next_row_group().map_err(fmt)?;
        for c in chunks {
            c.append_to_row_group(&mut rg).map_err(fmt)?;
        }
        rg.close().map_err(fmt)?;
        self.row_groups += 1;
        Ok(())
    }

    /// Writes the footer and syncs the file to disk.
    fn finish(mut self) -> Result<()> {
        self.writer.finish().map_err(|e| self.fmt_err(e))?;
        self.writer
            .inner()
            .sync_all()
            .map_err(|e| Error::io(&self.path, e))
    }
}

fn write_shard_files(
    staging: &Path,
    index: usize,
    scenes: &[Scene],
    skeleton: Skeleton,
) -> Result<ShardRecord> {
    let with_boxes = scenes.iter().any(|s| !s.box_tracks.is_empty());
    let with_events = scenes.iter().any(|s| !s.interactions.events.is_empty());
    let with_effects = scenes.iter().any(|s| s.interactions.effects.is_some());
    let part = |name: &str| format!("{name}/part-{index:05}.parquet");
    let files = ShardFiles {
        pedestrians: Some(shard_file(Table::Pedestrians, index)),
        vehicles: Some(shard_file(Table::Vehicles, index)),
        frames: Some(shard_file(Table::Frames, index)),
        box_tracks: with_boxes.then(|| shard_file(Table::BoxTracks, index)),
        events: with_events.then(|| part(interactions::EVENTS)),
        vehicle_effects: with_effects.then(|| part(interactions::VEHICLE_EFFECTS)),
    };
    let open = |rel: &Option<String>, schema: &SchemaRef| {
        TableWriter::create(staging.join(rel.as_deref().expect("native shard")), schema)
    };
    let mut peds = open(&files.pedestrians, &pedestrian_schema(skeleton))?;
    let mut vehs = open(&files.vehicles, &VEHICLE_SCHEMA)?;
    let mut frames = open(&files.frames, &FRAME_SCHEMA)?;
    let mut boxes = match &files.box_tracks {
        Some(_) => {
            let sub = staging.join(Table::BoxTracks.name());
            std::fs::create_dir_all(&sub).map_err(|e| Error::io(&sub, e))?;
            Some(open(&files.box_tracks, &BOX_TRACK_SCHEMA)?)
        }
        None => None,
    };
    let optional = |rel: &Option<String>, schema: &SchemaRef| -> Result<Option<TableWriter>> {
        let Some(rel) = rel else { return Ok(None) };
        let path = staging.join(rel);
        let sub = path.parent().expect("in a folder");
        std::fs::create_dir_all(sub).map_err(|e| Error::io(sub, e))?;
        TableWriter::create(path, schema).map(Some)
    };
    let mut events = optional(&files.events, &interactions::EVENT_SCHEMA)?;
    let mut effects = optional(&files.vehicle_effects, &interactions::EFFECT_SCHEMA)?;
    let mut entries = Vec::with_capacity(scenes.len());
    let mut counts = Counts::default();
    for (rg, scene) in scenes.iter().enumerate() {
        let (cols, ped_rows) = pedestrian_columns(scene);
        peds.write_row_group(&cols)?;
        drop(cols);
        let tracks = scene.vehicles.iter();
        let (cols, veh_rows) = box_columns(scene, tracks.map(|t| (&t.id, &t.category, &t.boxes)));
        vehs.write_row_group(&cols)?;
        if let Some(w) = &mut boxes {
            let tracks = scene.box_tracks.iter();
            let (cols, rows) = box_columns(scene, tracks.map(|t| (&t.id, &t.category, &t.boxes)));
            w.write_row_group(&cols)?;
            counts.box_rows += rows as u64;
        }
        if let Some(w) = &mut events {
            w.write_row_group(&interactions::event_columns(scene))?;
        }
        if let Some(w) = &mut effects {
            w.write_row_group(&interactions::effect_columns(scene))?;
        }
        frames.write_row_group(&[
            repeat_str(&scene.id, scene.num_frames()),
            Arc::new(Int64Array::from(scene.timestamps_us.clone())),
        ])?;
        counts.pedestrian_tracks += scene.pedestrians.len() as u64;
        counts.vehicle_tracks += scene.vehicles.len() as u64;
        counts.box_tracks += scene.box_tracks.len() as u64;
        counts.pedestrian_rows += ped_rows as u64;
        counts.vehicle_rows += veh_rows as u64;
        counts.frames += scene.num_frames() as u64;
        entries.push(SceneEntry {
            id: scene.id.clone(),
            source: scene.source.clone(),
            split: scene.split,
            shard: index,
            row_group: rg,
            frames: scene.num_frames(),
            start_us: scene.timestamps_us.first().copied(),
            end_us: scene.timestamps_us.last().copied(),
            frame_rate_hz: scene.frame_rate_hz(),
            pedestrians: scene.pedestrians.len(),
            vehicles: scene.vehicles.len(),
            box_tracks: scene.box_tracks.len(),
            events: scene.interactions.events.len(),
            effect_horizon: scene.interactions.effects.as_ref().map(|e| e.horizon),
        });
    }
    for w in [events, effects].into_iter().flatten() {
        w.finish()?;
    }
    peds.finish()?;
    vehs.finish()?;
    frames.finish()?;
    if let Some(w) = boxes {
        w.finish()?;
    }
    Ok(ShardRecord {
        files,
        scenes: entries,
        counts,
    })
}

fn repeat_str(s: &str, n: usize) -> ArrayRef {
    let mut b = StringBuilder::with_capacity(n, n * s.len());
    for _ in 0..n {
        b.append_value(s);
    }
    Arc::new(b.finish())
}

/// The pedestrians table's columns for one scene: tracks in scene order, each in time
/// order, one row per present pose.
fn pedestrian_columns(scene: &Scene) -> (Vec<ArrayRef>, usize) {
    let rows: usize = scene
        .pedestrians
        .iter()
        .map(|t| t.poses.iter().filter(|p| p.is_some()).count())
        .sum();
    let mut ts = Vec::with_capacity(rows);
    let mut agent = StringBuilder::with_capacity(rows, rows * 8);
    let mut coords: Vec<Vec<f64>> = (0..POSE_VALUES).map(|_| Vec::with_capacity(rows)).collect();
    for track in &scene.pedestrians {
        for (f, pose) in track.poses.iter().enumerate() {
            if let Some(pose) = pose {
                ts.push(scene.timestamps_us[f]);
                agent.append_value(&track.id);
                for j in 0..NUM_JOINTS {
                    for a in 0..3 {
                        coords[j * 3 + a].push(pose[j][a]);
                    }
                }
            }
        }
    }
    let mut cols: Vec<ArrayRef> = vec![
        repeat_str(&scene.id, rows),
        Arc::new(Int64Array::from(ts)),
        Arc::new(agent.finish()),
    ];
    cols.extend(
        coords
            .into_iter()
            .map(|c| Arc::new(Float64Array::from(c)) as ArrayRef),
    );
    (cols, rows)
}

/// The columns of a box table (vehicles or box-only tracks) for one scene's `tracks`
/// (id, category, boxes), ordered like the pedestrians'.
fn box_columns<'a>(
    scene: &Scene,
    tracks: impl Iterator<Item = (&'a String, &'a Option<String>, &'a Vec<Option<VehicleBox>>)> + Clone,
) -> (Vec<ArrayRef>, usize) {
    let rows: usize = tracks
        .clone()
        .map(|t| t.2.iter().filter(|b| b.is_some()).count())
        .sum();
    let mut ts = Vec::with_capacity(rows);
    let mut agent = StringBuilder::with_capacity(rows, rows * 8);
    let mut category: Vec<Option<&str>> = Vec::with_capacity(rows);
    let mut vals: [Vec<f64>; 7] = std::array::from_fn(|_| Vec::with_capacity(rows));
    for (id, cat, boxes) in tracks {
        for (f, b) in boxes.iter().enumerate() {
            if let Some(b) = b {
                ts.push(scene.timestamps_us[f]);
                agent.append_value(id);
                category.push(cat.as_deref());
                let v = [
                    b.center[0],
                    b.center[1],
                    b.center[2],
                    b.length,
                    b.width,
                    b.height,
                    b.heading,
                ];
                for (col, x) in vals.iter_mut().zip(v) {
                    col.push(x);
                }
            }
        }
    }
    let mut cols: Vec<ArrayRef> = vec![
        repeat_str(&scene.id, rows),
        Arc::new(Int64Array::from(ts)),
        Arc::new(agent.finish()),
        Arc::new(StringArray::from(category)),
    ];
    cols.extend(
        vals.into_iter()
            .map(|c| Arc::new(Float64Array::from(c)) as ArrayRef),
    );
    (cols, rows)
}
