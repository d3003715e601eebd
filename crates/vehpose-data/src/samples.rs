//! Sample sets on disk (SPEC §4): a window store per split that holds every pedestrian pose
//! and vehicle box a window's samples use, once, and per condition (N_p, K) and split a
//! small table of references into it. Training memory-maps the store and builds each
//! normalised sample on access, so the samples of all conditions cost about as much disk as
//! the windows themselves instead of one copy per condition (21 GB → 1.3 GB at
//! Waymo-3DSkelMo scale).
//!
//! Layout of a sample folder:
//! ```text
//! OUT/segmentation.json                     what was run: protocol, thresholds, splits, counts
//! OUT/windows/train/index.json              WindowsIndex: shards, windows, rows
//! OUT/windows/train/shard-00000.safetensors
//!     poses            f32 [rows_p, T, 15, 3]  pedestrian poses, minus the window origin
//!     boxes            f32 [rows_v, T, 7]      center xyz (minus the origin), length, width,
//!                                              height, heading
//!     origin           f64 [n_w, 3]            world position subtracted in the window
//!     pedestrian_first u32 [n_w + 1]           first pose row of each window (and the end)
//!     vehicle_first    u32 [n_w + 1]           first box row of each window (and the end)
//!     vehicle_effect   f32 [rows_p, t_out, 3] (synthetic sets only) per pedestrian and
//!                                              forecast frame: the pelvis with minus without
//!                                              the vehicles (NaN for a window without)
//! OUT/windows/train/shard-00000.keys.json   per window: scene, start frame, agent ids
//!                                           (and the vehicle that causes each effect)
//! OUT/np2_k3/train/index.json               SampleIndex of one condition and split
//! OUT/np2_k3/train/samples.safetensors
//!     window      u32 [n]        window number in the split's store
//!     pedestrians u32 [n, N_p]   pedestrians of the window, in group order
//!     vehicles    u32 [n, K]     vehicles of the window, nearest first (absent when K = 0)
//!     offset      f64 [n, 3]     the normalising translation (SPEC §4)
//! ```
//! Tensors with no element are left out of a file.

use crate::error::{Error, Result};
use crate::geometry::VehicleBox;
use crate::protocol::Protocol;
use crate::scene::{Scene, Split};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A sample condition: N_p pedestrians and K vehicles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Condition {
    pub np: usize,
    pub k: usize,
}

impl Condition {
    /// Folder name, e.g. `np2_k3`.
    pub fn dir_name(self) -> String {
        format!("np{}_k{}", self.np, self.k)
    }

    /// Parses `"2,3"` (N_p, K).
    pub fn parse(s: &str) -> Option<Self> {
        let (a, b) = s.split_once(',')?;
        Some(Self {
            np: a.trim().parse().ok()?,
            k: b.trim().parse().ok()?,
        })
    }
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "N_p={} K={}", self.np, self.k)
    }
}

use crate::geometry::CORNER_VALUES;
use crate::skeleton::{POSE_VALUES, Skeleton};

/// Folder of the window stores inside a sample folder.
pub const WINDOWS_DIR: &str = "windows";
/// Values stored per vehicle box and frame: center xyz, length, width, height, heading.
pub const BOX_VALUES: usize = 7;

/// One window of a scene as stored: the poses and boxes its samples use, relative to
/// `origin` so that `f32` keeps millimetres whatever the world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowData {
    pub scene: String,
    /// First frame of the window in the (resampled) scene.
    pub start: usize,
    /// World position subtracted from every stored coordinate.
    pub origin: [f64; 3],
    pub pedestrians: Vec<String>,
    pub vehicles: Vec<String>,
    /// `[P][T][15][3]`.
    pub poses: Vec<f32>,
    /// `[V][T][7]`.
    pub boxes: Vec<f32>,
    /// Per pedestrian, the vehicle effect over the forecast frames after the last observed
    /// one (synthetic scenes with effects; `None` elsewhere).
    pub effects: Option<Vec<crate::interactions::EffectAt>>,
}

impl WindowData {
    /// Window `start..start + frames` of `scene` with the given pedestrian and vehicle
    /// tracks, which must be present at every frame of it. The origin is the mean root of
    /// the pedestrians at the first frame.
    pub fn from_scene(
        scene: &Scene,
        start: usize,
        frames: usize,
        pedestrians: &[usize],
        vehicles: &[usize],
    ) -> Self {
        let range = start..start + frames;
        let origin = scene.mean_root(pedestrians, start);
        let mut poses = Vec::with_capacity(pedestrians.len() * frames * POSE_VALUES);
        for &p in pedestrians {
            for pose in &scene.pedestrians[p].poses[range.clone()] {
                for j in pose.expect("present in window") {
                    poses.extend((0..3).map(|a| (j[a] - origin[a]) as f32));
                }
            }
        }
        let mut boxes = Vec::with_capacity(vehicles.len() * frames * BOX_VALUES);
        for &v in vehicles {
            for b in &scene.vehicles[v].boxes[range.clone()] {
                let b = b.expect("present in window");
                boxes.extend((0..3).map(|a| (b.center[a] - origin[a]) as f32));
                boxes.extend([b.length, b.width, b.height, b.heading].map(|x| x as f32));
            }
        }
        Self {
            scene: scene.id.clone(),
            start,
            origin,
            pedestrians: scene.pedestrian_ids(pedestrians),
            vehicles: scene.vehicle_ids(vehicles),
            poses,
            boxes,
            effects: None,
        }
    }

