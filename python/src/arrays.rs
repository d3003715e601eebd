//! numpy arrays in and out: a `Vec` becomes an array without a copy (numpy takes over its
//! buffer); an input array is read in its logical order whatever its strides.

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{Element, IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::bad_argument;

/// `data` as an array of `shape` (row-major); numpy owns the `Vec`'s buffer.
pub fn array<'py, T: Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| bad_argument("array", format!("shape {shape:?}: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// `value` (an array or anything `numpy.asarray` takes) as a C-contiguous float64 array;
/// `name` names it in errors.
pub fn as_f64<'py>(
    value: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    let py = value.py();
    let converted = py
        .import("numpy")?
        .call_method1("ascontiguousarray", (value, "float64"))
        .map_err(|e| bad_argument(name, format!("not an array of numbers ({e})")))?;
    converted
        .extract()
        .map_err(|_| bad_argument(name, "not an array of numbers"))
}

/// Checks that `a` has `rank` axes and that the axes given in `fixed` (axis, length) have
/// those lengths; `name` and `layout` (e.g. `"[W, P, T_in, 15, 3]"`) name it in errors.
pub fn check_shape(
    a: &PyReadonlyArrayDyn<'_, f64>,
    name: &str,
    layout: &str,
    rank: usize,
    fixed: &[(usize, usize)],
) -> PyResult<Vec<usize>> {
    let shape = a.shape().to_vec();
    let ok = shape.len() == rank && fixed.iter().all(|&(axis, n)| shape[axis] == n);
    if !ok {
        return Err(bad_argument(
            name,
            format!("shape {shape:?}, expected {layout}"),
        ));
    }
    Ok(shape)
}

/// The values of `a` in row-major order (a copy only where it is not C-contiguous).
pub fn values(a: &PyReadonlyArrayDyn<'_, f64>) -> Vec<f64> {
    match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    }
}

/// Row-major values as fixed-size points: `[[f64; 3]; N]` chunks.
pub fn points<const N: usize>(values: &[f64]) -> impl Iterator<Item = [[f64; 3]; N]> + '_ {
    values
        .chunks_exact(3 * N)
        .map(|c| std::array::from_fn(|j| [c[3 * j], c[3 * j + 1], c[3 * j + 2]]))
}

/// An iterator over `container[0..len]`, each item read as it is reached (Python's
/// `map(container.__getitem__, range(len))`).
pub fn lazy_items<'py>(container: &Bound<'py, PyAny>, len: usize) -> PyResult<Bound<'py, PyAny>> {
    let builtins = container.py().import("builtins")?;
    let range = builtins.getattr("range")?.call1((len,))?;
    builtins
        .getattr("map")?
        .call1((container.getattr("__getitem__")?, range))
}
