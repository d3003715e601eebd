//! Reading named columns of Arrow record batches (from Parquet or Feather files) as
//! canonical arrays, with errors that name the file, the column, the expected and the
//! found type.

use crate::error::{Error, Result};
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::compute::cast;
use arrow::datatypes::{DataType, Float64Type, Int64Type, Schema};
use std::path::Path;

/// The index of column `name` in `schema`, or an error listing the columns found.
pub(crate) fn require(path: &Path, schema: &Schema, name: &str, what: &str) -> Result<usize> {
    schema.index_of(name).map_err(|_| {
        let found: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
        Error::schema(
            path,
            format!(
                "missing column `{name}` (not a {what} file? columns found: {})",
                found.join(", ")
            ),
        )
    })
}

/// Checks that column `i` of `schema` has a type `ok` accepts.
pub(crate) fn check_type(
    path: &Path,
    schema: &Schema,
    i: usize,
    ok: fn(&DataType) -> bool,
    expected: &str,
) -> Result<()> {
    let f = schema.field(i);
    if ok(f.data_type()) {
        Ok(())
    } else {
        Err(Error::schema(
            path,
            format!(
                "column `{}`: expected {expected}, found {}",
                f.name(),
                f.data_type()
            ),
        ))
    }
}

pub(crate) fn is_float(t: &DataType) -> bool {
    matches!(t, DataType::Float64 | DataType::Float32 | DataType::Float16)
}

pub(crate) fn is_int(t: &DataType) -> bool {
    t.is_integer() && *t != DataType::UInt64
}

pub(crate) fn is_string(t: &DataType) -> bool {
    match t {
        DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View => true,
        DataType::Dictionary(_, v) => is_string(v),
        _ => false,
    }
}

fn cast_to(path: &Path, batch: &RecordBatch, i: usize, to: &DataType) -> Result<ArrayRef> {
    let a = batch.column(i);
    if a.data_type() == to {
        return Ok(a.clone());
    }
    cast(a, to).map_err(|e| Error::Format {
        path: path.to_path_buf(),
        message: format!("column `{}`: {e}", batch.schema().field(i).name()),
    })
}

/// Column `i` as Float64 (Float32 values are widened exactly).
pub(crate) fn f64s(path: &Path, batch: &RecordBatch, i: usize) -> Result<Float64Array> {
    Ok(cast_to(path, batch, i, &DataType::Float64)?
        .as_primitive::<Float64Type>()
        .clone())
}

/// Column `i` as Int64.
pub(crate) fn i64s(path: &Path, batch: &RecordBatch, i: usize) -> Result<Int64Array> {
    Ok(cast_to(path, batch, i, &DataType::Int64)?
        .as_primitive::<Int64Type>()
        .clone())
}

/// Column `i` as Utf8.
pub(crate) fn strs(path: &Path, batch: &RecordBatch, i: usize) -> Result<StringArray> {
    Ok(cast_to(path, batch, i, &DataType::Utf8)?
        .as_string::<i32>()
        .clone())
}

/// The value at row `r`, or an error naming the column and the record when it is null.
pub(crate) fn non_null<T>(
    path: &Path,
    a: &dyn Array,
    r: usize,
    column: &str,
    record: &dyn Fn() -> String,
    get: impl FnOnce() -> T,
) -> Result<T> {
    if a.is_null(r) {
        Err(Error::record(path, record(), format!("`{column}` is null")))
    } else {
        Ok(get())
    }
}

/// A finite value at row `r` of a Float64 column, or an error naming it.
pub(crate) fn finite(
    path: &Path,
    a: &Float64Array,
    r: usize,
    column: &str,
    record: &dyn Fn() -> String,
) -> Result<f64> {
    let v = non_null(path, a, r, column, record, || a.value(r))?;
    if !v.is_finite() {
        return Err(Error::record(
            path,
            record(),
            format!(
                "`{column}` is {}",
                if v.is_nan() { "NaN" } else { "infinite" }
            ),
        ));
    }
    Ok(v)
}