    /// The vehicle effects of `scene`'s `pedestrians` over the `t_out` frames after frame
    /// `last_observed`; `None` when the scene has none (real data) or not that far.
    pub fn scene_effects(
        scene: &Scene,
        pedestrians: &[usize],
        last_observed: usize,
        t_out: usize,
    ) -> Option<Vec<crate::interactions::EffectAt>> {
        let fx = scene.interactions.effects.as_ref()?;
        pedestrians
            .iter()
            .map(|&p| fx.at(&scene.pedestrians[p].id, last_observed, t_out))
            .collect()
    }
}

/// What caused a window pedestrian's vehicle effect (`WindowKey::effects`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectCause {
    /// The vehicle whose removal alone moves the pelvis most at the last horizon.
    pub cause: Option<String>,
    /// By how much (m).
    pub cause_m: f64,
}

/// Where a window came from (one entry of a shard's `keys.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowKey {
    pub scene: String,
    pub start: usize,
    pub pedestrians: Vec<String>,
    pub vehicles: Vec<String>,
    /// Per pedestrian, the cause of its vehicle effect (windows with effects only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effects: Option<Vec<EffectCause>>,
}

/// Where a sample came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleKey {
    pub scene: String,
    pub start: usize,
    pub pedestrians: Vec<String>,
    pub vehicles: Vec<String>,
    /// Per pedestrian, the cause of its vehicle effect (synthetic samples only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effects: Option<Vec<EffectCause>>,
}

/// One shard of a window store.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowShardEntry {
    pub file: String,
    pub keys: String,
    pub windows: usize,
    pub pedestrian_rows: usize,
    pub vehicle_rows: usize,
    /// `sha256:<hex>` of `file`, checked when the store is opened (absent in stores
    /// written before it was recorded, which open unchecked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
    /// `sha256:<hex>` of `keys`, checked whenever the keys are read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keys_sha256: Option<String>,
}

/// The index of one split's window store (`windows/{split}/index.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowsIndex {
    pub format: String,
    pub version: u32,
    pub split: Split,
    pub frames: usize,
    pub windows: usize,
    pub source_manifest_hash: String,
    /// The joint layout of the poses (the scene set's; left out for the SPEC §1 one).
    #[serde(default, skip_serializing_if = "is_mrt")]
    pub skeleton: Skeleton,
    /// Forecast frames of the stored vehicle effects (0: none, as for real data).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub effect_frames: usize,
    pub shards: Vec<WindowShardEntry>,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn is_mrt(s: &Skeleton) -> bool {
    *s == Skeleton::Mrt
}

/// The index of one condition and split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleIndex {
    pub format: String,
    pub version: u32,
    pub condition: Condition,
    pub split: Split,
    pub count: usize,
    pub frames: usize,
    pub protocol: Protocol,
    pub group_radius: f64,
    pub vehicle_radius: f64,
    pub stride: usize,
    pub source_manifest_hash: String,
    /// The joint layout of the poses (the scene set's; left out for the SPEC §1 one).
    #[serde(default, skip_serializing_if = "is_mrt")]
    pub skeleton: Skeleton,
    /// The window store the samples refer to, relative to the sample folder.
    pub windows: String,
    pub file: String,
    /// `sha256:<hex>` of `file`, checked when the set is opened (absent in sets written
    /// before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
}

fn bytes_of<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

fn st_err(path: &Path) -> impl Fn(safetensors::SafeTensorError) -> Error + '_ {
    move |e| Error::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// `sha256:<hex>` of `bytes`.
fn sha256_of(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    let digest = Sha256::digest(bytes);
    let mut hex = String::with_capacity(7 + 64);
    hex.push_str("sha256:");
    for b in digest {
        hex.push_str(&format!("{b:02x}"));
    }
    hex
}

/// Checks `bytes` of the file `path` against the `recorded` hash, if one was recorded: a
/// flipped byte in a shard otherwise gives other numbers silently.
fn check_sha256(path: &Path, bytes: &[u8], recorded: Option<&str>) -> Result<()> {
    match recorded {
        Some(want) if sha256_of(bytes) != want => Err(Error::schema(
            path,
            format!(
                "content hash mismatch: the index records {want}, the file hashes to {}; it \
                 changed since it was written (segment the scenes again)",
                sha256_of(bytes)
            ),
        )),
        _ => Ok(()),
    }
}

/// Writes `tensors` (name, dtype, shape, bytes) as a safetensors file, leaving out the
/// empty ones; returns the file's `sha256:<hex>`.
fn write_tensors(path: &Path, tensors: Vec<(&str, Dtype, Vec<usize>, &[u8])>) -> Result<String> {
    let mut views = Vec::new();
    for (name, dtype, shape, data) in tensors {
        if shape.iter().product::<usize>() > 0 {
            views.push((
                name,
                TensorView::new(dtype, shape, data).map_err(st_err(path))?,
            ));
        }
    }
    // Serialised in memory and written like every other output file: `serialize_to_file`
    // goes through a temporary file created mode 0600, which the rename kept.
    let bytes = safetensors::serialize(views, None).map_err(st_err(path))?;
    crate::staging::write_file_atomic(path, &bytes)?;
    Ok(sha256_of(&bytes))
}

/// Writes `value` as JSON to `path`; returns the file's `sha256:<hex>`.
fn write_json<T: Serialize>(path: &Path, value: &T, pretty: bool) -> Result<String> {
    let bytes = if pretty {
        serde_json::to_vec_pretty(value)
    } else {
        serde_json::to_vec(value)
    }
    .expect("index serialises");
    std::fs::write(path, &bytes).map_err(|e| Error::io(path, e))?;
    Ok(sha256_of(&bytes))
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    read_json_checked(path, None)
}

