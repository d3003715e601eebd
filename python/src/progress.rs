//! Progress of long calls, reported to Python: a `tqdm` bar where `progress=True` and tqdm
//! is installed, or a callback `progress(done, total)`.

use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Where progress goes, and how far it is.
pub struct Progress {
    sink: Sink,
    done: usize,
    total: usize,
}

enum Sink {
    Nowhere,
    Bar(Py<PyAny>),
    Callback(Py<PyAny>),
}

impl Progress {
    /// From a call's `progress` argument: `None`/`False` report nothing, `True` a tqdm bar
    /// (nothing where tqdm is not installed), a callable is called with `(done, total)`.
    pub fn new(
        py: Python<'_>,
        progress: Option<&Bound<'_, PyAny>>,
        total: usize,
        desc: &str,
    ) -> PyResult<Self> {
        let sink = match progress {
            None => Sink::Nowhere,
            Some(p) if p.is_callable() => Sink::Callback(p.clone().unbind()),
            Some(p) if p.is_truthy()? => match py.import("tqdm") {
                Ok(tqdm) => {
                    let kwargs = PyDict::new(py);
                    kwargs.set_item("total", total)?;
                    kwargs.set_item("desc", desc)?;
                    Sink::Bar(tqdm.getattr("tqdm")?.call((), Some(&kwargs))?.unbind())
                }
                Err(_) => Sink::Nowhere,
            },
            Some(_) => Sink::Nowhere,
        };
        Ok(Progress {
            sink,
            done: 0,
            total,
        })
    }

    /// Units done so far.
    pub fn done(&self) -> usize {
        self.done
    }

    /// `n` more units done.
    pub fn advance(&mut self, py: Python<'_>, n: usize) -> PyResult<()> {
        self.done += n;
        match &self.sink {
            Sink::Nowhere => {}
            Sink::Bar(bar) => {
                bar.call_method1(py, "update", (n,))?;
            }
            Sink::Callback(f) => {
                f.call1(py, (self.done, self.total))?;
            }
        }
        Ok(())
    }

    /// Closes a bar (once; a callback needs nothing).
    pub fn finish(&mut self, py: Python<'_>) -> PyResult<()> {
        if let Sink::Bar(bar) = std::mem::replace(&mut self.sink, Sink::Nowhere) {
            bar.call_method0(py, "close")?;
        }
        Ok(())
    }
}
