//! The `manifest.json` of a scene set: what is in the set, where each scene lives, and a
//! hash of the data files, so a reader can find one scene without scanning and can tell
//! whether a file changed since it was written.

use crate::error::{Error, Result};
use crate::scene::Split;
use crate::skeleton::Skeleton;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::Path;

/// The `format` value of every native manifest.
pub const FORMAT_NAME: &str = "vehpose-scenes";
/// The manifest version this code writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// File name of the manifest inside a scene set folder.
pub const MANIFEST_FILE: &str = "manifest.json";

/// Totals over a scene set.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Default)]
pub struct Counts {
    /// Number of scenes.
    pub scenes: u64,
    /// Pedestrian tracks over all scenes.
    pub pedestrian_tracks: u64,
    /// Vehicle tracks over all scenes.
    pub vehicle_tracks: u64,
    /// Rows of the pedestrians table(s): present (pedestrian, frame) poses in a native set.
    pub pedestrian_rows: u64,
    /// Rows of the vehicles table(s): present (vehicle, frame) boxes in a native set.
    pub vehicle_rows: u64,
    /// Time-base frames over all scenes.
    pub frames: u64,
    /// Box-only tracks (pedestrians and cyclists without a skeleton) over all scenes; left
    /// out of the JSON when zero.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub box_tracks: u64,
    /// Rows of the box-only tracks table(s); left out of the JSON when zero.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub box_rows: u64,
}

fn is_zero<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

impl Counts {
    /// Adds `other` into `self`.
    pub(crate) fn add(&mut self, other: &Counts) {
        self.scenes += other.scenes;
        self.pedestrian_tracks += other.pedestrian_tracks;
        self.vehicle_tracks += other.vehicle_tracks;
        self.pedestrian_rows += other.pedestrian_rows;
        self.vehicle_rows += other.vehicle_rows;
        self.frames += other.frames;
        self.box_tracks += other.box_tracks;
        self.box_rows += other.box_rows;
    }
}

/// The data files of one shard, relative to the set folder, `/`-separated.
///
/// A native set always has all three; a set opened without a manifest (see
/// [`SceneSet::open`](super::SceneSet::open)) may lack some, which are then `None` and left
/// out of the JSON.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Default)]
pub struct ShardFiles {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pedestrians: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicles: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<String>,
    /// Box-only tracks: only in shards that have some (optional in native sets too).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_tracks: Option<String>,
    /// Interaction events ([`crate::interactions`]): only in shards that have some.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub events: Option<String>,
    /// Vehicle effects ([`crate::interactions`]): only in shards whose scenes have them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle_effects: Option<String>,
}

impl ShardFiles {
    /// The files in manifest (hash) order: pedestrians, vehicles, frames, box tracks,
    /// events, vehicle effects (the last three only where present, so older sets hash as
    /// before).
    pub fn iter(&self) -> impl Iterator<Item = &str> {
        self.by_table()
            .into_iter()
            .chain([&self.events, &self.vehicle_effects])
            .filter_map(|f| f.as_deref())
    }

    /// The files in [`Table::ALL`](super::Table::ALL) order.
    pub fn by_table(&self) -> [&Option<String>; 4] {
        [
            &self.pedestrians,
            &self.vehicles,
            &self.frames,
            &self.box_tracks,
        ]
    }
}

/// One scene of the set: its metadata and where its rows are.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct SceneEntry {
    /// The scene id (unique in the set).
    pub id: String,
    /// Where the scene came from (`synthetic`, `waymo-v2`, ...; `native` for user files).
    pub source: String,
    /// The split, if assigned.
    pub split: Option<Split>,
    /// Index into [`Manifest::shards`].
    pub shard: usize,
    /// Row group of the scene in each of the shard's files (the same in all three). For a
    /// set opened without a manifest: the first row group holding one of its rows.
    pub row_group: usize,
    /// Number of time-base frames.
    pub frames: usize,
    /// First timestamp (µs), `None` for a scene without frames.
    pub start_us: Option<i64>,
    /// Last timestamp (µs), `None` for a scene without frames.
    pub end_us: Option<i64>,
    /// Mean frame rate (`None` with fewer than two frames).
    pub frame_rate_hz: Option<f64>,
    /// Number of pedestrian tracks.
    pub pedestrians: usize,
    /// Number of vehicle tracks.
    pub vehicles: usize,
    /// Number of box-only tracks (left out of the JSON when zero).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub box_tracks: usize,
    /// Number of interaction events (left out of the JSON when zero).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub events: usize,
    /// Horizon (frames) of the scene's vehicle effects, when it has them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effect_horizon: Option<usize>,
}

