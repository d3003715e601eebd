//! Sample sets as the TBIFormer reference's input arrays (SPEC §2a), so that a user can run
//! the PyTorch reference on exactly our samples.
//!
//! The reference (and Waymo-3DSkelMo's `tbiformer_dataset.py`, which writes its arrays)
//! reads one `.npy` per split, `{split}_{P}_{T}_15.npy`, float32 `[N, P, T, 45]`: each
//! sample centred on its group's mean pelvis over all frames and persons, lifted by 0.9 m
//! (the pelvis height, so the ground is near 0), then with the y and z axes swapped (y up,
//! as TBIFormer's MRT data). We write the same for each of our splits (`train`,
//! `validation`, `test`; their `validation` is what the paper evaluates on, our `test`), and
//! beside it the vehicles' box corners under the same transform,
//! `{split}_{P}_{T}_vehicles_{K}.npy` `[N, K, T, 8, 3]` (the reference has no vehicles;
//! the paper's extension reads them). Their augmentation (36 rotations about the vertical ×
//! scales 0.9 / 1 / 1.1, Gaussian noise of 1 cm, the original kept first) is applied with
//! [`ExportOptions::augment`], seeded.

use crate::error::{Error, Result};
use crate::geometry::CORNER_VALUES;
use crate::samples::{Condition, SampleSet};
use crate::scene::Split;
use crate::skeleton::{POSE_VALUES, ROOT};
use crate::staging::{OutputKind, StagedDir};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::path::Path;

/// The file that describes an export folder (and marks one).
pub const EXPORT_FILE: &str = "export.json";

/// A TBIFormer export folder.
pub const TBIFORMER_EXPORT: OutputKind = OutputKind {
    name: "TBIFormer export",
    marker: EXPORT_FILE,
    entries: &[EXPORT_FILE, "*.npy"],
};

/// The height their script adds after centring, metres.
pub const PELVIS_HEIGHT_M: f64 = 0.9;
/// Their augmentation: rotations about the vertical every 10°, these scales, this noise.
pub const AUGMENT_ANGLES_DEG: usize = 36;
pub const AUGMENT_SCALES: [f64; 3] = [0.9, 1.0, 1.1];
pub const AUGMENT_NOISE_M: f64 = 0.01;

/// What to write.
#[derive(Debug, Clone, Default)]
pub struct ExportOptions {
    /// Apply their augmentation with this seed (each sample is followed by its 108
    /// augmented copies).
    pub augment: Option<u64>,
    /// Replace an earlier export at the target.
    pub overwrite: bool,
}

/// One written array.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportedFile {
    pub split: Split,
    pub file: String,
    pub shape: Vec<usize>,
}

/// What an export wrote (also `export.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportReport {
    pub format: String,
    pub condition: Condition,
    pub frames: usize,
    pub protocol: String,
    pub skeleton: String,
    pub axes: String,
    pub augment_seed: Option<u64>,
    pub files: Vec<ExportedFile>,
}

/// Writes the samples of `condition` under `samples` (every split) as TBIFormer arrays into
/// the folder `out` (staged: whole or not at all).
pub fn export_tbiformer(
    samples: &Path,
    condition: Condition,
    out: &Path,
    opts: &ExportOptions,
) -> Result<ExportReport> {
    let staging = StagedDir::create(out, opts.overwrite, &TBIFORMER_EXPORT)?;
    let mut report = None::<ExportReport>;
    let mut files = Vec::new();
    for split in [Split::Train, Split::Validation, Split::Test] {
        let set = SampleSet::open(samples, condition, split)?;
        let index = set.index();
        let (p, k, t) = (condition.np, condition.k, index.frames);
        let (poses, corners) = split_arrays(&set, opts.augment.map(|s| s ^ split as u64))?;
        let n = poses.len() / (p * t * POSE_VALUES);
        let stem = format!("{}_{p}_{t}", split.as_str());
        let pose_file = format!("{stem}_15.npy");
        write_npy(
            &staging.path().join(&pose_file),
            &[n, p, t, POSE_VALUES],
            &poses,
        )?;
        files.push(ExportedFile {
            split,
            file: pose_file,
            shape: vec![n, p, t, POSE_VALUES],
        });
        if k > 0 {
            let file = format!("{stem}_vehicles_{k}.npy");
            let shape = [n, k, t, 8, 3];
            write_npy(&staging.path().join(&file), &shape, &corners)?;
            files.push(ExportedFile {
                split,
                file,
                shape: shape.to_vec(),
            });
        }
        report.get_or_insert_with(|| ExportReport {
            format: "vehpose-tbiformer-export".into(),
            condition,
            frames: t,
            protocol: index.protocol.name.clone(),
            skeleton: index.skeleton.name().into(),
            axes: "x, z, y of vehpose's world frame (y up), centred on the group's mean \
                   pelvis over the window, +0.9 m height before the swap"
                .into(),
            augment_seed: opts.augment,
            files: Vec::new(),
        });
    }
    let mut report = report.expect("three splits");
    report.files = files;
    let path = staging.path().join(EXPORT_FILE);
    let json = serde_json::to_vec_pretty(&report).expect("the report serialises");
    std::fs::write(&path, json).map_err(|e| Error::io(&path, e))?;
    staging.publish()?;
    Ok(report)
}

