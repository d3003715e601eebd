//! The native scene format: a folder of Parquet tables plus a JSON manifest — lossless
//! (every `f64` bit and every absent frame survives), validated on read, written atomically.
//!
//! # Layout of a scene set folder `DIR`
//!
//! - `DIR/manifest.json` — see [`Manifest`]: format name and version, nominal frame rate,
//!   counts, `content_hash` (`sha256:` of the data files' bytes in manifest order), the
//!   shards' files and one [`SceneEntry`] per scene (id, source, split, shard, row group,
//!   frames, first/last timestamp, frame rate, track counts). Nothing non-deterministic
//!   (no creation time): the same scenes give byte-identical files.
//! - `DIR/pedestrians/part-NNNNN.parquet` — `scene_id` (Utf8), `timestamp_us` (Int64),
//!   `agent_id` (Utf8), then 45 Float64 columns `<joint>_<axis>` (joints in
//!   [`JOINT_NAMES`](crate::JOINT_NAMES) order, axes x, y, z). One row per *present*
//!   (pedestrian, frame); an absent pose has no row.
//! - `DIR/vehicles/part-NNNNN.parquet` — `scene_id`, `timestamp_us`, `agent_id`, `category`
//!   (Utf8, nullable), `center_x`, `center_y`, `center_z`, `length`, `width`, `height`,
//!   `heading` (Float64). One row per present box.
//! - `DIR/frames/part-NNNNN.parquet` — `scene_id`, `timestamp_us`: each scene's full time
//!   base, so frames where no agent is present survive the round trip.
//! - `DIR/box_tracks/part-NNNNN.parquet` (optional) — road users known only by a box, no
//!   skeleton ([`BoxTrack`](crate::BoxTrack): the pedestrians and cyclists of a real
//!   driving log): the vehicles table's columns, `category` `pedestrian` or `cyclist`.
//!   Written only for a shard with such tracks; a shard without the file (every set written
//!   before the table existed) has none. It comes last in the hash order, so older sets'
//!   hashes are unchanged; the manifest's `box_tracks` counts are left out when zero.
//!
//! Each shard's three files hold the same whole scenes, **one row group per scene** (also
//! for a scene without rows in a table: its row group is empty), so row group `i` is scene
//! `i` of the shard in all three and one scene can be read alone. Rows are ordered by track
//! (the order of the [`Scene`](crate::Scene)'s `pedestrians`/`vehicles`), then time, so
//! `read(write(scene)) == scene` exactly.
//!
//! A track that is not present in any frame has no row and cannot be represented: the writer
//! **rejects** it ([`Error::Scene`](crate::Error::Scene)) rather than silently dropping it.
//! The writer also runs [`Scene::validate`](crate::Scene::validate) on every scene before
//! writing anything.
//!
//! # Writer settings (and why)
//!
//! - Compression [`COMPRESSION`] (Snappy); coordinates `BYTE_STREAM_SPLIT`, no dictionary
//!   (nearly every value is distinct); string ids dictionary-encoded (few distinct values);
//!   timestamps `DELTA_BINARY_PACKED` (constant steps per track); chunk-level statistics
//!   only; a fixed `created_by` ([`CREATED_BY`]) so the bytes depend on the data alone.
//! - Measured (with a temporary codec switch, since removed) on the 2-core development
//!   machine (dev profile, dependencies at opt-level 2): 1.48 M pedestrian rows + 1.1 M
//!   vehicle rows of smooth walking/driving motion written as 47 shards on 2 threads,
//!   process CPU seconds (`tests/format_perf.rs`, `codec_cpu_cost`). Read CPU includes the
//!   hash check; only the chosen row was measured after a ~15 % read-path speed-up:
//!
//!   | compression / float encoding | write CPU | pedestrians | vehicles | read CPU |
//!   | --- | --- | --- | --- | --- |
//!   | none / PLAIN | 2.8–3.2 s | 516 MiB | 62.4 MiB | 3.8–3.9 s |
//!   | none / BYTE_STREAM_SPLIT | 3.1–3.2 s | 516 MiB | 62.4 MiB | 4.1–4.5 s |
//!   | snappy / PLAIN | 3.0 s | 474 MiB | 7.5 MiB | 3.5 s |
//!   | **snappy / BYTE_STREAM_SPLIT** | 3.4–3.9 s | **352 MiB** | 6.7 MiB | 3.5 s |
//!   | zstd(1) / PLAIN | 4.8–5.1 s | 364 MiB | 3.8 MiB | 4.9–5.4 s |
//!   | zstd(1) / BYTE_STREAM_SPLIT | 5.2–5.4 s | 293 MiB | 3.9 MiB | 5.1–5.8 s |
//!
//!   Snappy + byte-stream-split is a third smaller than uncompressed for ~10 % more write
//!   CPU; zstd(1) saves another 17 % for ~50 % more CPU on write and read. Page-level
//!   statistics added ~5 % write CPU for nothing a reader here uses. End to end, 5.93 M
//!   pedestrian + 4.5 M vehicle rows were generated and written in 34 s wall on a machine
//!   loaded by other builds (load average 6.5 on 2 cores; the writing ≈ 14 s CPU), plus
//!   2.8 s for `finish` (hashing 1.4 GiB, manifest, rename).
//!
//! # Atomicity
//!
//! [`SceneSetWriter`] writes into a hidden sibling folder `.<name>.staging-<pid>-<n>`,
//! `finish` writes the manifest last and renames the folder into place (with `overwrite`,
//! the old folder is renamed aside first and removed after). Dropping an unfinished writer
//! (an error path) removes the staging folder: there is never a partial set at `DIR`.
//!
//! # Reading
//!
//! [`SceneSet::open`] reads the manifest and checks the content hash (an error if a file
//! changed since it was written); [`SceneSet::read_scene`] reads one scene's row groups and
//! checks every row. It also opens folders *without* a manifest (`pedestrians.parquet`,
//! `vehicles.parquet`, optional `frames.parquet`, or the shard folders), as a user converting
//! their own data would write, and accepts Float32 values, large/view/dictionary strings,
//! integer ids and a single `joints` list column of 45 values instead of the 45 columns.
//! Errors name the file, the row (index in the file, scene, agent, timestamp) and the
//! problem: missing file, missing column or wrong type (expected vs found), a wrong joint
//! count, NaN/infinite values, partially-null poses or boxes (an all-null row reads as
//! absent), timestamps not strictly increasing per (scene, agent), timestamps not in the
//! frames table, and content hash mismatches.

pub mod interactions;
mod manifest;
pub(crate) mod read;
mod schema;
mod write;

pub use manifest::{
    Counts, FORMAT_NAME, FORMAT_VERSION, MANIFEST_FILE, Manifest, SceneEntry, ShardFiles,
};
pub use read::{OpenOptions, SceneSet};
pub use schema::{
    AGENT_ID, BOX_COLUMNS, BOX_TRACK_SCHEMA, CATEGORY, FRAME_SCHEMA, JOINT_COLUMNS, JOINTS_LIST,
    PEDESTRIAN_SCHEMA, POSE_VALUES, SCENE_ID, TIMESTAMP_US, Table, VEHICLE_SCHEMA, joint_columns,
    pedestrian_schema,
};
pub use write::{COMPRESSION, CREATED_BY, SceneSetWriter, WriteOptions, write_scenes};
