//! MRT/TBIFormer multi-person arrays (SPEC §2): `.npy`, float64 (float32 accepted),
//! C order, shape `[scenes, persons, frames, 45]` — 15 joints × (x, y, z) in our joint
//! order (it is the MRT order), y up, in the reference's units → one scene per array entry
//! with one pedestrian per person.
//!
//! Options ([`MrtOptions`]): the frame rate (the arrays do not store it) and the unit scale
//! (metres per unit, 1 when the arrays are in metres); axes y up → z up by
//! [`y_up_to_z_up`](super::y_up_to_z_up). Scene ids are `<file stem>-<index:05>`, person
//! ids `p<k>`. A frame whose 45 values are all exactly zero is read as absent (the padding
//! of persons missing from a scene); a NaN or infinite value is an error naming the file
//! and the (scene, person, frame, joint).

use super::{Import, ImportReport, y_up_to_z_up};
use crate::error::{Error, Result};
use crate::scene::{PedestrianTrack, Scene, US_PER_S};
use crate::skeleton::Skeleton;
use crate::skeleton::{JOINT_NAMES, NUM_JOINTS, POSE_VALUES, Pose};
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// Options of the MRT import.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MrtOptions {
    /// Frame rate of the arrays, Hz.
    pub fps: f64,
    /// Metres per unit of the arrays.
    pub unit_scale: f64,
}

/// Bytes read to find an `.npy` header's shape (format 1.0 headers are at most 64 KiB).
pub(crate) const HEADER_LIMIT: u64 = 70_000;

/// The `shape` tuple of an `.npy` header, read without multiplying it: npyz 0.9 multiplies
/// the shape unchecked when it parses the header (an overflow panic in debug builds), so a
/// shape whose product overflows is refused before npyz sees it. `None` when the header is
/// not readable this way (npyz then reports what is wrong).
pub(crate) fn declared_shape(head: &[u8]) -> Option<Vec<u64>> {
    let text = String::from_utf8_lossy(head.get(10..)?);
    let after = &text[text.find("'shape'")? + "'shape'".len()..];
    let open = after.find('(')?;
    let close = after.find(')')?;
    after
        .get(open + 1..close)?
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.trim_end_matches('L').parse::<u64>().ok())
        .collect()
}

