//! Waymo-3DSkelMo as its authors release it (SPEC §2a): SMPL motion per pedestrian →
//! 15 joints by SMPL forward kinematics, joined with the vehicles of the same segment's
//! Waymo v2 `lidar_box` + `vehicle_pose` Parquet ([`waymo_v2`](super::waymo_v2)).
//!
//! # Input
//!
//! - Motion ([`find_motion_files`]): `final_10fps/` (or `final_30fps/`) holding
//!   `training/<context_name>/<object_id>.npz` and `validation/...`; a folder that holds
//!   context folders directly is accepted too (its scenes get no split). Each `.npz` has
//!   `trans` [T,3], `root_orient` [T,3] (axis-angle), `pose_body` [T,69] (SMPL joints 1..23,
//!   axis-angle), `betas` ([B], or [N,B] with equal rows) and `waymo_timestamps` (µs), and at
//!   30 fps `30fps_timestamps`. Float32 and float64 are both accepted (timestamps: any
//!   integer type, or floats rounded to the nearest µs). A missing key, a pickled (object)
//!   array, a wrong shape or a NaN/infinite value is an error naming the file and the key.
//! - The SMPL model ([`SmplModel::load`]): the `.npz` that `smplx` loads; only
//!   `v_template` [V,3], `shapedirs` [V,3,B], `J_regressor` [24,V] (dense) and
//!   `kintree_table` [2,24] are read (`posedirs`, `weights`, `f` are not needed for joints).
//!   At most the first [`MAX_BETAS`] shape components are used, as `smplx` does by default.
//! - The Waymo v2 dataset folder ([`waymo_v2::find_segments`](super::waymo_v2::find_segments)):
//!   the segments whose file is named after a context are read (all of them when some
//!   context has no file of its name); a context whose segment is not among them is an error.
//!
//! # Joints
//!
//! `J_rest = J_regressor · (v_template + shapedirs · betas)`; joint `i`'s global transform
//! is `G_parent · [R_i | J_rest_i − J_rest_parent]` with `R_i` the Rodrigues rotation of its
//! axis-angle, the root's `[R_root | J_rest_0]` (`root_orient` rotates about the pelvis' rest
//! position); a posed joint is the translation of its `G_i`, plus `trans`. Pose blend shapes
//! move vertices, not joints, so they are not applied. Betas ([`BetasChoice`]): zero by
//! default, as the authors' `tbiformer_dataset.py` does (the `betas` key is then not read);
//! `stored` uses the file's betas, their first B components (more is a note; fewer are padded
//! with zeros, also a note). Of the 24 SMPL joints, [`SMPL_OF_SKELMO`] keeps 15 in the
//! authors' order ([`Skeleton::Skelmo`]: pelvis, right hip/knee/ankle, left hip/knee/ankle,
//! spine3, neck, right shoulder/elbow/wrist, left shoulder/elbow/wrist). World frame, z up:
//! coordinates are not changed.
//!
//! # Scenes
//!
//! One scene per segment that has motion files, id = the context (segment) name, source
//! [`SOURCE`], split from the folder: `validation` → [`Split::Test`] (what the paper reports
//! on), `training` → none, so that `vehpose segment` divides those scenes into train and
//! validation by its `--split` fractions (`--split 0.85,0.15` puts none of them in test;
//! a scene's own split always wins over the assigned one).
//! Vehicles and the box-only pedestrians and cyclists are the segment's (see
//! [`waymo_v2`](super::waymo_v2)); the pedestrian of object id X replaces the box-only track
//! of id X.
//!
//! Time base at 10 fps ([`MotionFps::Ten`]): the segment's frames. Row `t` of `trans`,
//! `root_orient` and `pose_body` (one row per `waymo_timestamps` entry, as the authors'
//! `tbiformer_dataset.py` pairs them) lands on the frame whose timestamp equals
//! `waymo_timestamps[t]` **exactly** (to the µs): the authors
//! copy Waymo's integer timestamps and join by exact equality themselves
//! (`np.intersect1d`, `in`), so any difference is a pairing error, and it is reported with
//! the file and the frame index.
//!
//! Time base at 30 fps ([`MotionFps::Thirty`]): the union of the segment's 10 Hz frames and
//! every pedestrian's `30fps_timestamps` (the authors' `fps30_timestamps[1:-1]`; one row of
//! the arrays per entry). Poses land on their own timestamps; those equal to a segment frame
//! share it, and pedestrians whose in-between times differ add frames of their own (the
//! time base is then not regular until resampled). Vehicles and box tracks are present at the segment frames only
//! and absent at the frames between; `vehpose resample --fps 30` interpolates them (the
//! gaps, ~67 ms, are far below [`MAX_GAP_S`](crate::resample::MAX_GAP_S)). Nothing is
//! interpolated here. A 30 fps timestamp outside the segment's first..last frame is an
//! error (file and frame index); `waymo_timestamps` must still be segment frames.

use super::waymo_v2::{self, SegmentFiles};
use super::{Import, ImportReport};
use crate::error::{Error, Result};
use crate::scene::{PedestrianTrack, Scene, Split};
use crate::skeleton::{NUM_JOINTS, Pose, Skeleton};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// The `source` of the scenes and the report.
pub const SOURCE: &str = "waymo-3dskelmo";

/// Number of SMPL joints (the kinematic tree of the model file).
pub const SMPL_JOINTS: usize = 24;

/// Body-pose joints of `pose_body` (SMPL joints 1..23, axis-angle each).
pub const BODY_JOINTS: usize = SMPL_JOINTS - 1;

/// The SMPL joints the authors keep (`keep` in `tbiformer_dataset.py`).
pub const SMPL_KEEP: [usize; NUM_JOINTS] = [0, 1, 2, 4, 5, 7, 8, 9, 12, 16, 17, 18, 19, 20, 21];

