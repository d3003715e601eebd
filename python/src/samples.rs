//! Sample sets (the output of `segment`, SPEC §5) from Python: one condition and split,
//! samples and batches as numpy arrays, normalised as the networks see them.

use std::path::PathBuf;

use numpy::ndarray::{ArrayViewD, IxDyn};
use numpy::{Element, PyArrayDyn};
use pyo3::exceptions::PyIndexError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vehpose_data::geometry::NUM_CORNERS;
use vehpose_data::samples::BOX_VALUES;
use vehpose_data::samples::SampleSet;
use vehpose_data::skeleton::NUM_JOINTS;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::arrays::array;
use crate::errors::{self, VehposeError, bad_argument, to_py, to_python};
use crate::progress::Progress;

/// The samples of one condition and split (`vehpose.open_samples`): poses and box corners
/// read from the memory-mapped window store and normalised (the group's mean root at the
/// last observed frame at the origin; `offset` moves them back to the world).
#[pyclass(module = "vehpose._vehpose", name = "SampleSet", frozen)]
pub struct PySampleSet {
    pub(crate) set: SampleSet,
}

impl PySampleSet {
    /// `i` as an index into the set (negative from the end), or an `IndexError`.
    fn index(&self, i: isize) -> PyResult<usize> {
        let n = self.set.len() as isize;
        let at = if i < 0 { i + n } else { i };
        if !(0..n).contains(&at) {
            return Err(PyIndexError::new_err(format!(
                "sample {i} of a set of {n} samples"
            )));
        }
        Ok(at as usize)
    }
}

#[pymethods]
impl PySampleSet {
    fn __len__(&self) -> usize {
        self.set.len()
    }

