//! Sample sets on disk: per condition (N_p, K) and split, safetensors shards that training
//! memory-maps and reads lazily, plus a JSON index with counts, protocol, thresholds and
//! the source manifest's hash.
//!
//! Layout of a sample folder:
//! ```text
//! OUT/segmentation.json               what was run: protocol, thresholds, splits, counts
//! OUT/np2_k3/train/index.json         SampleIndex of one condition and split
//! OUT/np2_k3/train/shard-00000.safetensors
//!     poses   f32 [n, N_p, T_in + T_out, 15, 3]   normalised (SPEC §4)
//!     corners f32 [n, K,   T_in + T_out, 8, 3]    (absent when K = 0)
//!     offset  f64 [n, 3]                          the translation that was removed
//! OUT/np2_k3/train/shard-00000.keys.json  per sample: scene, window start, agent ids
//! ```

use crate::error::{Error, Result};
use crate::scene::Split;
use crate::segment::{Protocol, Sample};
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

/// Where a sample came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleKey {
    pub scene: String,
    pub start: usize,
    pub pedestrians: Vec<String>,
    pub vehicles: Vec<String>,
}

/// One shard of a sample set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardEntry {
    pub file: String,
    pub keys: String,
    pub count: usize,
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
    pub shards: Vec<ShardEntry>,
}

/// Streams samples of one condition and split into shards of `per_shard` samples.
pub struct ShardWriter {
    dir: PathBuf,
    index: SampleIndex,
    per_shard: usize,
    poses: Vec<f32>,
    corners: Vec<f32>,
    offsets: Vec<f64>,
    keys: Vec<SampleKey>,
}

fn bytes_of<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

impl ShardWriter {
    /// A writer into `dir` (created) for samples described by `index` (its count and
    /// shards are filled in as samples arrive).
    pub fn new(dir: PathBuf, index: SampleIndex, per_shard: usize) -> Result<Self> {
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(Self {
            dir,
            index,
            per_shard: per_shard.max(1),
            poses: Vec::new(),
            corners: Vec::new(),
            offsets: Vec::new(),
            keys: Vec::new(),
        })
    }

    /// Adds one sample; writes a shard when enough have arrived.
    pub fn push(&mut self, s: &Sample) -> Result<()> {
        let c = self.index.condition;
        let t = self.index.frames;
        if s.poses.len() != c.np * t * 45 || s.corners.len() != c.k * t * 24 {
            return Err(Error::Invalid(format!(
                "sample of scene {:?} does not have the shape of condition {c}",
                s.scene_id
            )));
        }
        self.poses.extend_from_slice(&s.poses);
        self.corners.extend_from_slice(&s.corners);
        self.offsets.extend_from_slice(&s.offset);
        self.keys.push(SampleKey {
            scene: s.scene_id.clone(),
            start: s.start,
            pedestrians: s.pedestrians.clone(),
            vehicles: s.vehicles.clone(),
        });
        if self.keys.len() >= self.per_shard {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        let n = self.keys.len();
        if n == 0 {
            return Ok(());
        }
        let c = self.index.condition;
        let t = self.index.frames;
        let k = self.index.shards.len();
        let file = format!("shard-{k:05}.safetensors");
        let keys_file = format!("shard-{k:05}.keys.json");
        let path = self.dir.join(&file);
        let to_err = |e: safetensors::SafeTensorError| Error::Format {
            path: path.clone(),
            message: e.to_string(),
        };
        let mut tensors = vec![
            (
                "offset",
                TensorView::new(Dtype::F64, vec![n, 3], bytes_of(&self.offsets)).map_err(to_err)?,
            ),
            (
                "poses",
                TensorView::new(Dtype::F32, vec![n, c.np, t, 15, 3], bytes_of(&self.poses))
                    .map_err(to_err)?,
            ),
        ];
        if c.k > 0 {
            tensors.push((
                "corners",
                TensorView::new(Dtype::F32, vec![n, c.k, t, 8, 3], bytes_of(&self.corners))
                    .map_err(to_err)?,
            ));
        }
        safetensors::serialize_to_file(tensors, None, &path).map_err(to_err)?;
        let keys_path = self.dir.join(&keys_file);
        let json = serde_json::to_vec(&self.keys).expect("keys serialise");
        std::fs::write(&keys_path, json).map_err(|e| Error::io(&keys_path, e))?;
        self.index.shards.push(ShardEntry {
            file,
            keys: keys_file,
            count: n,
        });
        self.index.count += n;
        self.poses.clear();
        self.corners.clear();
        self.offsets.clear();
        self.keys.clear();
        Ok(())
    }

    /// Writes the last shard and the index; returns the index.
    pub fn finish(mut self) -> Result<SampleIndex> {
        self.flush()?;
        let path = self.dir.join("index.json");
        let json = serde_json::to_vec_pretty(&self.index).expect("index serialises");
        std::fs::write(&path, json).map_err(|e| Error::io(&path, e))?;
        Ok(self.index)
    }
}

struct MappedShard {
    map: memmap2::Mmap,
    /// Byte ranges of the tensors inside the mapping, found once at open.
    poses: std::ops::Range<usize>,
    corners: std::ops::Range<usize>,
    offset: std::ops::Range<usize>,
    /// Index of the shard's first sample in the set.
    first: usize,
    keys_path: PathBuf,
}

/// A memory-mapped sample set of one condition and split: random access by index and
/// batches, reading only the pages it touches.
pub struct SampleSet {
    dir: PathBuf,
    index: SampleIndex,
    shards: Vec<MappedShard>,
}

/// One sample read from a set (copied out of the mapping).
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

impl SampleSet {
    /// Opens `root/np{N}_k{K}/{split}`.
    pub fn open(root: &Path, condition: Condition, split: Split) -> Result<Self> {
        let dir = root.join(condition.dir_name()).join(split.as_str());
        let path = dir.join("index.json");
        let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        let index: SampleIndex = serde_json::from_slice(&bytes).map_err(|e| Error::Format {
            path: path.clone(),
            message: e.to_string(),
        })?;
        if index.format != "vehpose-samples" {
            return Err(Error::schema(
                &path,
                format!("not a vehpose sample index ({:?})", index.format),
            ));
        }
        let mut shards = Vec::with_capacity(index.shards.len());
        let mut first = 0;
        for s in &index.shards {
            let p = dir.join(&s.file);
            let f = std::fs::File::open(&p).map_err(|e| Error::io(&p, e))?;
            // SAFETY: the shard is a finished file that vehpose does not modify while open.
            let map = unsafe { memmap2::Mmap::map(&f) }.map_err(|e| Error::io(&p, e))?;
            let st = SafeTensors::deserialize(&map).map_err(|e| Error::Format {
                path: p.clone(),
                message: e.to_string(),
            })?;
            let fmt_err = |m: String| Error::Format {
                path: p.clone(),
                message: m,
            };
            let range_of =
                |name: &str, dtype: Dtype, want: Vec<usize>| -> Result<std::ops::Range<usize>> {
                    if want.iter().product::<usize>() == 0 {
                        return Ok(0..0);
                    }
                    let t = st
                        .tensor(name)
                        .map_err(|e| fmt_err(format!("tensor {name}: {e}")))?;
                    if t.shape() != want.as_slice() || t.dtype() != dtype {
                        return Err(Error::schema(
                            &p,
                            format!(
                                "tensor {name} is {:?} {:?}, the index says {dtype:?} {want:?}",
                                t.dtype(),
                                t.shape()
                            ),
                        ));
                    }
                    let start = t.data().as_ptr() as usize - map.as_ptr() as usize;
                    Ok(start..start + t.data().len())
                };
            let t = index.frames;
            let poses = range_of("poses", Dtype::F32, vec![s.count, condition.np, t, 15, 3])?;
            let corners = range_of("corners", Dtype::F32, vec![s.count, condition.k, t, 8, 3])?;
            let offset = range_of("offset", Dtype::F64, vec![s.count, 3])?;
            drop(st);
            shards.push(MappedShard {
                map,
                poses,
                corners,
                offset,
                first,
                keys_path: dir.join(&s.keys),
            });
            first += s.count;
        }
        if first != index.count {
            return Err(Error::schema(
                &path,
                format!(
                    "shards hold {first} samples but the index says {}",
                    index.count
                ),
            ));
        }
        Ok(Self { dir, index, shards })
    }