/// Their reorder of the kept joints (`joint_reorder`).
pub const KEEP_REORDER: [usize; NUM_JOINTS] = [0, 2, 4, 6, 1, 3, 5, 7, 8, 10, 12, 14, 9, 11, 13];

/// SMPL joint of each joint of [`Skeleton::Skelmo`]: `SMPL_KEEP[KEEP_REORDER[k]]`.
pub const SMPL_OF_SKELMO: [usize; NUM_JOINTS] =
    [0, 2, 5, 8, 1, 4, 7, 9, 12, 17, 19, 21, 16, 18, 20];

/// Most shape components used (`smplx`'s default `num_betas`).
pub const MAX_BETAS: usize = 10;

/// Which files are read: `final_10fps` (poses at `waymo_timestamps`) or `final_30fps`
/// (poses at `30fps_timestamps`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MotionFps {
    #[default]
    Ten,
    Thirty,
}

/// Which body shape the joints are computed with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BetasChoice {
    /// Zero betas (the mean shape), as the authors compute their joints.
    #[default]
    Zero,
    /// The `betas` stored in each motion file.
    Stored,
}

/// Options of the import.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SkelmoOptions {
    pub fps: MotionFps,
    pub betas: BetasChoice,
}

// ---------------------------------------------------------------------------------------
// .npz arrays

/// Numbers of one array, converted.
enum Values {
    Float(Vec<f64>),
    Int(Vec<i64>),
}

/// One array of an `.npz`: C-order shape and values.
struct Array {
    shape: Vec<usize>,
    values: Values,
}

/// A C-order copy of the Fortran-order `values` of `shape`.
fn fortran_to_c<T: Copy>(values: Vec<T>, shape: &[usize]) -> Vec<T> {
    if shape.len() < 2 || values.is_empty() {
        return values;
    }
    let n = values.len();
    let mut out = Vec::with_capacity(n);
    // Walk C order (last index fastest) and find each element's Fortran position.
    let mut idx = vec![0usize; shape.len()];
    for _ in 0..n {
        let mut pos = 0;
        let mut stride = 1;
        for (i, d) in idx.iter().zip(shape) {
            pos += i * stride;
            stride *= d;
        }
        out.push(values[pos]);
        for a in (0..shape.len()).rev() {
            idx[a] += 1;
            if idx[a] < shape[a] {
                break;
            }
            idx[a] = 0;
        }
    }
    out
}

/// An opened `.npz` file.
struct Npz {
    path: PathBuf,
    zip: npyz::zip::ZipArchive<BufReader<File>>,
}

impl Npz {
    fn open(path: &Path, what: &str) -> Result<Npz> {
        let file = File::open(path).map_err(|e| {
            Error::io(
                path,
                std::io::Error::new(e.kind(), format!("cannot open the {what}: {e}")),
            )
        })?;
        let zip = npyz::zip::ZipArchive::new(BufReader::new(file)).map_err(|e| {
            let pkl = path.extension().is_some_and(|x| x == "pkl");
            Error::Format {
                path: path.to_path_buf(),
                message: format!(
                    "the {what} is not a readable .npz (zip) archive: {e}{}",
                    if pkl {
                        " (a .pkl model must first be saved as .npz with numpy, its \
                         J_regressor dense)"
                    } else {
                        ""
                    }
                ),
            }
        })?;
        Ok(Npz {
            path: path.to_path_buf(),
            zip,
        })
    }

    fn err(&self, key: &str, message: impl Into<String>) -> Error {
        Error::record(&self.path, format!("key `{key}`"), message)
    }

    /// The array `key`, `None` when the archive has none of that name.
    fn get(&mut self, key: &str) -> Result<Option<Array>> {
        use npyz::zip::result::ZipError;
        let read: std::result::Result<Vec<u8>, String> =
            match self.zip.by_name(&format!("{key}.npy")) {
                Ok(mut entry) => {
                    let mut bytes = Vec::new();
                    entry
                        .read_to_end(&mut bytes)
                        .map(|_| bytes)
                        .map_err(|e| e.to_string())
                }
                Err(ZipError::FileNotFound) => return Ok(None),
                Err(e) => Err(e.to_string()),
            };
        let bytes = read.map_err(|e| self.err(key, format!("cannot read the entry: {e}")))?;
        let fail = |m: String| self.err(key, m);
        let head = &bytes[..bytes.len().min(super::mrt::HEADER_LIMIT as usize)];
        if let Some(shape) = super::mrt::declared_shape(head) {
            let n = shape.iter().try_fold(1u64, |n, &d| n.checked_mul(d));
            if n.is_none_or(|n| n > bytes.len() as u64) {
                return Err(fail(format!(
                    "shape {shape:?} declares more values than the entry's {} bytes hold",
                    bytes.len()
                )));
            }
        }
        let npy = npyz::NpyFile::new(&bytes[..])
            .map_err(|e| fail(format!("not a readable .npy array: {e}")))?;
        let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
        let fortran = npy.order() == npyz::Order::Fortran;
        let t = match npy.dtype() {
            npyz::DType::Plain(t) => t,
            other => {
                return Err(fail(format!(
                    "a structured array ({other:?}); expected plain numbers"
                )));
            }
        };
        use npyz::TypeChar as C;
        let read = |e: std::io::Error| fail(format!("reading the values: {e}"));
        let values = match (t.type_char(), t.size_field()) {
            (C::Object, _) => {
                return Err(fail(format!(
                    "a pickled object array (dtype {t}); expected an array of numbers (save \
                     it with numpy as a plain float or integer array)"
                )));
            }
            (C::Float, 8) => Values::Float(npy.into_vec::<f64>().map_err(read)?),
            (C::Float, 4) => Values::Float(
                npy.into_vec::<f32>()
                    .map_err(read)?
                    .into_iter()
                    .map(f64::from)
                    .collect(),
            ),
            (C::Int, 8) => Values::Int(npy.into_vec::<i64>().map_err(read)?),
            (C::Int, 4) => Values::Int(ints(npy.into_vec::<i32>().map_err(read)?)),
            (C::Int, 2) => Values::Int(ints(npy.into_vec::<i16>().map_err(read)?)),
            (C::Int, 1) => Values::Int(ints(npy.into_vec::<i8>().map_err(read)?)),
            (C::Uint, 8) => Values::Int(
                npy.into_vec::<u64>()
                    .map_err(read)?
                    .into_iter()
                    .map(|v| i64::try_from(v).unwrap_or(i64::MAX))
                    .collect(),
            ),
            (C::Uint, 4) => Values::Int(ints(npy.into_vec::<u32>().map_err(read)?)),
            (C::Uint, 2) => Values::Int(ints(npy.into_vec::<u16>().map_err(read)?)),
            (C::Uint, 1) => Values::Int(ints(npy.into_vec::<u8>().map_err(read)?)),
            _ => {
                return Err(fail(format!(
                    "dtype {t}; expected float32/float64 (or integers)"
                )));
            }
        };
        let values = match (fortran, values) {
            (true, Values::Float(v)) => Values::Float(fortran_to_c(v, &shape)),
            (true, Values::Int(v)) => Values::Int(fortran_to_c(v, &shape)),
            (false, v) => v,
        };
        Ok(Some(Array { shape, values }))
    }