/// Reads JSON from `path`, first checking its bytes against the `recorded` hash.
fn read_json_checked<T: serde::de::DeserializeOwned>(
    path: &Path,
    recorded: Option<&str>,
) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    check_sha256(path, &bytes, recorded)?;
    serde_json::from_slice(&bytes).map_err(|e| Error::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Streams the windows of one split into shards of about `shard_bytes`.
pub struct WindowWriter {
    dir: PathBuf,
    index: WindowsIndex,
    shard_bytes: usize,
    poses: Vec<f32>,
    boxes: Vec<f32>,
    origins: Vec<f64>,
    ped_first: Vec<u32>,
    veh_first: Vec<u32>,
    keys: Vec<WindowKey>,
    effects: Vec<f32>,
}

impl WindowWriter {
    /// Stores the windows' vehicle effects over `t_out` forecast frames (NaN for a window
    /// without); call before the first window.
    pub fn store_effects(&mut self, t_out: usize) {
        self.index.effect_frames = t_out;
    }

    /// A writer into `dir` (created) for windows of `frames` frames of poses in `skeleton`.
    pub fn new(
        dir: PathBuf,
        split: Split,
        frames: usize,
        source_manifest_hash: String,
        skeleton: Skeleton,
        shard_bytes: usize,
    ) -> Result<Self> {
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(Self {
            dir,
            index: WindowsIndex {
                format: "vehpose-windows".into(),
                version: 1,
                split,
                frames,
                windows: 0,
                source_manifest_hash,
                skeleton,
                effect_frames: 0,
                shards: Vec::new(),
            },
            shard_bytes: shard_bytes.max(1),
            poses: Vec::new(),
            boxes: Vec::new(),
            origins: Vec::new(),
            ped_first: vec![0],
            veh_first: vec![0],
            keys: Vec::new(),
            effects: Vec::new(),
        })
    }

    /// Adds a window; returns its number in the store.
    pub fn push(&mut self, w: WindowData) -> Result<u32> {
        let t = self.index.frames;
        if w.poses.len() != w.pedestrians.len() * t * POSE_VALUES
            || w.boxes.len() != w.vehicles.len() * t * BOX_VALUES
        {
            return Err(Error::Invalid(format!(
                "window at frame {} of scene {:?} does not have {t} frames per agent",
                w.start, w.scene
            )));
        }
        let id = self.index.windows;
        self.poses.extend_from_slice(&w.poses);
        self.boxes.extend_from_slice(&w.boxes);
        self.origins.extend_from_slice(&w.origin);
        self.ped_first
            .push((self.poses.len() / (t * POSE_VALUES)) as u32);
        self.veh_first
            .push((self.boxes.len() / (t * BOX_VALUES)) as u32);
        let h = self.index.effect_frames;
        let mut causes = None;
        if h > 0 {
            match &w.effects {
                Some(fx)
                    if fx.len() == w.pedestrians.len() && fx.iter().all(|e| e.delta.len() == h) =>
                {
                    for e in fx {
                        self.effects
                            .extend(e.delta.iter().flatten().map(|&v| v as f32));
                    }
                    causes = Some(
                        fx.iter()
                            .map(|e| EffectCause {
                                cause: e.cause.clone(),
                                cause_m: e.cause_m,
                            })
                            .collect(),
                    );
                }
                _ => self
                    .effects
                    .extend(std::iter::repeat_n(f32::NAN, w.pedestrians.len() * h * 3)),
            }
        }
        self.keys.push(WindowKey {
            scene: w.scene,
            start: w.start,
            pedestrians: w.pedestrians,
            vehicles: w.vehicles,
            effects: causes,
        });
        self.index.windows += 1;
        if (self.poses.len() + self.boxes.len()) * 4 >= self.shard_bytes {
            self.flush()?;
        }
        u32::try_from(id).map_err(|_| Error::Invalid("more than 2^32 windows in a split".into()))
    }

    fn flush(&mut self) -> Result<()> {
        let n = self.keys.len();
        if n == 0 {
            return Ok(());
        }
        let t = self.index.frames;
        let k = self.index.shards.len();
        let file = format!("shard-{k:05}.safetensors");
        let keys = format!("shard-{k:05}.keys.json");
        let rows_p = *self.ped_first.last().unwrap() as usize;
        let rows_v = *self.veh_first.last().unwrap() as usize;
        let sha256 = write_tensors(
            &self.dir.join(&file),
            vec![
                (
                    "poses",
                    Dtype::F32,
                    vec![rows_p, t, 15, 3],
                    bytes_of(&self.poses),
                ),
                (
                    "boxes",
                    Dtype::F32,
                    vec![rows_v, t, BOX_VALUES],
                    bytes_of(&self.boxes),
                ),
                ("origin", Dtype::F64, vec![n, 3], bytes_of(&self.origins)),
                (
                    "pedestrian_first",
                    Dtype::U32,
                    vec![n + 1],
                    bytes_of(&self.ped_first),
                ),
                (
                    "vehicle_first",
                    Dtype::U32,
                    vec![n + 1],
                    bytes_of(&self.veh_first),
                ),
                (
                    "vehicle_effect",
                    Dtype::F32,
                    vec![rows_p, self.index.effect_frames, 3],
                    bytes_of(&self.effects),
                ),
            ],
        )?;
        let keys_sha256 = write_json(&self.dir.join(&keys), &self.keys, false)?;
        self.index.shards.push(WindowShardEntry {
            file,
            keys,
            windows: n,
            pedestrian_rows: rows_p,
            vehicle_rows: rows_v,
            sha256: Some(sha256),
            keys_sha256: Some(keys_sha256),
        });
        self.poses.clear();
        self.boxes.clear();
        self.origins.clear();
        self.ped_first.truncate(1);
        self.veh_first.truncate(1);
        self.keys.clear();
        self.effects.clear();
        Ok(())
    }

    /// Writes the last shard and the index.
    pub fn finish(mut self) -> Result<WindowsIndex> {
        self.flush()?;
        write_json(&self.dir.join("index.json"), &self.index, true)?;
        Ok(self.index)
    }
}

/// Collects the samples of one condition and split as references into a window store.
pub struct SampleWriter {
    dir: PathBuf,
    index: SampleIndex,
    windows: Vec<u32>,
    pedestrians: Vec<u32>,
    vehicles: Vec<u32>,
    offsets: Vec<f64>,
}

impl SampleWriter {
    /// A writer into `dir` (created) for samples described by `index` (its count is
    /// filled in as samples arrive).
    pub fn new(dir: PathBuf, index: SampleIndex) -> Result<Self> {
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(Self {
            dir,
            index,
            windows: Vec::new(),
            pedestrians: Vec::new(),
            vehicles: Vec::new(),
            offsets: Vec::new(),
        })
    }

    /// Adds one sample: window `window` of the store, its pedestrians and vehicles by
    /// position in the window, and the normalising offset.
    pub fn push(
        &mut self,
        window: u32,
        pedestrians: &[u32],
        vehicles: &[u32],
        offset: [f64; 3],
    ) -> Result<()> {
        let c = self.index.condition;
        if pedestrians.len() != c.np || vehicles.len() != c.k {
            return Err(Error::Invalid(format!(
                "a sample with {} pedestrians and {} vehicles is not of condition {c}",
                pedestrians.len(),
                vehicles.len()
            )));
        }
        self.windows.push(window);
        self.pedestrians.extend_from_slice(pedestrians);
        self.vehicles.extend_from_slice(vehicles);
        self.offsets.extend_from_slice(&offset);
        self.index.count += 1;
        Ok(())
    }

    /// Writes the references and the index; returns the index.
    pub fn finish(mut self) -> Result<SampleIndex> {
        let n = self.index.count;
        let c = self.index.condition;
        let sha256 = write_tensors(
            &self.dir.join(&self.index.file),
            vec![
                ("window", Dtype::U32, vec![n], bytes_of(&self.windows)),
                (
                    "pedestrians",
                    Dtype::U32,
                    vec![n, c.np],
                    bytes_of(&self.pedestrians),
                ),
                (
                    "vehicles",
                    Dtype::U32,
                    vec![n, c.k],
                    bytes_of(&self.vehicles),
                ),
                ("offset", Dtype::F64, vec![n, 3], bytes_of(&self.offsets)),
            ],
        )?;
        self.index.sha256 = Some(sha256);
        write_json(&self.dir.join("index.json"), &self.index, true)?;
        Ok(self.index)
    }
}

/// Copies tensor `name` of `st` into a vector, checking dtype and shape; an absent tensor
/// is accepted when `shape` has no element.
fn tensor_vec<T: bytemuck::Pod>(
    path: &Path,
    st: &SafeTensors,
    name: &str,
    dtype: Dtype,
    shape: &[usize],
) -> Result<Vec<T>> {
    let Some(range) = tensor_range(path, st, None, name, dtype, shape)? else {
        return Ok(Vec::new());
    };
    let t = st.tensor(name).map_err(st_err(path))?;
    debug_assert_eq!(t.data().len(), range.len());
    Ok(read_values(t.data()))
}

/// The byte range of tensor `name` inside `base` (the mapped file), or `None` for an
/// absent, empty tensor.
fn tensor_range(
    path: &Path,
    st: &SafeTensors,
    base: Option<&[u8]>,
    name: &str,
    dtype: Dtype,
    shape: &[usize],
) -> Result<Option<std::ops::Range<usize>>> {
    let t = match st.tensor(name) {
        Ok(t) => t,
        Err(_) if shape.iter().product::<usize>() == 0 => return Ok(None),
        Err(e) => {
            return Err(Error::Format {
                path: path.to_path_buf(),
                message: format!("tensor {name}: {e}"),
            });
        }
    };
    if t.shape() != shape || t.dtype() != dtype {
        return Err(Error::schema(
            path,
            format!(
                "tensor {name} is {:?} {:?}, the index says {dtype:?} {shape:?}",
                t.dtype(),
                t.shape()
            ),
        ));
    }
    let start = base.map_or(0, |b| t.data().as_ptr() as usize - b.as_ptr() as usize);
    Ok(Some(start..start + t.data().len()))
}

/// Values of a little-endian byte slice, aligned or not.
fn read_values<T: bytemuck::Pod>(bytes: &[u8]) -> Vec<T> {
    match bytemuck::try_cast_slice(bytes) {
        Ok(v) => v.to_vec(),
        Err(_) => bytes
            .chunks_exact(std::mem::size_of::<T>())
            .map(bytemuck::pod_read_unaligned)
            .collect(),
    }
}

struct WindowShard {
    map: memmap2::Mmap,
    poses: std::ops::Range<usize>,
    boxes: std::ops::Range<usize>,
    /// `vehicle_effect` (empty without effects).
    effects: std::ops::Range<usize>,
    origin: Vec<f64>,
    ped_first: Vec<u32>,
    veh_first: Vec<u32>,
    /// Number of the shard's first window in the store.
    first: usize,
    keys_path: PathBuf,
    keys_sha256: Option<String>,
    /// The keys, read and checked on first use (evaluation asks for every sample's).
    keys: std::sync::OnceLock<Vec<WindowKey>>,
}

impl WindowShard {
    /// The shard's window keys, checked against their hash and the shard's window count.
    fn keys(&self) -> Result<&[WindowKey]> {
        if let Some(k) = self.keys.get() {
            return Ok(k);
        }
        let keys: Vec<WindowKey> = read_json_checked(&self.keys_path, self.keys_sha256.as_deref())?;
        let n = self.ped_first.len() - 1;
        if keys.len() != n {
            return Err(Error::schema(
                &self.keys_path,
                format!("holds {} keys for the shard's {n} windows", keys.len()),
            ));
        }
        Ok(self.keys.get_or_init(|| keys))
    }
}

/// `dir/name` for a file `name` read from the index `ipath`, which must be a plain file name:
/// an edited index must not make vehpose read files outside the store (`../../etc/passwd`).
fn file_in(dir: &Path, name: &str, ipath: &Path) -> Result<PathBuf> {
    let plain = Path::new(name)
        .file_name()
        .is_some_and(|f| f == std::ffi::OsStr::new(name));
    if !plain || name.starts_with('.') {
        return Err(Error::schema(
            ipath,
            format!("{name:?} is not a file name inside {}", dir.display()),
        ));
    }
    Ok(dir.join(name))
}

/// The arrays of one window-store shard ([`WindowStore::shard`]), as stored (SPEC §5): the
/// rows of the shard's windows' pedestrians and vehicles, relative to each window's origin.
#[derive(Debug, Clone, Copy)]
pub struct ShardView<'a> {
    /// The store's number of the shard's first window.
    pub first_window: usize,
    /// `[pedestrian_rows][T][15][3]` float32, little-endian bytes (not necessarily aligned).
    pub poses: &'a [u8],
    /// `[vehicle_rows][T][7]` float32, little-endian bytes: centre x y z, length, width,
    /// height, heading.
    pub boxes: &'a [u8],
    /// `[windows][3]`: each window's origin in the world frame.
    pub origin: &'a [f64],
    /// `[windows + 1]`: each window's first pedestrian row, then the number of rows.
    pub pedestrian_first: &'a [u32],
    /// `[windows + 1]`: each window's first vehicle row, then the number of rows.
    pub vehicle_first: &'a [u32],
}