    /// The samples in order, each read as it is reached.
    fn __iter__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        crate::arrays::lazy_items(slf.as_any(), slf.get().set.len())
    }

    /// Sample `i`: `poses` `[N_p, T, 15, 3]` and `corners` `[K, T, 8, 3]` (float32, normalised),
    /// `offset` `[3]` (float64), and where it came from: `scene`, `start` (first frame),
    /// `pedestrians` and `vehicles` (ids); for synthetic samples also `vehicle_effect`
    /// `[N_p, T_out, 3]` (the pelvis with minus without the vehicles, m, per forecast frame)
    /// and `effect_causes` (per pedestrian, the vehicle id whose removal alone moves it most,
    /// or None). Real samples have neither key.
    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyDict>> {
        let i = self.index(i)?;
        let (data, key, effect) = py
            .detach(|| {
                Ok::<_, vehpose_data::Error>((
                    self.set.get(i)?,
                    self.set.key(i)?,
                    self.set.vehicle_effect(i)?,
                ))
            })
            .map_err(to_py)?;
        let c = self.set.index().condition;
        let t = self.set.index().frames;
        let d = PyDict::new(py);
        d.set_item("poses", array(py, data.poses, &[c.np, t, NUM_JOINTS, 3])?)?;
        d.set_item(
            "corners",
            array(py, data.corners, &[c.k, t, NUM_CORNERS, 3])?,
        )?;
        d.set_item("offset", array(py, data.offset.to_vec(), &[3])?)?;
        d.set_item("scene", key.scene)?;
        d.set_item("start", key.start)?;
        d.set_item("pedestrians", key.pedestrians)?;
        d.set_item("vehicles", key.vehicles)?;
        if let Some(e) = effect {
            let h = self.set.effect_frames();
            d.set_item("vehicle_effect", array(py, e, &[c.np, h, 3])?)?;
            let causes: Vec<Option<String>> = key
                .effects
                .unwrap_or_default()
                .into_iter()
                .map(|c| c.cause)
                .collect();
            d.set_item("effect_causes", causes)?;
        }
        Ok(d)
    }

    /// The samples at `indices`, stacked: `poses` `[B, N_p, T, 15, 3]`, `corners`
    /// `[B, K, T, 8, 3]` (float32), `offsets` `[B, 3]` (float64).
    fn batch<'py>(&self, py: Python<'py>, indices: Vec<isize>) -> PyResult<Bound<'py, PyDict>> {
        let idx: Vec<usize> = indices
            .iter()
            .map(|&i| self.index(i))
            .collect::<PyResult<_>>()?;
        let b = py.detach(|| self.set.batch(&idx)).map_err(to_py)?;
        let (c, t, n) = (b.condition, b.frames, b.size);
        let d = PyDict::new(py);
        d.set_item("poses", array(py, b.poses, &[n, c.np, t, NUM_JOINTS, 3])?)?;
        d.set_item(
            "corners",
            array(py, b.corners, &[n, c.k, t, NUM_CORNERS, 3])?,
        )?;
        d.set_item("offsets", array(py, b.offsets, &[n, 3])?)?;
        Ok(d)
    }

    /// An iterator over batches (dicts as [`Self::batch`] gives) of `batch_size` samples, in
    /// order or shuffled by `seed` (the same order for the same seed), the last one smaller
    /// unless `drop_last`; `progress` as in `Run.predict`.
    #[pyo3(signature = (batch_size, shuffle = false, seed = 0, drop_last = false, progress = None))]
    fn batches(
        slf: Bound<'_, Self>,
        batch_size: usize,
        shuffle: bool,
        seed: u64,
        drop_last: bool,
        progress: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyBatches> {
        if batch_size == 0 {
            return Err(bad_argument("batch_size", "must be at least 1"));
        }
        let n = slf.get().set.len();
        let mut order: Vec<usize> = (0..n).collect();
        if shuffle {
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        }
        if drop_last {
            order.truncate(n - n % batch_size);
        }
        let batches = order.len().div_ceil(batch_size);
        let progress = Progress::new(slf.py(), progress, batches, "batches")?;
        Ok(PyBatches {
            set: slf.unbind(),
            order,
            batch_size,
            next: 0,
            progress,
        })
    }

    /// The memory-mapped window store behind the samples, as read-only numpy views without
    /// a copy (each keeps this set alive): `shards`, each with `poses`
    /// `[rows, T, 15, 3]` and `boxes` `[rows, T, 7]` (float32, relative to their window's
    /// origin), `origin` `[windows, 3]`, `pedestrian_first`/`vehicle_first` `[windows + 1]`
    /// (row ranges per window) and `first_window`; and how the samples refer to it:
    /// `sample_windows` `[N]`, `sample_pedestrians` `[N, N_p]` and `sample_vehicles`
    /// `[N, K]` (ranks within the window), `sample_offsets` `[N, 3]`. Sample `i`'s poses are
    /// its rows plus `origin[window] − offset`.
    fn window_store<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyDict>> {
        let py = slf.py();
        let this = slf.get();
        let store = this.set.store();
        let t = store.index().frames;
        let shards = PyList::empty(py);
        for k in 0..store.shard_count() {
            let v = store.shard(k);
            let windows = v.origin.len() / 3;
            let rows = |first: &[u32]| first.last().copied().unwrap_or(0) as usize;
            let d = PyDict::new(py);
            d.set_item("first_window", v.first_window)?;
            let (rp, rv) = (rows(v.pedestrian_first), rows(v.vehicle_first));
            d.set_item("poses", f32_view(slf, v.poses, &[rp, t, NUM_JOINTS, 3])?)?;
            d.set_item("boxes", f32_view(slf, v.boxes, &[rv, t, BOX_VALUES])?)?;
            d.set_item("origin", view(slf, v.origin, &[windows, 3])?)?;
            d.set_item(
                "pedestrian_first",
                view(slf, v.pedestrian_first, &[windows + 1])?,
            )?;
            d.set_item("vehicle_first", view(slf, v.vehicle_first, &[windows + 1])?)?;
            shards.append(d)?;
        }
        let refs = this.set.references();
        let (n, c) = (this.set.len(), this.set.index().condition);
        let d = PyDict::new(py);
        d.set_item("frames", t)?;
        d.set_item("windows", store.len())?;
        d.set_item("shards", shards)?;
        d.set_item("sample_windows", view(slf, refs.windows, &[n])?)?;
        d.set_item(
            "sample_pedestrians",
            view(slf, refs.pedestrians, &[n, c.np])?,
        )?;
        d.set_item("sample_vehicles", view(slf, refs.vehicles, &[n, c.k])?)?;
        d.set_item("sample_offsets", view(slf, refs.offsets, &[n, 3])?)?;
        Ok(d)
    }

    /// `(N_p, K)`.
    #[getter]
    fn condition(&self) -> (usize, usize) {
        let c = self.set.index().condition;
        (c.np, c.k)
    }

    #[getter]
    fn split(&self) -> &'static str {
        self.set.index().split.as_str()
    }

    /// Frames per sample, T_in + T_out.
    #[getter]
    fn frames(&self) -> usize {
        self.set.index().frames
    }

    /// Observed frames T_in.
    #[getter]
    fn t_in(&self) -> usize {
        self.set.index().protocol.t_in
    }

    /// Forecast frames T_out.
    #[getter]
    fn t_out(&self) -> usize {
        self.set.index().protocol.t_out
    }

    /// Frame rate of the samples (Hz).
    #[getter]
    fn fps(&self) -> f64 {
        self.set.index().protocol.fps
    }

    /// The protocol's name (`paper`, `native10hz`, `skelmo`).
    #[getter]
    fn protocol(&self) -> String {
        self.set.index().protocol.name.clone()
    }

    /// The protocol's horizon frames (1-based).
    #[getter]
    fn horizons(&self) -> Vec<usize> {
        self.set.index().protocol.horizons.clone()
    }

    /// The joint layout of the poses (`"mrt"` or `"skelmo"`).
    #[getter]
    fn skeleton(&self) -> &'static str {
        self.set.skeleton().name()
    }

    /// The folder of this condition and split.
    #[getter]
    fn path(&self) -> PathBuf {
        self.set.dir().to_path_buf()
    }

    /// The set's `index.json` as a dict.
    fn index_json<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.set.index())
    }

    fn __repr__(&self) -> String {
        let c = self.set.index().condition;
        format!(
            "SampleSet({:?}, condition ({}, {}), split {}, {} samples)",
            self.set.dir().display().to_string(),
            c.np,
            c.k,
            self.set.index().split,
            self.set.len()
        )
    }
}