    fn require(&mut self, key: &str) -> Result<Array> {
        self.get(key)?.ok_or_else(|| {
            let mut held: Vec<&str> = self
                .zip
                .file_names()
                .map(|n| n.trim_end_matches(".npy"))
                .collect();
            held.sort_unstable();
            self.err(
                key,
                format!("missing (the archive holds: {})", held.join(", ")),
            )
        })
    }

    /// Float values of `key` with shape `expected` (`None` = any length), every one finite.
    fn floats(&mut self, key: &str, expected: &[Option<usize>]) -> Result<(Vec<usize>, Vec<f64>)> {
        let a = self.require(key)?;
        self.check_shape(key, &a.shape, expected)?;
        npz_floats_of(self, key, a)
    }

    /// Timestamps (µs) of `key`, one dimension: integers, or finite floats rounded.
    fn timestamps(&mut self, key: &str) -> Result<Vec<i64>> {
        let a = self.require(key)?;
        self.check_shape(key, &a.shape, &[None])?;
        match a.values {
            Values::Int(v) => Ok(v),
            Values::Float(v) => v
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    if x.is_finite() && x.abs() < 9.0e18 {
                        Ok(x.round() as i64)
                    } else {
                        Err(Error::record(
                            &self.path,
                            format!("key `{key}`, frame {i}"),
                            format!("timestamp {x} is not a number of µs"),
                        ))
                    }
                })
                .collect(),
        }
    }

    fn check_shape(&self, key: &str, shape: &[usize], expected: &[Option<usize>]) -> Result<()> {
        let ok = shape.len() == expected.len()
            && shape
                .iter()
                .zip(expected)
                .all(|(d, e)| e.is_none_or(|e| e == *d));
        if ok {
            return Ok(());
        }
        let want: Vec<String> = expected
            .iter()
            .map(|e| e.map_or("_".to_string(), |d| d.to_string()))
            .collect();
        Err(self.err(
            key,
            format!("shape {shape:?}; expected [{}]", want.join(", ")),
        ))
    }
}

fn ints<T: Into<i64>>(v: Vec<T>) -> Vec<i64> {
    v.into_iter().map(Into::into).collect()
}

/// The multi-index of flat C-order index `i`.
fn unravel(mut i: usize, shape: &[usize]) -> Vec<usize> {
    let mut out = vec![0; shape.len()];
    for a in (0..shape.len()).rev() {
        let d = shape[a].max(1);
        out[a] = i % d;
        i /= d;
    }
    out
}

// ---------------------------------------------------------------------------------------
// SMPL