/// A memory-mapped window store of one split.
pub struct WindowStore {
    dir: PathBuf,
    index: WindowsIndex,
    shards: Vec<WindowShard>,
}

impl WindowStore {
    /// Opens the store in `dir` (`OUT/windows/{split}`), checking every shard against the
    /// index.
    pub fn open(dir: &Path) -> Result<Self> {
        let ipath = dir.join("index.json");
        let index: WindowsIndex = read_json(&ipath)?;
        if index.format != "vehpose-windows" {
            return Err(Error::schema(
                &ipath,
                format!("not a vehpose window store index ({:?})", index.format),
            ));
        }
        let t = index.frames;
        let mut shards = Vec::with_capacity(index.shards.len());
        let mut first = 0;
        for s in &index.shards {
            let p = file_in(dir, &s.file, &ipath)?;
            let keys_path = file_in(dir, &s.keys, &ipath)?;
            let f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
            // SAFETY: the shard is a finished file that vehpose does not modify while open.
            let map = unsafe { memmap2::Mmap::map(&f) }.map_err(|e| Error::io(&p, e))?;
            check_sha256(&p, &map, s.sha256.as_deref())?;
            let st = SafeTensors::deserialize(&map).map_err(st_err(&p))?;
            let (n, rp, rv) = (s.windows, s.pedestrian_rows, s.vehicle_rows);
            let poses = tensor_range(&p, &st, Some(&map), "poses", Dtype::F32, &[rp, t, 15, 3])?
                .unwrap_or(0..0);
            let boxes = tensor_range(
                &p,
                &st,
                Some(&map),
                "boxes",
                Dtype::F32,
                &[rv, t, BOX_VALUES],
            )?
            .unwrap_or(0..0);
            let effects = tensor_range(
                &p,
                &st,
                Some(&map),
                "vehicle_effect",
                Dtype::F32,
                &[rp, index.effect_frames, 3],
            )?
            .unwrap_or(0..0);
            let origin = tensor_vec(&p, &st, "origin", Dtype::F64, &[n, 3])?;
            let ped_first: Vec<u32> =
                tensor_vec(&p, &st, "pedestrian_first", Dtype::U32, &[n + 1])?;
            let veh_first: Vec<u32> = tensor_vec(&p, &st, "vehicle_first", Dtype::U32, &[n + 1])?;
            for (name, v, rows) in [
                ("pedestrian_first", &ped_first, rp),
                ("vehicle_first", &veh_first, rv),
            ] {
                if v[0] != 0 || v[n] as usize != rows || v.windows(2).any(|w| w[0] > w[1]) {
                    return Err(Error::schema(
                        &p,
                        format!("{name} is not an increasing row index from 0 to {rows}"),
                    ));
                }
            }
            drop(st);
            shards.push(WindowShard {
                map,
                poses,
                boxes,
                effects,
                origin,
                ped_first,
                veh_first,
                first,
                keys_path,
                keys_sha256: s.keys_sha256.clone(),
                keys: std::sync::OnceLock::new(),
            });
            first += n;
        }
        if first != index.windows {
            return Err(Error::schema(
                &ipath,
                format!(
                    "shards hold {first} windows but the index says {}",
                    index.windows
                ),
            ));
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            index,
            shards,
        })
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.index.windows
    }

    /// Whether the store has no window.
    pub fn is_empty(&self) -> bool {
        self.index.windows == 0
    }

    /// The index read at open.
    pub fn index(&self) -> &WindowsIndex {
        &self.index
    }

    /// Shard and position in it of window `w` (< len).
    fn locate(&self, w: usize) -> (&WindowShard, usize) {
        let s = match self.shards.binary_search_by(|s| s.first.cmp(&w)) {
            Ok(k) => k,
            Err(k) => k - 1,
        };
        (&self.shards[s], w - self.shards[s].first)
    }

    /// Pedestrians and vehicles of window `w`.
    fn agents(&self, w: usize) -> (usize, usize) {
        let (s, l) = self.locate(w);
        (
            (s.ped_first[l + 1] - s.ped_first[l]) as usize,
            (s.veh_first[l + 1] - s.veh_first[l]) as usize,
        )
    }

    /// Number of shards.
    pub fn shard_count(&self) -> usize {
        self.shards.len()
    }

    /// The arrays of shard `s` (< [`Self::shard_count`]), borrowed from its memory map:
    /// what a reader outside Rust views without a copy.
    pub fn shard(&self, s: usize) -> ShardView<'_> {
        let shard = &self.shards[s];
        ShardView {
            first_window: shard.first,
            poses: &shard.map[shard.poses.clone()],
            boxes: &shard.map[shard.boxes.clone()],
            origin: &shard.origin,
            pedestrian_first: &shard.ped_first,
            vehicle_first: &shard.veh_first,
        }
    }

    /// The key of window `w`.
    pub fn key(&self, w: usize) -> Result<WindowKey> {
        if w >= self.len() {
            return Err(Error::Invalid(format!(
                "window {w} out of range: {} has {} windows",
                self.dir.display(),
                self.len()
            )));
        }
        let (s, l) = self.locate(w);
        Ok(s.keys()?[l].clone())
    }
}