    /// The index read at open.
    pub fn index(&self) -> &SampleIndex {
        &self.index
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

    fn locate(&self, i: usize) -> Result<(&MappedShard, usize)> {
        if i >= self.len() {
            return Err(Error::Invalid(format!(
                "sample {i} out of range: {} has {} samples",
                self.dir.display(),
                self.len()
            )));
        }
        let s = match self.shards.binary_search_by(|s| s.first.cmp(&i)) {
            Ok(k) => k,
            Err(k) => k - 1,
        };
        Ok((&self.shards[s], i - self.shards[s].first))
    }

    /// Appends row `row` (of `row_len` values) of a tensor to `out`.
    fn copy_row<T: bytemuck::Pod>(
        shard: &MappedShard,
        range: &std::ops::Range<usize>,
        row: usize,
        row_len: usize,
        out: &mut Vec<T>,
    ) {
        let size = std::mem::size_of::<T>();
        let bytes = &shard.map
            [range.start + row * row_len * size..range.start + (row + 1) * row_len * size];
        // The tensor data need not be aligned for T inside the file: read unaligned.
        out.extend(
            bytes
                .chunks_exact(size)
                .map(bytemuck::pod_read_unaligned::<T>),
        );
    }

    /// Sample `i`.
    pub fn get(&self, i: usize) -> Result<SampleData> {
        let (shard, row) = self.locate(i)?;
        let c = self.index.condition;
        let t = self.index.frames;
        let mut poses = Vec::with_capacity(c.np * t * 45);
        let mut corners = Vec::with_capacity(c.k * t * 24);
        let mut offset = Vec::with_capacity(3);
        Self::copy_row(shard, &shard.poses, row, c.np * t * 45, &mut poses);
        Self::copy_row(shard, &shard.corners, row, c.k * t * 24, &mut corners);
        Self::copy_row(shard, &shard.offset, row, 3, &mut offset);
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
            poses: Vec::with_capacity(indices.len() * c.np * t * 45),
            corners: Vec::with_capacity(indices.len() * c.k * t * 24),
            offsets: Vec::with_capacity(indices.len() * 3),
        };
        for &i in indices {
            let (shard, row) = self.locate(i)?;
            Self::copy_row(shard, &shard.poses, row, c.np * t * 45, &mut b.poses);
            Self::copy_row(shard, &shard.corners, row, c.k * t * 24, &mut b.corners);
            Self::copy_row(shard, &shard.offset, row, 3, &mut b.offsets);
        }
        Ok(b)
    }

    /// Where sample `i` came from.
    pub fn key(&self, i: usize) -> Result<SampleKey> {
        let (shard, row) = self.locate(i)?;
        let bytes = std::fs::read(&shard.keys_path).map_err(|e| Error::io(&shard.keys_path, e))?;
        let keys: Vec<SampleKey> = serde_json::from_slice(&bytes).map_err(|e| Error::Format {
            path: shard.keys_path.clone(),
            message: e.to_string(),
        })?;
        keys.into_iter().nth(row).ok_or_else(|| {
            Error::schema(&shard.keys_path, format!("has fewer than {} keys", row + 1))
        })
    }
}