/// A 3×3 rotation, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// The rotation of axis-angle `r` (Rodrigues' formula: `I + sin θ K + (1 − cos θ) K²`).
pub fn rodrigues(r: [f64; 3]) -> Mat3 {
    let th = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if th < 1e-12 {
        // First order: I + [r]×.
        return [[1.0, -r[2], r[1]], [r[2], 1.0, -r[0]], [-r[1], r[0], 1.0]];
    }
    let k = [r[0] / th, r[1] / th, r[2] / th];
    let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let k2 = mat_mul(&kx, &kx);
    let (s, c) = th.sin_cos();
    let mut out = id;
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] += s * kx[i][j] + (1.0 - c) * k2[i][j];
        }
    }
    out
}

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn mat_vec(a: &Mat3, v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

/// What joints need of an SMPL model: the kinematic tree and the rest joints as a linear
/// function of the betas.
#[derive(Debug, Clone, PartialEq)]
pub struct SmplModel {
    /// The model file (counted in the import report).
    pub path: PathBuf,
    /// Parent of each joint (`None` for the root); a parent comes before its children.
    pub parents: [Option<usize>; SMPL_JOINTS],
    /// `J_regressor · v_template`.
    pub rest_joints: [[f64; 3]; SMPL_JOINTS],
    /// `J_regressor · shapedirs[:, :, b]` for each used shape component `b`.
    pub joint_shapedirs: Vec<[[f64; 3]; SMPL_JOINTS]>,
    /// Shape components in the file (more than [`MAX_BETAS`] are not used).
    pub file_betas: usize,
}

impl SmplModel {
    /// Reads the model `.npz` (see the module docs). Errors name the file and the key: a
    /// missing file or key, a pickled array (a sparse `J_regressor`), shapes that disagree
    /// (expected vs got), a NaN or infinite value, a kinematic tree whose parents do not come
    /// before their children.
    pub fn load(path: &Path) -> Result<SmplModel> {
        let mut npz = Npz::open(path, "SMPL model file")?;
        let (vt_shape, vt) = npz.floats("v_template", &[None, Some(3)])?;
        let v = vt_shape[0];
        if v == 0 {
            return Err(npz.err("v_template", "holds no vertices"));
        }
        let j_reg = match npz.floats("J_regressor", &[Some(SMPL_JOINTS), Some(v)]) {
            Err(Error::Record { message, .. }) if message.contains("pickled object") => {
                return Err(npz.err(
                    "J_regressor",
                    format!(
                        "{message}; a scipy sparse J_regressor (as in SMPL's .pkl) must be \
                         stored dense, e.g. `J_regressor=model['J_regressor'].toarray()`"
                    ),
                ));
            }
            r => r?.1,
        };
        let sd = npz.require("shapedirs")?;
        npz.check_shape("shapedirs", &sd.shape, &[Some(v), Some(3), None])?;
        let file_betas = sd.shape[2];
        if file_betas == 0 {
            return Err(npz.err("shapedirs", "has no shape components ([V, 3, 0])"));
        }
        let nb = file_betas.min(MAX_BETAS);
        let sd = match sd.values {
            Values::Float(v) => v,
            Values::Int(v) => v.into_iter().map(|x| x as f64).collect(),
        };
        // Only the used components must be finite.
        for (i, x) in sd.iter().enumerate() {
            if i % file_betas < nb && !x.is_finite() {
                return Err(npz.err(
                    "shapedirs",
                    format!(
                        "NaN or infinite value at index {:?}",
                        unravel(i, &[v, 3, file_betas])
                    ),
                ));
            }
        }
        let kt = npz.require("kintree_table")?;
        npz.check_shape("kintree_table", &kt.shape, &[Some(2), Some(SMPL_JOINTS)])?;
        let Values::Int(kt) = kt.values else {
            return Err(npz.err("kintree_table", "floats; expected an integer array"));
        };
        let mut parents = [None; SMPL_JOINTS];
        for (i, p) in parents.iter_mut().enumerate().skip(1) {
            let q = kt[i];
            if !(0..i as i64).contains(&q) {
                return Err(npz.err(
                    "kintree_table",
                    format!(
                        "joint {i}'s parent is {q}; expected a joint before it (0..{})",
                        i - 1
                    ),
                ));
            }
            *p = Some(q as usize);
        }
        let regress = |col: &dyn Fn(usize, usize) -> f64| -> [[f64; 3]; SMPL_JOINTS] {
            std::array::from_fn(|j| {
                std::array::from_fn(|a| (0..v).map(|k| j_reg[j * v + k] * col(k, a)).sum())
            })
        };
        let rest_joints = regress(&|k, a| vt[k * 3 + a]);
        let joint_shapedirs = (0..nb)
            .map(|b| regress(&|k, a| sd[(k * 3 + a) * file_betas + b]))
            .collect();
        Ok(SmplModel {
            path: path.to_path_buf(),
            parents,
            rest_joints,
            joint_shapedirs,
            file_betas,
        })
    }

    /// Shape components used (at most [`MAX_BETAS`]).
    pub fn num_betas(&self) -> usize {
        self.joint_shapedirs.len()
    }

    /// Rest joints for `betas` (components beyond [`num_betas`](Self::num_betas) ignored,
    /// missing ones zero).
    pub fn rest_joints_for(&self, betas: &[f64]) -> [[f64; 3]; SMPL_JOINTS] {
        let mut j = self.rest_joints;
        for (d, b) in self.joint_shapedirs.iter().zip(betas) {
            for (jj, dd) in j.iter_mut().zip(d) {
                for a in 0..3 {
                    jj[a] += dd[a] * b;
                }
            }
        }
        j
    }

    /// The 24 posed joints: forward kinematics of `rest` (from
    /// [`rest_joints_for`](Self::rest_joints_for)) with the root's axis-angle `root_orient`
    /// and the 23 body joints' `pose_body`, then `+ trans` (see the module docs).
    pub fn posed_joints(
        &self,
        rest: &[[f64; 3]; SMPL_JOINTS],
        root_orient: [f64; 3],
        pose_body: &[f64; BODY_JOINTS * 3],
        trans: [f64; 3],
    ) -> [[f64; 3]; SMPL_JOINTS] {
        let mut rot = [[[0.0; 3]; 3]; SMPL_JOINTS];
        let mut pos = [[0.0; 3]; SMPL_JOINTS];
        for i in 0..SMPL_JOINTS {
            let aa = if i == 0 {
                root_orient
            } else {
                [
                    pose_body[(i - 1) * 3],
                    pose_body[(i - 1) * 3 + 1],
                    pose_body[(i - 1) * 3 + 2],
                ]
            };
            let r = rodrigues(aa);
            match self.parents[i] {
                None => {
                    rot[i] = r;
                    pos[i] = rest[i];
                }
                Some(p) => {
                    let rel = std::array::from_fn(|a| rest[i][a] - rest[p][a]);
                    let off = mat_vec(&rot[p], rel);
                    rot[i] = mat_mul(&rot[p], &r);
                    pos[i] = std::array::from_fn(|a| pos[p][a] + off[a]);
                }
            }
        }
        pos.map(|p| std::array::from_fn(|a| p[a] + trans[a]))
    }
}

/// The 15 joints of [`Skeleton::Skelmo`] of 24 SMPL joints (also
/// [`smpl::smpl24_to`](super::smpl::smpl24_to)).
pub fn skelmo_pose(smpl: &[[f64; 3]; SMPL_JOINTS]) -> Pose {
    std::array::from_fn(|k| smpl[SMPL_OF_SKELMO[k]])
}

// ---------------------------------------------------------------------------------------
// Motion files

/// One motion file of the released layout.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct MotionFile {
    /// Context (segment) name: the folder.
    pub context: String,
    /// `laser_object_id`: the file stem.
    pub object_id: String,
    /// From `training/` or `validation/`; `None` for a folder of context folders.
    pub split: Option<Split>,
    pub path: PathBuf,
}