/// A sample set of one condition and split: random access by index and batches. The
/// references are read at open; poses and boxes are read from the memory-mapped window
/// store on access, normalised, and the box corners computed (Waymo order).
pub struct SampleSet {
    dir: PathBuf,
    index: SampleIndex,
    store: WindowStore,
    windows: Vec<u32>,
    pedestrians: Vec<u32>,
    vehicles: Vec<u32>,
    offsets: Vec<f64>,
}

/// The references of a [`SampleSet`]'s samples into its window store
/// ([`SampleSet::references`]).
#[derive(Debug, Clone, Copy)]
pub struct SampleReferences<'a> {
    pub windows: &'a [u32],
    pub pedestrians: &'a [u32],
    pub vehicles: &'a [u32],
    pub offsets: &'a [f64],
}

/// One sample read from a set.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleData {
    /// `[N_p][T][15][3]`.
    pub poses: Vec<f32>,
    /// `[K][T][8][3]`.
    pub corners: Vec<f32>,
    pub offset: [f64; 3],
}

/// A batch of samples of one condition, row-major `[B][...]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    pub size: usize,
    pub condition: Condition,
    pub frames: usize,
    /// `[B][N_p][T][15][3]`.
    pub poses: Vec<f32>,
    /// `[B][K][T][8][3]`.
    pub corners: Vec<f32>,
    /// `[B][3]`.
    pub offsets: Vec<f64>,
}

