//! The library's errors as Python exceptions, and the parsing of the small enumerated
//! arguments (split, skeleton, condition, protocol) with errors that name the argument.

use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use serde::Serialize;
use vehpose_data::Skeleton;
use vehpose_data::protocol::Protocol;
use vehpose_data::samples::Condition;
use vehpose_data::scene::Split;

pyo3::create_exception!(
    vehpose,
    VehposeError,
    PyException,
    "An error of the vehpose library: bad input (the message names the file, the record and \
     what is wrong), a missing file, or a run that does not fit its input."
);

/// The error and its causes, outermost first, joined by ": ", leaving out a cause whose
/// text the message already holds: the text `vehpose` prints after `error: `.
pub fn message(e: &(dyn std::error::Error + 'static)) -> String {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !msg.contains(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
        cause = c.source();
    }
    msg
}

/// A library error as a [`VehposeError`] with the CLI's message.
pub fn to_py<E: std::error::Error + 'static>(e: E) -> PyErr {
    VehposeError::new_err(message(&e))
}

/// A `ValueError` naming the argument.
pub fn bad_argument(name: &str, what: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{name}: {what}"))
}

/// `"train"`, `"validation"` (or `"val"`), `"test"`.
pub fn split(name: &str, value: &str) -> PyResult<Split> {
    Split::parse(value).ok_or_else(|| {
        bad_argument(
            name,
            format!("{value:?} is not a split (train, validation, test)"),
        )
    })
}

/// `"mrt"` (SPEC §1) or `"skelmo"`.
pub fn skeleton(value: &str) -> PyResult<Skeleton> {
    Skeleton::from_name(value).ok_or_else(|| {
        let names: Vec<&str> = Skeleton::ALL.iter().map(|s| s.name()).collect();
        bad_argument(
            "skeleton",
            format!("{value:?} is not a skeleton ({})", names.join(", ")),
        )
    })
}

/// `(N_p, K)` with N_p ≥ 1.
pub fn condition(value: (usize, usize)) -> PyResult<Condition> {
    let (np, k) = value;
    if np == 0 {
        return Err(bad_argument(
            "condition",
            "N_p must be at least 1 (a sample forecasts at least one pedestrian)",
        ));
    }
    Ok(Condition { np, k })
}

/// A protocol by name (`paper`, `native10hz`, `skelmo`).
pub fn protocol(value: &str) -> PyResult<Protocol> {
    Protocol::by_name(value).ok_or_else(|| {
        bad_argument(
            "protocol",
            format!("{value:?} is not a protocol (paper, native10hz, skelmo)"),
        )
    })
}

/// A serialisable report as Python objects (dicts, lists, numbers), through `json.loads`.
pub fn to_python<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value)
        .map_err(|e| VehposeError::new_err(format!("report does not serialise: {e}")))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Python objects (a dict of keyword arguments) as a value of `T`, through `json.dumps`;
/// `what` names them in errors.
pub fn from_python<T: serde::de::DeserializeOwned>(
    value: &Bound<'_, PyAny>,
    what: &str,
) -> PyResult<T> {
    let py = value.py();
    let text: String = py
        .import("json")?
        .call_method1("dumps", (value,))?
        .extract()?;
    serde_json::from_str(&text).map_err(|e| bad_argument(what, e))
}