fn subdirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut out: Vec<PathBuf> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.is_dir()
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| !n.starts_with('.'))
        })
        .collect();
    out.sort();
    Ok(out)
}

/// The motion files under `root` (see the module docs), sorted by split, context and object
/// id. An error when there are none.
pub fn find_motion_files(root: &Path) -> Result<Vec<MotionFile>> {
    // The authors train on `training` and report on `validation` (the paper's numbers):
    // the latter is our test split; the former gets none, so that segmentation divides it
    // into train and validation by `--split` (e.g. 0.85,0.15 leaves no test scene there).
    let splits = [("training", None), ("validation", Some(Split::Test))];
    let mut contexts: Vec<(Option<Split>, PathBuf)> = Vec::new();
    if splits.iter().any(|(n, _)| root.join(n).is_dir()) {
        for (name, split) in splits {
            let d = root.join(name);
            if d.is_dir() {
                contexts.extend(subdirs(&d)?.into_iter().map(|c| (split, c)));
            }
        }
    } else {
        contexts.extend(subdirs(root)?.into_iter().map(|c| (None, c)));
    }
    let mut out = Vec::new();
    for (split, dir) in contexts {
        let context = super::stem(&dir);
        let rd = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))?;
        for p in rd.filter_map(|e| e.ok()).map(|e| e.path()) {
            let is_npz = p.is_file()
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.ends_with(".npz") && !n.starts_with('.'));
            if is_npz {
                out.push(MotionFile {
                    context: context.clone(),
                    object_id: super::stem(&p),
                    split,
                    path: p,
                });
            }
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(Error::io(
            root,
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "no motion files: expected training/<context>/<object_id>.npz, \
                 validation/<context>/<object_id>.npz or <context>/<object_id>.npz",
            ),
        ));
    }
    Ok(out)
}

/// The arrays of one motion file.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub trans: Vec<[f64; 3]>,
    pub root_orient: Vec<[f64; 3]>,
    pub pose_body: Vec<[f64; BODY_JOINTS * 3]>,
    /// Read only for [`BetasChoice::Stored`]: one row, as many components as stored.
    pub betas: Option<Vec<f64>>,
    pub waymo_timestamps: Vec<i64>,
    /// The pose times at 30 fps ([`MotionFps::Thirty`] only).
    pub timestamps_30fps: Option<Vec<i64>>,
}

impl Motion {
    /// The pose times: `30fps_timestamps` when read, else `waymo_timestamps`.
    pub fn pose_timestamps(&self) -> &[i64] {
        self.timestamps_30fps
            .as_deref()
            .unwrap_or(&self.waymo_timestamps)
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.trans.len()
    }

    pub fn is_empty(&self) -> bool {
        self.trans.is_empty()
    }
}

/// The key of the 30 fps pose times.
pub const TIMESTAMPS_30FPS: &str = "30fps_timestamps";

/// Reads a motion file (see the module docs for the keys and errors).
pub fn read_motion(path: &Path, opts: &SkelmoOptions) -> Result<Motion> {
    let mut npz = Npz::open(path, "motion file")?;
    let waymo_timestamps = npz.timestamps("waymo_timestamps")?;
    let timestamps_30fps = match opts.fps {
        MotionFps::Ten => None,
        MotionFps::Thirty => Some(npz.timestamps(TIMESTAMPS_30FPS)?),
    };
    let (tkey, t) = match &timestamps_30fps {
        Some(ts) => (TIMESTAMPS_30FPS, ts.len()),
        None => ("waymo_timestamps", waymo_timestamps.len()),
    };
    if t == 0 {
        return Err(npz.err(tkey, "holds no frames"));
    }
    let (_, trans) = npz
        .floats("trans", &[Some(t), Some(3)])
        .map_err(|e| with_hint(e, &format!("one row per `{tkey}` entry ({t})")))?;
    let (_, orient) = npz
        .floats("root_orient", &[Some(t), Some(3)])
        .map_err(|e| with_hint(e, &format!("one row per `{tkey}` entry ({t})")))?;
    let (_, body) = npz
        .floats("pose_body", &[Some(t), Some(BODY_JOINTS * 3)])
        .map_err(|e| {
            with_hint(
                e,
                &format!("one row per `{tkey}` entry ({t}), 23 SMPL body joints × axis-angle"),
            )
        })?;
    let betas = match opts.betas {
        BetasChoice::Zero => None,
        BetasChoice::Stored => {
            let a = npz.require("betas")?;
            let shape = a.shape.clone();
            let (_, v) = npz_floats_of(&npz, "betas", a)?;
            let row = match shape.as_slice() {
                [_] => v,
                [n, b] if *n >= 1 => {
                    let first = v[..*b].to_vec();
                    if let Some(r) = (1..*n).find(|r| v[r * b..(r + 1) * b] != first[..]) {
                        return Err(npz.err(
                            "betas",
                            format!(
                                "row {r} differs from row 0: per-frame betas are not supported \
                                 (shape {shape:?})"
                            ),
                        ));
                    }
                    first
                }
                _ => {
                    return Err(npz.err(
                        "betas",
                        format!("shape {shape:?}; expected [B] or [N, B] (equal rows)"),
                    ));
                }
            };
            Some(row)
        }
    };
    let trip = |v: &[f64], f: usize| [v[f * 3], v[f * 3 + 1], v[f * 3 + 2]];
    Ok(Motion {
        trans: (0..t).map(|f| trip(&trans, f)).collect(),
        root_orient: (0..t).map(|f| trip(&orient, f)).collect(),
        pose_body: (0..t)
            .map(|f| {
                let s = &body[f * BODY_JOINTS * 3..(f + 1) * BODY_JOINTS * 3];
                std::array::from_fn(|k| s[k])
            })
            .collect(),
        betas,
        waymo_timestamps,
        timestamps_30fps,
    })
}