/// Checks a sample index's metadata against itself, its window store and the folder's
/// segmentation report (where there is one): an edited protocol, radius or count would
/// otherwise pass silently into every report and every run trained on the set.
fn check_index(root: &Path, ipath: &Path, index: &SampleIndex, store: &WindowStore) -> Result<()> {
    use crate::protocol::SegmentConfig;
    use crate::report::{REPORT_FILE, read_report};
    let bad = |m: String| Err(Error::schema(ipath, m));
    let config = SegmentConfig {
        protocol: index.protocol.clone(),
        stride: index.stride,
        group_radius: index.group_radius,
        vehicle_radius: index.vehicle_radius,
        max_peds: index.condition.np.max(1),
        max_vehicles: index.condition.k,
    };
    if let Err(e) = config.validate() {
        return bad(e.to_string());
    }
    if index.frames != index.protocol.window() {
        return bad(format!(
            "{} frames per sample, but its protocol's window is {}",
            index.frames,
            index.protocol.window()
        ));
    }
    let w = &store.index;
    if w.frames != index.frames {
        return bad(format!(
            "samples of {} frames refer to windows of {}",
            index.frames, w.frames
        ));
    }
    if w.split != index.split || w.source_manifest_hash != index.source_manifest_hash {
        return bad(format!(
            "refers to the {} windows of scene set {}, not to {} windows of {}",
            w.split, w.source_manifest_hash, index.split, index.source_manifest_hash
        ));
    }
    if w.skeleton != index.skeleton {
        return bad(format!(
            "says its poses are in the {} skeleton, but its window store's are in the {}",
            index.skeleton, w.skeleton
        ));
    }
    if !root.join(REPORT_FILE).is_file() {
        return Ok(());
    }
    let report = read_report(root)?;
    let c = &report.config;
    let counted = report.count(
        index.condition.np,
        index.condition.k,
        index.split,
        c.vehicle_radius,
    );
    let same = c.protocol == index.protocol
        && c.stride == index.stride
        && c.group_radius == index.group_radius
        && c.vehicle_radius == index.vehicle_radius
        && report.source_manifest_hash == index.source_manifest_hash
        && report.skeleton == index.skeleton;
    if !same || counted != index.count {
        return bad(format!(
            "differs from {}: {} samples ({} in the report), protocol {}, stride {}, radii {} \
             and {} m, scene set {} (report: {}, {}, {} and {} m, {}); it was edited or \
             copied from another segmentation (segment the scenes again)",
            root.join(REPORT_FILE).display(),
            index.count,
            counted,
            index.protocol.name,
            index.stride,
            index.group_radius,
            index.vehicle_radius,
            index.source_manifest_hash,
            c.protocol.name,
            c.stride,
            c.group_radius,
            c.vehicle_radius,
            report.source_manifest_hash
        ));
    }
    Ok(())
}

