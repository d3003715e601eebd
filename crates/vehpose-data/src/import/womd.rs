//! Waymo Open Motion Dataset `Scenario` TFRecords (SPEC §2) → one scene per scenario, in
//! the world frame, on the scenario's own time base (`timestamps_seconds`, 91 steps at
//! 10 Hz).
//!
//! A TFRecord file is a sequence of records: `u64` little-endian payload length, `u32`
//! masked CRC-32C of those 8 length bytes, the payload, `u32` masked CRC-32C of the
//! payload (mask: `((crc >> 15) | (crc << 17)) + 0xa282ead8`). Both checksums of every
//! record are checked; a truncated record, a checksum mismatch or a payload that does not
//! decode is an error naming the file, the record number and its byte offset.
//!
//! The protobuf messages below hold only the fields vehpose needs, written by hand from
//! the public field numbers of `scenario.proto` (fields not declared are skipped by the
//! decoder). Track classes: `TYPE_VEHICLE` → vehicle (category `vehicle`),
//! `TYPE_PEDESTRIAN` → box-only pedestrian, `TYPE_CYCLIST` → box-only cyclist,
//! `TYPE_UNSET`/`TYPE_OTHER` skipped and counted. Track ids are the `Track.id` integers.
//! A state with `valid = false` is an absent frame; a track with no valid state is skipped
//! (and counted as `never valid`). The autonomous vehicle (`sdc_track_index`) is one of the
//! vehicle tracks, as in the source.

use super::{Class, Import, ImportReport, Observation, check_increasing, scene_from_observations};
use crate::error::{Error, Result};
use crate::geometry::VehicleBox;
use crate::scene::US_PER_S;
use crate::skeleton::Skeleton;
use prost::Message;
use std::path::Path;

/// `waymo.open_dataset.ObjectState`: one track's state at one step.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectState {
    #[prost(double, optional, tag = "2")]
    pub center_x: Option<f64>,
    #[prost(double, optional, tag = "3")]
    pub center_y: Option<f64>,
    #[prost(double, optional, tag = "4")]
    pub center_z: Option<f64>,
    #[prost(float, optional, tag = "5")]
    pub length: Option<f32>,
    #[prost(float, optional, tag = "6")]
    pub width: Option<f32>,
    #[prost(float, optional, tag = "7")]
    pub height: Option<f32>,
    #[prost(float, optional, tag = "8")]
    pub heading: Option<f32>,
    #[prost(float, optional, tag = "9")]
    pub velocity_x: Option<f32>,
    #[prost(float, optional, tag = "10")]
    pub velocity_y: Option<f32>,
    #[prost(bool, optional, tag = "11")]
    pub valid: Option<bool>,
}

/// `waymo.open_dataset.Track.ObjectType`.
pub const TYPE_VEHICLE: i32 = 1;
pub const TYPE_PEDESTRIAN: i32 = 2;
pub const TYPE_CYCLIST: i32 = 3;

/// `waymo.open_dataset.Track`: one agent over the scenario's steps.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Track {
    #[prost(int32, optional, tag = "1")]
    pub id: Option<i32>,
    /// `ObjectType` as its number (an open enum: unknown values are kept).
    #[prost(int32, optional, tag = "2")]
    pub object_type: Option<i32>,
    #[prost(message, repeated, tag = "3")]
    pub states: Vec<ObjectState>,
}

/// `waymo.open_dataset.Scenario`: the fields vehpose reads (the map and the lidar data are
/// skipped by the decoder).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Scenario {
    #[prost(double, repeated, tag = "1")]
    pub timestamps_seconds: Vec<f64>,
    #[prost(message, repeated, tag = "2")]
    pub tracks: Vec<Track>,
    #[prost(string, optional, tag = "5")]
    pub scenario_id: Option<String>,
    #[prost(int32, optional, tag = "6")]
    pub sdc_track_index: Option<i32>,
    #[prost(int32, optional, tag = "10")]
    pub current_time_index: Option<i32>,
}

/// The TFRecord checksum mask.
pub fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    (crc.rotate_right(15)).wrapping_add(0xa282_ead8)
}