/// Float values of an already read array, finite.
fn npz_floats_of(npz: &Npz, key: &str, a: Array) -> Result<(Vec<usize>, Vec<f64>)> {
    let v = match a.values {
        Values::Float(v) => v,
        Values::Int(v) => v.into_iter().map(|x| x as f64).collect(),
    };
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(npz.err(
            key,
            format!(
                "{} at index {:?}",
                if v[i].is_nan() {
                    "NaN"
                } else {
                    "infinite value"
                },
                unravel(i, &a.shape)
            ),
        ));
    }
    Ok((a.shape, v))
}

/// `e` with `hint` added to a shape message.
fn with_hint(e: Error, hint: &str) -> Error {
    match e {
        Error::Record {
            path,
            record,
            message,
        } if message.starts_with("shape ") => Error::Record {
            path,
            record,
            message: format!("{message} ({hint})"),
        },
        e => e,
    }
}

/// The 15-joint poses of `motion` (one per pose time).
pub fn motion_poses(model: &SmplModel, motion: &Motion) -> Vec<Pose> {
    let rest = model.rest_joints_for(motion.betas.as_deref().unwrap_or(&[]));
    (0..motion.len())
        .map(|f| {
            skelmo_pose(&model.posed_joints(
                &rest,
                motion.root_orient[f],
                &motion.pose_body[f],
                motion.trans[f],
            ))
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Import

/// The scene's time base extended by `extra` (sorted union); every track re-indexed, absent
/// at the new frames.
fn extend_time_base(scene: &mut Scene, extra: impl IntoIterator<Item = i64>) {
    let all: BTreeSet<i64> = scene.timestamps_us.iter().copied().chain(extra).collect();
    if all.len() == scene.timestamps_us.len() {
        return;
    }
    let new: Vec<i64> = all.into_iter().collect();
    let at: HashMap<i64, usize> = new.iter().enumerate().map(|(g, &t)| (t, g)).collect();
    let map: Vec<usize> = scene.timestamps_us.iter().map(|t| at[t]).collect();
    fn remap<T: Clone>(v: &mut Vec<Option<T>>, map: &[usize], n: usize) {
        let mut out = vec![None; n];
        for (f, x) in v.drain(..).enumerate() {
            out[map[f]] = x;
        }
        *v = out;
    }
    let n = new.len();
    for t in &mut scene.vehicles {
        remap(&mut t.boxes, &map, n);
    }
    for t in &mut scene.box_tracks {
        remap(&mut t.boxes, &map, n);
    }
    for t in &mut scene.pedestrians {
        remap(&mut t.poses, &map, n);
    }
    scene.timestamps_us = new;
}

/// The folder the segment files were found in (for messages).
fn waymo_root(segments: &[SegmentFiles]) -> String {
    segments
        .first()
        .and_then(|s| s.vehicle_pose.parent())
        .and_then(|p| p.parent())
        .map_or_else(|| "(none given)".to_string(), |p| p.display().to_string())
}

/// Imports Waymo-3DSkelMo motion `files` with the SMPL `model` and the Waymo v2 `segments`
/// (see the module docs).
pub fn import(
    files: &[MotionFile],
    model: &SmplModel,
    segments: &[SegmentFiles],
    opts: &SkelmoOptions,
) -> Result<Import> {
    let contexts = contexts_of(files)?;
    let (mut scenes, mut report) = segment_scenes(&contexts, segments)?;
    // Motion and joints, read in parallel; order kept, and the first bad file in that
    // order is the one reported.
    let motions: Vec<Result<(Motion, Vec<Pose>)>> = files
        .par_iter()
        .map(|f| {
            let m = read_motion(&f.path, opts)?;
            let poses = motion_poses(model, &m);
            Ok((m, poses))
        })
        .collect();
    let motions: Vec<(Motion, Vec<Pose>)> = motions.into_iter().collect::<Result<_>>()?;
    report.files += files.len() + 1;
    report.records += motions.iter().map(|(m, _)| m.len()).sum::<usize>();
    let (motions, poses): (Vec<Motion>, Vec<Vec<Pose>>) = motions.into_iter().unzip();
    // The segments' own (10 Hz) frames, before 30 fps times join the time bases.
    let segment_frames: HashMap<String, BTreeSet<i64>> = scenes
        .iter()
        .map(|(id, s)| (id.clone(), s.timestamps_us.iter().copied().collect()))
        .collect();
    for ((f, m), poses) in files.iter().zip(&motions).zip(poses) {
        let (Some(scene), Some(frames)) =
            (scenes.get_mut(&f.context), segment_frames.get(&f.context))
        else {
            continue; // unreachable: every context got a scene above
        };
        place_motion(scene, frames, f, m, poses, &mut report)?;
    }
    choice_notes(opts, model, &motions, &mut report);
    let scenes: Vec<Scene> = scenes.into_values().collect();
    for s in &scenes {
        s.validate().map_err(|d| Error::Scene {
            scene: s.id.clone(),
            message: d.to_string(),
        })?;
        report.count(s);
    }
    Ok(Import {
        scenes,
        report,
        skeleton: Skeleton::Skelmo,
    })
}

/// Each context of `files` with its first file and its split (one per context).
fn contexts_of(files: &[MotionFile]) -> Result<BTreeMap<&str, (&MotionFile, Option<Split>)>> {
    if files.is_empty() {
        return Err(Error::Invalid(
            "no Waymo-3DSkelMo motion files given".into(),
        ));
    }
    let mut contexts: BTreeMap<&str, (&MotionFile, Option<Split>)> = BTreeMap::new();
    for f in files {
        let e = contexts.entry(&f.context).or_insert((f, f.split));
        if e.1 != f.split {
            return Err(Error::record(
                &f.path,
                format!("context {:?}", f.context),
                format!(
                    "the context is in split {} here but in split {} in {}",
                    f.split.map_or("(none)", Split::as_str),
                    e.1.map_or("(none)", Split::as_str),
                    e.0.path.display()
                ),
            ));
        }
    }
    Ok(contexts)
}

/// The Waymo v2 scene of every context (the segments named after a context, or all of them
/// when some context has no file of its name), with the context's split and our source, and
/// the report of reading them.
fn segment_scenes(
    contexts: &BTreeMap<&str, (&MotionFile, Option<Split>)>,
    segments: &[SegmentFiles],
) -> Result<(BTreeMap<String, Scene>, ImportReport)> {
    let named: Vec<SegmentFiles> = segments
        .iter()
        .filter(|s| contexts.contains_key(super::stem(&s.vehicle_pose).as_str()))
        .cloned()
        .collect();
    let all_named = named.len() == contexts.len();
    let chosen = if all_named { named } else { segments.to_vec() };
    let mut report = ImportReport::new(SOURCE);
    let mut by_id: HashMap<String, Scene> = HashMap::new();
    if !chosen.is_empty() {
        let w = waymo_v2::import(&chosen, None)?;
        report.files = w.report.files;
        report.records = w.report.records;
        report.skipped = w.report.skipped;
        report.notes = w.report.notes;
        for s in w.scenes {
            by_id.insert(s.id.clone(), s);
        }
    }
    let mut scenes: BTreeMap<String, Scene> = BTreeMap::new();
    for (&ctx, &(first, split)) in contexts {
        let Some(mut s) = by_id.remove(ctx) else {
            return Err(Error::record(
                &first.path,
                format!("context {ctx:?}"),
                format!(
                    "no Waymo v2 segment of this name among the {} vehicle_pose file(s) in {} \
                     (the vehicles come from the segment's lidar_box + vehicle_pose Parquet)",
                    segments.len(),
                    waymo_root(segments)
                ),
            ));
        };
        s.source = SOURCE.to_string();
        s.split = split;
        scenes.insert(ctx.to_string(), s);
    }
    Ok((scenes, report))
}

/// Puts the poses of motion file `f` into its segment's `scene`, whose own frames are
/// `frames`: checks the timestamps (segment frames, increasing, within the segment at 30
/// fps), extends the time base at 30 fps, and replaces the box-only track of the same id.
fn place_motion(
    scene: &mut Scene,
    frames: &BTreeSet<i64>,
    f: &MotionFile,
    m: &Motion,
    poses: Vec<Pose>,
    report: &mut ImportReport,
) -> Result<()> {
    let span = match (frames.first(), frames.last()) {
        (Some(&a), Some(&b)) => format!("{} frames, {a}..{b} µs", frames.len()),
        _ => "no frames".to_string(),
    };
    for (i, t) in m.waymo_timestamps.iter().enumerate() {
        if !frames.contains(t) {
            return Err(Error::record(
                &f.path,
                format!("key `waymo_timestamps`, frame {i}"),
                format!(
                    "timestamp {t} µs matches no frame of Waymo v2 segment {:?} ({span}); \
                     timestamps must match a frame exactly",
                    f.context
                ),
            ));
        }
    }
    let times = m.pose_timestamps();
    let key = if m.timestamps_30fps.is_some() {
        TIMESTAMPS_30FPS
    } else {
        "waymo_timestamps"
    };
    if let Some(i) = (1..times.len()).find(|&i| times[i] <= times[i - 1]) {
        return Err(Error::record(
            &f.path,
            format!("key `{key}`, frame {i}"),
            format!(
                "timestamp {} µs does not follow the previous frame's {} µs: timestamps \
                 must be strictly increasing",
                times[i],
                times[i - 1]
            ),
        ));
    }
    if m.timestamps_30fps.is_some() {
        let (a, b) = (
            frames.first().copied().unwrap_or(0),
            frames.last().copied().unwrap_or(0),
        );
        if let Some(i) = times.iter().position(|t| !(a..=b).contains(t)) {
            return Err(Error::record(
                &f.path,
                format!("key `{key}`, frame {i}"),
                format!(
                    "timestamp {} µs lies outside Waymo v2 segment {:?} ({span})",
                    times[i], f.context
                ),
            ));
        }
        extend_time_base(scene, times.iter().copied());
    }
    let at: HashMap<i64, usize> = scene
        .timestamps_us
        .iter()
        .enumerate()
        .map(|(k, &t)| (t, k))
        .collect();
    let mut track = vec![None; scene.num_frames()];
    for (t, p) in times.iter().zip(poses) {
        track[at[t]] = Some(p);
    }
    let record = format!("context {:?}, object {:?}", f.context, f.object_id);
    waymo_v2::add_skeleton_track(
        scene,
        PedestrianTrack {
            id: f.object_id.clone(),
            poses: track,
        },
        &f.path,
        &record,
        report,
    )
}

/// The report's notes on the choices made (rate, betas).
fn choice_notes(
    opts: &SkelmoOptions,
    model: &SmplModel,
    motions: &[Motion],
    report: &mut ImportReport,
) {
    report.notes.push(match opts.fps {
        MotionFps::Ten => "10 fps: poses on the segments' 10 Hz frames".to_string(),
        MotionFps::Thirty => "30 fps: time base = the segments' 10 Hz frames + the poses' \
                              30fps_timestamps; vehicles only at the 10 Hz frames (`vehpose \
                              resample --fps 30` interpolates them)"
            .to_string(),
    });
    match opts.betas {
        BetasChoice::Zero => report
            .notes
            .push("betas: zero (the mean body shape), as the authors compute their joints".into()),
        BetasChoice::Stored => {
            let nb = model.num_betas();
            let stored = |m: &Motion| m.betas.as_ref().map_or(0, Vec::len);
            let more = motions.iter().filter(|m| stored(m) > nb).count();
            let fewer = motions.iter().filter(|m| stored(m) < nb).count();
            report.notes.push(format!(
                "betas: as stored, the first {nb} of the SMPL model's {} shape component(s)",
                model.file_betas
            ));
            if more > 0 {
                report.notes.push(format!(
                    "betas: {more} file(s) store more than {nb}; the rest are not used"
                ));
            }
            if fewer > 0 {
                report.notes.push(format!(
                    "betas: {fewer} file(s) store fewer than {nb}; padded with zeros"
                ));
            }
        }
    }
}

/// [`import`] from folders: the motion files under `motion` ([`find_motion_files`]), the
/// model at `smpl_model` ([`SmplModel::load`]) and the segments of the Waymo v2 dataset
/// folder `waymo_v2_root` ([`waymo_v2::find_segments`]).
pub fn import_dirs(
    motion: &Path,
    smpl_model: &Path,
    waymo_v2_root: &Path,
    opts: &SkelmoOptions,
) -> Result<Import> {
    let files = find_motion_files(motion)?;
    let model = SmplModel::load(smpl_model)?;
    let segments = waymo_v2::find_segments(waymo_v2_root)?;
    import(&files, &model, &segments, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::SKELMO_JOINT_NAMES;

    /// SMPL joint names (as in `import::smpl`'s docs).
    const SMPL_NAMES: [&str; SMPL_JOINTS] = [
        "pelvis",
        "left_hip",
        "right_hip",
        "spine1",
        "left_knee",
        "right_knee",
        "spine2",
        "left_ankle",
        "right_ankle",
        "spine3",
        "left_foot",
        "right_foot",
        "neck",
        "left_collar",
        "right_collar",
        "head",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
        "left_hand",
        "right_hand",
    ];

    #[test]
    fn the_joint_map_is_the_authors_keep_then_reorder_and_names_match() {
        for k in 0..NUM_JOINTS {
            assert_eq!(SMPL_OF_SKELMO[k], SMPL_KEEP[KEEP_REORDER[k]]);
            assert_eq!(
                SMPL_NAMES[SMPL_OF_SKELMO[k]], SKELMO_JOINT_NAMES[k],
                "joint {k}"
            );
        }
        assert_eq!(Skeleton::Skelmo.joint_names(), &SKELMO_JOINT_NAMES);
    }

    #[test]
    fn rodrigues_is_a_rotation_about_the_axis() {
        let r = rodrigues([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let v = mat_vec(&r, [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12 && v[2].abs() < 1e-12);
        let r = rodrigues([0.3, -0.2, 0.5]);
        let rt: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| r[j][i]));
        let i = mat_mul(&r, &rt);
        for (a, row) in i.iter().enumerate() {
            for (b, v) in row.iter().enumerate() {
                assert!((v - f64::from(u8::from(a == b))).abs() < 1e-12);
            }
        }
        assert_eq!(rodrigues([0.0; 3])[1], [0.0, 1.0, 0.0]);
    }

    #[test]
    fn fortran_order_is_transposed() {
        // [[1, 2, 3], [4, 5, 6]] in Fortran order is 1 4 2 5 3 6.
        assert_eq!(
            fortran_to_c(vec![1, 4, 2, 5, 3, 6], &[2, 3]),
            vec![1, 2, 3, 4, 5, 6]
        );
        assert_eq!(unravel(5, &[2, 3]), vec![1, 2]);
    }

    #[test]
    fn extending_the_time_base_reindexes_tracks() {
        let mut s = Scene {
            id: "s".into(),
            source: SOURCE.into(),
            split: None,
            timestamps_us: vec![0, 100_000],
            pedestrians: vec![],
            vehicles: vec![crate::scene::VehicleTrack {
                id: "v".into(),
                category: None,
                boxes: vec![
                    None,
                    Some(crate::geometry::VehicleBox {
                        center: [1.0, 2.0, 0.0],
                        length: 4.0,
                        width: 2.0,
                        height: 1.5,
                        heading: 0.0,
                    }),
                ],
            }],
            box_tracks: vec![],
            interactions: Default::default(),
        };
        extend_time_base(&mut s, [33_333, 66_667, 100_000]);
        assert_eq!(s.timestamps_us, vec![0, 33_333, 66_667, 100_000]);
        let present: Vec<bool> = s.vehicles[0].boxes.iter().map(Option::is_some).collect();
        assert_eq!(present, vec![false, false, false, true]);
    }
}