/// Reads an MRT array: its shape `[scenes, persons, frames, 45]` and values (as f64).
pub fn read_array(path: &Path) -> Result<([usize; 4], Vec<f64>)> {
    let fmt = |m: String| Error::Format {
        path: path.to_path_buf(),
        message: m,
    };
    let bytes_head = {
        use std::io::Read as _;
        let mut head = Vec::new();
        std::fs::File::open(path)
            .map_err(|e| Error::io(path, e))?
            .take(HEADER_LIMIT)
            .read_to_end(&mut head)
            .map_err(|e| Error::io(path, e))?;
        head
    };
    if let Some(shape) = declared_shape(&bytes_head)
        && shape
            .iter()
            .try_fold(1u64, |n, &d| n.checked_mul(d))
            .is_none()
    {
        return Err(Error::schema(
            path,
            format!("array shape {shape:?} declares more values than any file holds"),
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let file_bytes = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let npy = npyz::NpyFile::new(BufReader::new(file))
        .map_err(|e| fmt(format!("not a readable .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 4 || shape[3] != POSE_VALUES as u64 {
        return Err(Error::schema(
            path,
            format!(
                "array shape {shape:?}; expected [scenes, persons, frames, 45] (15 joints × x, \
                 y, z)"
            ),
        ));
    }
    if npy.order() != npyz::Order::C {
        return Err(Error::schema(
            path,
            "the array is in Fortran order; expected C order (numpy's default)",
        ));
    }
    let dtype = match npy.dtype() {
        npyz::DType::Plain(t) => t.to_string(),
        other => {
            return Err(Error::schema(
                path,
                format!("dtype {other:?}; expected float64 (or float32)"),
            ));
        }
    };
    // The declared shape must fit in the file before anything is allocated for it (a
    // shape whose product overflows was a panic).
    let item_bytes: u64 = match &dtype[1..] {
        "f8" => 8,
        "f4" => 4,
        _ => 1,
    };
    let values_declared = shape
        .iter()
        .try_fold(1u64, |n, &d| n.checked_mul(d))
        .filter(|n| n.checked_mul(item_bytes).is_some_and(|b| b <= file_bytes));
    let Some(values_declared) = values_declared else {
        return Err(Error::schema(
            path,
            format!(
                "array shape {shape:?} declares more values than the file's {file_bytes} bytes hold"
            ),
        ));
    };
    if values_declared == 0 {
        return Err(Error::schema(
            path,
            format!("array shape {shape:?} holds no poses"),
        ));
    }
    let values: Vec<f64> = match &dtype[1..] {
        "f8" => npy.into_vec::<f64>(),
        "f4" => npy
            .into_vec::<f32>()
            .map(|v| v.into_iter().map(f64::from).collect()),
        _ => {
            return Err(Error::schema(
                path,
                format!("dtype {dtype}; expected float64 (<f8) or float32 (<f4)"),
            ));
        }
    }
    .map_err(|e| fmt(format!("reading the values: {e}")))?;
    let shape = [
        shape[0] as usize,
        shape[1] as usize,
        shape[2] as usize,
        shape[3] as usize,
    ];
    Ok((shape, values))
}

/// Imports MRT arrays (see the module docs).
pub fn import(files: &[PathBuf], opts: &MrtOptions) -> Result<Import> {
    if !(opts.fps.is_finite() && opts.fps > 0.0) {
        return Err(Error::Invalid(format!(
            "frame rate must be a positive number, got {}",
            opts.fps
        )));
    }
    if !(opts.unit_scale.is_finite() && opts.unit_scale > 0.0) {
        return Err(Error::Invalid(format!(
            "unit scale must be a positive number, got {}",
            opts.unit_scale
        )));
    }
    let mut report = ImportReport::new("mrt");
    let mut scenes = Vec::new();
    for path in files {
        let ([ns, np, nf, _], v) = read_array(path)?;
        report.files += 1;
        report.records += ns;
        let stem = super::stem(path);
        let timestamps_us: Vec<i64> = (0..nf)
            .map(|f| (f as f64 * US_PER_S / opts.fps).round() as i64)
            .collect();
        for s in 0..ns {
            let mut pedestrians = Vec::new();
            for p in 0..np {
                let mut poses: Vec<Option<Pose>> = Vec::with_capacity(nf);
                for f in 0..nf {
                    let base = ((s * np + p) * nf + f) * POSE_VALUES;
                    let row = &v[base..base + POSE_VALUES];
                    if let Some(k) = row.iter().position(|x| !x.is_finite()) {
                        return Err(Error::record(
                            path,
                            format!(
                                "scene {s}, person {p}, frame {f}, joint {} ({}), axis {}",
                                k / 3,
                                JOINT_NAMES[k / 3],
                                ["x", "y", "z"][k % 3]
                            ),
                            format!(
                                "value is {}",
                                if row[k].is_nan() { "NaN" } else { "infinite" }
                            ),
                        ));
                    }
                    if row.iter().all(|&x| x == 0.0) {
                        poses.push(None);
                        continue;
                    }
                    let pose: Pose = std::array::from_fn(|j| {
                        let q = [row[3 * j], row[3 * j + 1], row[3 * j + 2]];
                        y_up_to_z_up(q.map(|x| x * opts.unit_scale))
                    });
                    debug_assert_eq!(pose.len(), NUM_JOINTS);
                    poses.push(Some(pose));
                }
                if poses.iter().any(Option::is_some) {
                    pedestrians.push(PedestrianTrack {
                        id: format!("p{p}"),
                        poses,
                    });
                }
            }
            scenes.push(Scene {
                id: format!("{stem}-{s:05}"),
                source: "mrt".into(),
                split: None,
                timestamps_us: timestamps_us.clone(),
                pedestrians,
                vehicles: vec![],
                box_tracks: vec![],
                interactions: Default::default(),
            });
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