/// The payloads of a TFRecord file, each checked against both of its checksums, with the
/// byte offset of its record.
pub fn read_tfrecords(path: &Path) -> Result<Vec<(u64, Vec<u8>)>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    let mut pos = 0usize;
    while pos < bytes.len() {
        let k = out.len();
        let record = || format!("{k} (byte offset {pos})");
        let rest = &bytes[pos..];
        if rest.len() < 12 {
            return Err(Error::record(
                path,
                record(),
                format!(
                    "truncated record header: {} bytes left, a header is 12 (length + its \
                     checksum)",
                    rest.len()
                ),
            ));
        }
        let len_bytes = &rest[..8];
        let stored = u32::from_le_bytes(rest[8..12].try_into().expect("4 bytes"));
        let actual = masked_crc(len_bytes);
        if stored != actual {
            return Err(Error::record(
                path,
                record(),
                format!(
                    "length checksum mismatch (stored {stored:#010x}, computed {actual:#010x}): \
                     the file is corrupt or not a TFRecord file"
                ),
            ));
        }
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes"));
        let avail = (rest.len() - 12) as u64;
        if len.saturating_add(4) > avail {
            return Err(Error::record(
                path,
                record(),
                format!(
                    "truncated record: the header announces {len} payload bytes + a 4-byte \
                     checksum, but only {avail} bytes are left"
                ),
            ));
        }
        let len = len as usize;
        let payload = &rest[12..12 + len];
        let stored = u32::from_le_bytes(rest[12 + len..16 + len].try_into().expect("4 bytes"));
        let actual = masked_crc(payload);
        if stored != actual {
            return Err(Error::record(
                path,
                record(),
                format!(
                    "payload checksum mismatch (stored {stored:#010x}, computed \
                     {actual:#010x}): the record is corrupt"
                ),
            ));
        }
        out.push((pos as u64, payload.to_vec()));
        pos += 16 + len;
    }
    Ok(out)
}

/// Reads the scenarios of a TFRecord file.
pub fn read_scenarios(path: &Path) -> Result<Vec<Scenario>> {
    read_tfrecords(path)?
        .into_iter()
        .enumerate()
        .map(|(k, (offset, payload))| {
            Scenario::decode(payload.as_slice()).map_err(|e| {
                Error::record(
                    path,
                    format!("{k} (byte offset {offset})"),
                    format!("not a Waymo Open Motion Scenario: {e}"),
                )
            })
        })
        .collect()
}

/// Imports every scenario of the TFRecord `files` (see the module docs).
pub fn import(files: &[std::path::PathBuf]) -> Result<Import> {
    let mut report = ImportReport::new("womd");
    let mut scenes = Vec::new();
    for path in files {
        let scenarios = read_scenarios(path)?;
        report.files += 1;
        report.records += scenarios.len();
        for (k, sc) in scenarios.iter().enumerate() {
            let id = sc
                .scenario_id
                .clone()
                .unwrap_or_else(|| format!("{}-{k}", super::stem(path)));
            let rec = format!("{k} (scenario {id:?})");
            let times: Vec<i64> = sc
                .timestamps_seconds
                .iter()
                .map(|&t| (t * US_PER_S).round() as i64)
                .collect();
            if let Some(i) = sc.timestamps_seconds.iter().position(|t| !t.is_finite()) {
                return Err(Error::record(
                    path,
                    &rec,
                    format!("timestamps_seconds[{i}] is not finite"),
                ));
            }
            check_increasing(path, &times, "timestamp (µs)", |i| {
                format!("{rec}, step {i}")
            })?;
            let mut obs = Vec::new();
            for (ti, track) in sc.tracks.iter().enumerate() {
                let tid = track
                    .id
                    .map_or_else(|| format!("track{ti}"), |i| i.to_string());
                let class = match track.object_type.unwrap_or(0) {
                    TYPE_VEHICLE => Class::Vehicle,
                    TYPE_PEDESTRIAN => Class::Pedestrian,
                    TYPE_CYCLIST => Class::Cyclist,
                    4 => {
                        *report.skipped.entry("TYPE_OTHER".into()).or_default() += 1;
                        continue;
                    }
                    0 => {
                        *report.skipped.entry("TYPE_UNSET".into()).or_default() += 1;
                        continue;
                    }
                    t => {
                        *report.skipped.entry(format!("type {t}")).or_default() += 1;
                        continue;
                    }
                };
                if track.states.len() != times.len() {
                    return Err(Error::record(
                        path,
                        format!("{rec}, track {tid}"),
                        format!(
                            "{} states but {} timestamps: a track has one state per step",
                            track.states.len(),
                            times.len()
                        ),
                    ));
                }
                let before = obs.len();
                for (step, st) in track.states.iter().enumerate() {
                    if st.valid != Some(true) {
                        continue;
                    }
                    obs.push(Observation {
                        timestamp_us: times[step],
                        id: tid.clone(),
                        class,
                        category: "vehicle".into(),
                        bbox: VehicleBox {
                            center: [
                                st.center_x.unwrap_or(f64::NAN),
                                st.center_y.unwrap_or(f64::NAN),
                                st.center_z.unwrap_or(f64::NAN),
                            ],
                            length: st.length.map_or(f64::NAN, f64::from),
                            width: st.width.map_or(f64::NAN, f64::from),
                            height: st.height.map_or(f64::NAN, f64::from),
                            heading: st.heading.map_or(f64::NAN, f64::from),
                        },
                        record: format!("{rec}, track {tid}, step {step}"),
                    });
                }
                if obs.len() == before {
                    *report.skipped.entry("never valid".into()).or_default() += 1;
                }
            }
            scenes.push(scene_from_observations(path, &id, "womd", times, obs)?);
        }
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