/// A read-only numpy view of `data` (memory of the set `owner`: its memory map or vectors)
/// with `shape`; the view holds `owner`.
fn view<'py, T: Element>(
    owner: &Bound<'py, PySampleSet>,
    data: &[T],
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let v = ArrayViewD::from_shape(IxDyn(shape), data).map_err(|e| {
        VehposeError::new_err(format!("window store array of shape {shape:?}: {e}"))
    })?;
    // SAFETY: `data` is owned by the set behind `owner` (a frozen class: never modified nor
    // reallocated while it lives), and the array keeps `owner` alive as its base object.
    let a = unsafe { PyArrayDyn::borrow_from_array(&v, owner.clone().into_any()) };
    let kwargs = PyDict::new(owner.py());
    kwargs.set_item("write", false)?;
    a.call_method("setflags", (), Some(&kwargs))?;
    Ok(a)
}

/// [`view`] of little-endian float32 bytes; a copy where they are not 4-byte aligned.
fn f32_view<'py>(
    owner: &Bound<'py, PySampleSet>,
    bytes: &[u8],
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    match bytemuck::try_cast_slice::<u8, f32>(bytes) {
        Ok(values) => view(owner, values, shape),
        Err(_) => {
            let values = bytes
                .chunks_exact(4)
                .map(bytemuck::pod_read_unaligned::<f32>)
                .collect();
            array(owner.py(), values, shape)
        }
    }
}

/// The batches of a [`PySampleSet`] (`SampleSet.batches`): `len` is their number.
#[pyclass(module = "vehpose._vehpose", name = "Batches")]
pub struct PyBatches {
    set: Py<PySampleSet>,
    order: Vec<usize>,
    batch_size: usize,
    /// Position in `order` of the next batch's first sample.
    next: usize,
    progress: Progress,
}

#[pymethods]
impl PyBatches {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        if self.next >= self.order.len() {
            self.progress.finish(py)?;
            return Ok(None);
        }
        let end = (self.next + self.batch_size).min(self.order.len());
        let idx: Vec<isize> = self.order[self.next..end]
            .iter()
            .map(|&i| i as isize)
            .collect();
        self.next = end;
        let batch = self.set.get().batch(py, idx)?;
        self.progress.advance(py, 1)?;
        Ok(Some(batch))
    }

    fn __len__(&self) -> usize {
        self.order.len().div_ceil(self.batch_size)
    }
}

/// Opens the samples of `condition` `(N_p, K)` and `split` under the folder `path` that
/// `segment` wrote.
#[pyfunction]
#[pyo3(signature = (path, condition = (1, 2), split = "test"))]
pub fn open_samples(
    py: Python<'_>,
    path: PathBuf,
    condition: (usize, usize),
    split: &str,
) -> PyResult<PySampleSet> {
    let condition = errors::condition(condition)?;
    let split = errors::split("split", split)?;
    let set = py
        .detach(|| SampleSet::open(&path, condition, split))
        .map_err(to_py)?;
    Ok(PySampleSet { set })
}