/// The manifest of a scene set (`manifest.json`). It holds nothing but what follows from the
/// scenes (no creation time, no host), so the same scenes give byte-identical files.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Manifest {
    /// Always [`FORMAT_NAME`].
    pub format: String,
    /// Always [`FORMAT_VERSION`] for what this code writes.
    pub version: u32,
    /// The nominal frame rate: set when every scene's rate (scenes with fewer than two frames
    /// aside) is within 1 % of their mean, rounded to 0.001 Hz; `None` when scenes differ
    /// (or no scene has a rate).
    pub frame_rate_hz: Option<f64>,
    /// The joint layout of every pose in the set (left out of the JSON for the SPEC §1
    /// skeleton, so sets written before skeletons were recorded read as that one).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub skeleton: Skeleton,
    pub counts: Counts,
    /// `sha256:<hex>` of the data files' bytes, concatenated in manifest order (shard by
    /// shard: pedestrians, vehicles, frames, box tracks where present).
    pub content_hash: String,
    pub shards: Vec<ShardFiles>,
    pub scenes: Vec<SceneEntry>,
}

impl Manifest {
    /// Builds a manifest from its shards and scenes: fills in the format, the version, the
    /// counts' scene total and the nominal frame rate. `counts` holds the other totals.
    pub(crate) fn new(
        shards: Vec<ShardFiles>,
        scenes: Vec<SceneEntry>,
        mut counts: Counts,
        content_hash: String,
        skeleton: Skeleton,
    ) -> Self {
        counts.scenes = scenes.len() as u64;
        let frame_rate_hz = nominal_frame_rate(scenes.iter().filter_map(|s| s.frame_rate_hz));
        Manifest {
            format: FORMAT_NAME.to_string(),
            version: FORMAT_VERSION,
            frame_rate_hz,
            skeleton,
            counts,
            content_hash,
            shards,
            scenes,
        }
    }

    /// The manifest as written to `manifest.json`: pretty JSON and a final newline.
    pub fn to_json_bytes(&self) -> Vec<u8> {
        let mut out = serde_json::to_vec_pretty(self).expect("a manifest always serializes");
        out.push(b'\n');
        out
    }

    /// Every data file in manifest order.
    pub fn data_files(&self) -> impl Iterator<Item = &str> {
        self.shards.iter().flat_map(ShardFiles::iter)
    }
}

/// The nominal frame rate of a set of per-scene rates (see [`Manifest::frame_rate_hz`]).
pub(crate) fn nominal_frame_rate(rates: impl Iterator<Item = f64>) -> Option<f64> {
    let rates: Vec<f64> = rates.collect();
    if rates.is_empty() {
        return None;
    }
    let mean = rates.iter().sum::<f64>() / rates.len() as f64;
    rates
        .iter()
        .all(|r| (r - mean).abs() <= 0.01 * mean.abs())
        .then(|| (mean * 1000.0).round() / 1000.0)
}

/// `sha256:<hex>` of the files (relative to `dir`) concatenated in order.
pub(crate) fn content_hash<'a>(dir: &Path, files: impl Iterator<Item = &'a str>) -> Result<String> {
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    for rel in files {
        let path = dir.join(rel);
        let mut f = std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?;
        loop {
            let n = f.read(&mut buf).map_err(|e| Error::io(&path, e))?;
            if n == 0 {
                break;
            }
            hasher.update(&buf[..n]);
        }
    }
    let digest = hasher.finalize();
    let mut hex = String::with_capacity(7 + 64);
    hex.push_str("sha256:");
    for b in digest {
        hex.push_str(&format!("{b:02x}"));
    }
    Ok(hex)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_rate_needs_agreement() {
        assert_eq!(nominal_frame_rate([25.0, 25.0].into_iter()), Some(25.0));
        assert_eq!(nominal_frame_rate([9.999, 10.001].into_iter()), Some(10.0));
        assert_eq!(nominal_frame_rate([10.0, 25.0].into_iter()), None);
        assert_eq!(nominal_frame_rate(std::iter::empty()), None);
    }
}
