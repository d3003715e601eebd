//! Sample sets (the output of `segment`, SPEC §5) from Python: one condition and split,
//! samples and batches as numpy arrays, normalised as the networks see them.

use std::path::PathBuf;

use pyo3::exceptions::PyIndexError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vehpose_data::geometry::NUM_CORNERS;
use vehpose_data::samples::SampleSet;
use vehpose_data::skeleton::NUM_JOINTS;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::arrays::array;
use crate::errors::{self, bad_argument, to_py, to_python};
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

    /// Sample `i`: `poses` `[N_p, T, 15, 3]` and `corners` `[K, T, 8, 3]` (float32, normalised),
    /// `offset` `[3]` (float64), and where it came from: `scene`, `start` (first frame),
    /// `pedestrians` and `vehicles` (ids).
    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyDict>> {
        let i = self.index(i)?;
        let (data, key) = py
            .detach(|| Ok::<_, vehpose_data::Error>((self.set.get(i)?, self.set.key(i)?)))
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