/// The conditions whose `split` a sample folder holds, in order.
pub fn conditions_in(root: &Path, split: Split) -> Vec<Condition> {
    let Ok(entries) = std::fs::read_dir(root) else {
        return Vec::new();
    };
    let mut found: Vec<Condition> = entries
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            let (np, k) = name.strip_prefix("np")?.split_once("_k")?;
            let c = Condition {
                np: np.parse().ok()?,
                k: k.parse().ok()?,
            };
            (c.dir_name() == name
                && root
                    .join(&name)
                    .join(split.as_str())
                    .join("index.json")
                    .is_file())
            .then_some(c)
        })
        .collect();
    found.sort();
    found
}

/// The error of a sample folder without `condition`'s `split`: which conditions it has.
fn missing_condition(root: &Path, condition: Condition, split: Split) -> Error {
    let have = conditions_in(root, split);
    let list = if have.is_empty() {
        "none: is it a folder written by `vehpose segment` (without --counts-only)?".to_string()
    } else {
        have.iter()
            .map(|c| format!("{},{}", c.np, c.k))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let message = format!(
        "no {split} samples of condition {},{} ({condition}); the conditions it holds {split} samples of are {list}",
        condition.np, condition.k
    );
    Error::io(
        root,
        std::io::Error::new(std::io::ErrorKind::NotFound, message),
    )
}

impl SampleSet {
    /// Opens `root/np{N}_k{K}/{split}` and the window store it refers to, checking every
    /// reference against the store.
    pub fn open(root: &Path, condition: Condition, split: Split) -> Result<Self> {
        let dir = root.join(condition.dir_name()).join(split.as_str());
        let ipath = dir.join("index.json");
        if !ipath.is_file() && root.is_dir() {
            return Err(missing_condition(root, condition, split));
        }
        let index: SampleIndex = read_json(&ipath)?;
        if index.format != "vehpose-samples" || index.version != 2 {
            return Err(Error::schema(
                &ipath,
                format!(
                    "not a vehpose sample index of version 2 ({:?} version {}); segment the scenes again",
                    index.format, index.version
                ),
            ));
        }
        if index.condition != condition || index.split != split {
            return Err(Error::schema(
                &ipath,
                format!(
                    "holds {} {} instead of {condition} {split}",
                    index.condition, index.split
                ),
            ));
        }
        let rel = Path::new(&index.windows);
        if rel.is_absolute() || rel.components().any(|c| c.as_os_str() == "..") {
            return Err(Error::schema(
                &ipath,
                format!(
                    "window store {:?} is outside the sample folder",
                    index.windows
                ),
            ));
        }
        let store = WindowStore::open(&root.join(rel))?;
        check_index(root, &ipath, &index, &store)?;
        let path = file_in(&dir, &index.file, &ipath)?;
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        check_sha256(&path, &bytes, index.sha256.as_deref())?;
        let st = SafeTensors::deserialize(&bytes).map_err(st_err(&path))?;
        let (n, c) = (index.count, condition);
        let windows: Vec<u32> = tensor_vec(&path, &st, "window", Dtype::U32, &[n])?;
        let pedestrians = tensor_vec(&path, &st, "pedestrians", Dtype::U32, &[n, c.np])?;
        let vehicles = tensor_vec(&path, &st, "vehicles", Dtype::U32, &[n, c.k])?;
        let offsets = tensor_vec(&path, &st, "offset", Dtype::F64, &[n, 3])?;
        for (i, &w) in windows.iter().enumerate() {
            let bad = |m: String| Err(Error::record(&path, format!("sample {i}"), m));
            if w as usize >= store.len() {
                return bad(format!(
                    "window {w} is not in the store ({} windows)",
                    store.len()
                ));
            }
            let (np, nv) = store.agents(w as usize);
            if let Some(p) = pedestrians[i * c.np..(i + 1) * c.np]
                .iter()
                .find(|&&p| p as usize >= np)
            {
                return bad(format!("pedestrian {p} of window {w}, which has {np}"));
            }
            if let Some(v) = vehicles[i * c.k..(i + 1) * c.k]
                .iter()
                .find(|&&v| v as usize >= nv)
            {
                return bad(format!("vehicle {v} of window {w}, which has {nv}"));
            }
        }
        Ok(Self {
            dir,
            index,
            store,
            windows,
            pedestrians,
            vehicles,
            offsets,
        })
    }

    /// The index read at open.
    pub fn index(&self) -> &SampleIndex {
        &self.index
    }

    /// The joint layout of the samples' poses.
    pub fn skeleton(&self) -> Skeleton {
        self.index.skeleton
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.index.count
    }

    /// Whether the set has no sample.
    pub fn is_empty(&self) -> bool {
        self.index.count == 0
    }

    /// Folder of the set.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn check(&self, i: usize) -> Result<()> {
        if i >= self.len() {
            return Err(Error::Invalid(format!(
                "sample {i} out of range: {} has {} samples",
                self.dir.display(),
                self.len()
            )));
        }
        Ok(())
    }

    /// Appends sample `i` (< len), normalised, to the output buffers.
    fn append(
        &self,
        i: usize,
        poses: &mut Vec<f32>,
        corners: &mut Vec<f32>,
        offsets: &mut Vec<f64>,
    ) {
        let c = self.index.condition;
        let t = self.index.frames;
        let w = self.windows[i] as usize;
        let (shard, l) = self.store.locate(w);
        let offset = [
            self.offsets[3 * i],
            self.offsets[3 * i + 1],
            self.offsets[3 * i + 2],
        ];
        // Stored values are relative to the window origin; samples to the offset.
        let delta: [f64; 3] = std::array::from_fn(|a| shard.origin[3 * l + a] - offset[a]);
        let row = |range: &std::ops::Range<usize>, r: usize, len: usize| -> Vec<f32> {
            read_values(&shard.map[range.start + r * len * 4..range.start + (r + 1) * len * 4])
        };
        for &p in &self.pedestrians[i * c.np..(i + 1) * c.np] {
            let r = shard.ped_first[l] as usize + p as usize;
            let values = row(&shard.poses, r, t * POSE_VALUES);
            poses.extend(
                values
                    .iter()
                    .enumerate()
                    .map(|(j, &v)| (v as f64 + delta[j % 3]) as f32),
            );
        }
        for &v in &self.vehicles[i * c.k..(i + 1) * c.k] {
            let r = shard.veh_first[l] as usize + v as usize;
            let values = row(&shard.boxes, r, t * BOX_VALUES);
            for b in values.chunks_exact(BOX_VALUES) {
                let vb = VehicleBox {
                    center: std::array::from_fn(|a| b[a] as f64 + delta[a]),
                    length: b[3] as f64,
                    width: b[4] as f64,
                    height: b[5] as f64,
                    heading: b[6] as f64,
                };
                corners.extend(vb.corners().iter().flatten().map(|&x| x as f32));
            }
        }
        debug_assert_eq!(CORNER_VALUES, 24);
        offsets.extend_from_slice(&offset);
    }

    /// Sample `i`.
    pub fn get(&self, i: usize) -> Result<SampleData> {
        self.check(i)?;
        let c = self.index.condition;
        let t = self.index.frames;
        let mut poses = Vec::with_capacity(c.np * t * POSE_VALUES);
        let mut corners = Vec::with_capacity(c.k * t * CORNER_VALUES);
        let mut offset = Vec::with_capacity(3);
        self.append(i, &mut poses, &mut corners, &mut offset);
        Ok(SampleData {
            poses,
            corners,
            offset: [offset[0], offset[1], offset[2]],
        })
    }

    /// The samples at `indices`, stacked.
    pub fn batch(&self, indices: &[usize]) -> Result<Batch> {
        let c = self.index.condition;
        let t = self.index.frames;
        let mut b = Batch {
            size: indices.len(),
            condition: c,
            frames: t,
            poses: Vec::with_capacity(indices.len() * c.np * t * POSE_VALUES),
            corners: Vec::with_capacity(indices.len() * c.k * t * CORNER_VALUES),
            offsets: Vec::with_capacity(indices.len() * 3),
        };
        for &i in indices {
            self.check(i)?;
            self.append(i, &mut b.poses, &mut b.corners, &mut b.offsets);
        }
        Ok(b)
    }

    /// Forecast frames of the samples' vehicle effects; 0 when the set has none (real data).
    pub fn effect_frames(&self) -> usize {
        self.store.index.effect_frames
    }

    /// Sample `i`'s vehicle effect `[N_p][effect_frames][3]` (pelvis with minus without the
    /// vehicles, m, per forecast frame); `None` when the set or its window has none.
    pub fn vehicle_effect(&self, i: usize) -> Result<Option<Vec<f32>>> {
        self.check(i)?;
        let h = self.effect_frames();
        if h == 0 {
            return Ok(None);
        }
        let c = self.index.condition;
        let w = self.windows[i] as usize;
        let (shard, l) = self.store.locate(w);
        let len = h * 3;
        let mut out = Vec::with_capacity(c.np * len);
        for &p in &self.pedestrians[i * c.np..(i + 1) * c.np] {
            let r = shard.ped_first[l] as usize + p as usize;
            let at = shard.effects.start + r * len * 4;
            out.extend(read_values::<f32>(&shard.map[at..at + len * 4]));
        }
        Ok((!out.iter().any(|v| v.is_nan())).then_some(out))
    }

    /// The window store the samples refer to.
    pub fn store(&self) -> &WindowStore {
        &self.store
    }

    /// What identifies these samples' content: the hashes of the sample file and of the
    /// window store's shards it refers to (`None` for sets written before the hashes were recorded).
    /// Segmenting again with other settings changes it; the same settings give the same.
    pub fn content_digest(&self) -> Option<String> {
        let shards = self
            .store
            .index()
            .shards
            .iter()
            .map(|sh| sh.sha256.as_deref())
            .collect::<Option<Vec<&str>>>()?;
        Some(format!(
            "samples {} windows {}",
            self.index.sha256.as_deref()?,
            shards.join(" ")
        ))
    }

    /// How each sample refers to the store: its window (`[N]`), its pedestrians' and
    /// vehicles' ranks inside that window (`[N][N_p]`, `[N][K]`, flat) and its offset
    /// (`[N][3]`, flat): sample `i` is those rows plus `origin − offset`.
    pub fn references(&self) -> SampleReferences<'_> {
        SampleReferences {
            windows: &self.windows,
            pedestrians: &self.pedestrians,
            vehicles: &self.vehicles,
            offsets: &self.offsets,
        }
    }

    /// Where sample `i` came from.
    pub fn key(&self, i: usize) -> Result<SampleKey> {
        self.check(i)?;
        let c = self.index.condition;
        let w = self.store.key(self.windows[i] as usize)?;
        let peds = &self.pedestrians[i * c.np..(i + 1) * c.np];
        Ok(SampleKey {
            effects: w
                .effects
                .as_ref()
                .map(|fx| peds.iter().map(|&p| fx[p as usize].clone()).collect()),
            pedestrians: peds
                .iter()
                .map(|&p| w.pedestrians[p as usize].clone())
                .collect(),
            vehicles: self.vehicles[i * c.k..(i + 1) * c.k]
                .iter()
                .map(|&v| w.vehicles[v as usize].clone())
                .collect(),
            scene: w.scene,
            start: w.start,
        })
    }
}