/// The transformed poses `[N', P, T, 45]` and corners `[N', K, T, 8, 3]` of a split, N' = N
/// or N × 109 with augmentation.
fn split_arrays(set: &SampleSet, augment: Option<u64>) -> Result<(Vec<f32>, Vec<f32>)> {
    let mut poses = Vec::new();
    let mut corners = Vec::new();
    let mut rng = augment.map(rand_chacha::ChaCha8Rng::seed_from_u64);
    let noise = Normal::new(0.0, AUGMENT_NOISE_M).expect("a valid deviation");
    for i in 0..set.len() {
        let s = set.get(i)?;
        let (p, c) = centred_y_up(&s.poses, &s.corners);
        poses.extend(p.iter().map(|&v| v as f32));
        corners.extend(c.iter().map(|&v| v as f32));
        let Some(rng) = rng.as_mut() else {
            continue;
        };
        for a in 0..AUGMENT_ANGLES_DEG {
            let theta = (10.0 * a as f64).to_radians();
            for scale in AUGMENT_SCALES {
                // About the vertical (y after the swap): x' = cos x + sin z, z' = −sin x + cos z.
                let turn = |v: &[f64], noisy: bool, rng: &mut rand_chacha::ChaCha8Rng| {
                    let mut out = Vec::with_capacity(v.len());
                    for q in v.chunks_exact(3) {
                        let (cos, sin) = (theta.cos(), theta.sin());
                        let r = [cos * q[0] + sin * q[2], q[1], -sin * q[0] + cos * q[2]];
                        for x in r {
                            let n = if noisy { noise.sample(rng) } else { 0.0 };
                            out.push((x * scale + n) as f32);
                        }
                    }
                    out
                };
                poses.extend(turn(&p, true, rng));
                corners.extend(turn(&c, false, rng));
            }
        }
    }
    Ok((poses, corners))
}

/// One sample's poses `[P][T][15][3]` and corners `[K][T][8][3]` (any common translation)
/// centred on the mean pelvis over all its persons and frames, +0.9 m on z, then y and z
/// swapped (their `[..., [0, 2, 1]]`).
fn centred_y_up(poses: &[f32], corners: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let roots: Vec<&[f32]> = poses
        .chunks_exact(POSE_VALUES)
        .map(|q| &q[ROOT * 3..ROOT * 3 + 3])
        .collect();
    let mut mean = [0.0f64; 3];
    for r in &roots {
        for a in 0..3 {
            mean[a] += r[a] as f64 / roots.len() as f64;
        }
    }
    mean[2] -= PELVIS_HEIGHT_M;
    let swap = |v: &[f32]| -> Vec<f64> {
        v.chunks_exact(3)
            .flat_map(|q| {
                let c = [0, 1, 2].map(|a| q[a] as f64 - mean[a]);
                [c[0], c[2], c[1]]
            })
            .collect()
    };
    debug_assert_eq!(corners.len() % CORNER_VALUES, 0);
    (swap(poses), swap(corners))
}

fn write_npy(path: &Path, shape: &[usize], values: &[f32]) -> Result<()> {
    use npyz::WriterBuilder;
    let io = |e: std::io::Error| Error::io(path, e);
    let file = std::fs::File::create(path).map_err(io)?;
    let mut buf = std::io::BufWriter::new(file);
    let shape: Vec<u64> = shape.iter().map(|&d| d as u64).collect();
    let mut w = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(&shape)
        .writer(&mut buf)
        .begin_nd()
        .map_err(io)?;
    w.extend(values.iter().copied()).map_err(io)?;
    w.finish().map_err(io)?;
    use std::io::Write;
    buf.flush().map_err(io)?;
    buf.get_ref().sync_all().map_err(io)
}
