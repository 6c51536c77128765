//! numpy in and out.
//!
//! Input arrays are taken as they come when they already are float64 (`numpy.asarray` returns
//! the same object) and read in place when C-contiguous; other dtypes and Python lists are
//! converted once. Output arrays are built from the Rust vectors that hold the results,
//! which numpy then owns (no copy), and are marked read-only: they describe one call's
//! result and are shared by every accessor.

use crate::errors::value_error;
use glam::DVec2;
use numpy::ndarray::{Array, Dimension, IxDyn};
use numpy::{Element, IntoPyArray, PyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// `obj` as a float64 numpy array (the same object when it already is one).
pub fn as_f64_array<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj, "float64"))
        .map_err(|e| value_error(format!("{what} must be an array of numbers: {e}")))?;
    Ok(arr.cast_into::<PyArrayDyn<f64>>()?)
}

/// The shape as `(a, b, ...)` for messages.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [a] => format!("({a},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A float64 array whose shape must be `(rows.., cols)`: `expected` names the shape in the
/// error, `dims` gives each required size (`None`: any). Returns the values row-major.
pub fn f64_values(
    obj: &Bound<'_, PyAny>,
    what: &str,
    expected: &str,
    dims: &[Option<usize>],
) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let arr = as_f64_array(obj, what)?;
    let shape = arr.shape().to_vec();
    let fits = shape.len() == dims.len()
        && shape
            .iter()
            .zip(dims)
            .all(|(s, d)| d.is_none_or(|d| d == *s));
    if !fits {
        return Err(value_error(format!(
            "{what} must have shape {expected}, got {}",
            shape_text(&shape)
        )));
    }
    let ro = arr.readonly();
    // `as_slice` also accepts Fortran order, whose memory order is not the logical one.
    let values = match ro.as_slice() {
        Ok(s) if arr.is_c_contiguous() => s.to_vec(),
        _ => ro.as_array().iter().copied().collect(),
    };
    Ok((shape, values))
}

/// Agent positions from an `(N, 2)` array-like (m).
pub fn positions(obj: &Bound<'_, PyAny>) -> PyResult<Vec<DVec2>> {
    let (_, v) = f64_values(obj, "positions", "(N, 2)", &[None, Some(2)])?;
    Ok(v.chunks_exact(2).map(|c| DVec2::new(c[0], c[1])).collect())
}

/// A 2-tuple of floats, e.g. `gains=(0.7, 1.3)`.
pub fn pair(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; 2]> {
    let (_, v) = f64_values(obj, what, "(2,)", &[Some(2)])?;
    Ok([v[0], v[1]])
}

/// Marks `arr` read-only and returns it.
pub fn readonly<'py, T: Element, D: Dimension>(
    arr: Bound<'py, PyArray<T, D>>,
) -> PyResult<Bound<'py, PyArray<T, D>>> {
    arr.getattr("flags")?.setattr("writeable", false)?;
    Ok(arr)
}

/// A read-only numpy array of `shape` owning `values` (row-major), without copying them.
pub fn owned<'py, T: Element>(
    py: Python<'py>,
    values: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let arr = Array::from_shape_vec(IxDyn(shape), values)
        .map_err(|e| value_error(format!("internal shape error: {e}")))?;
    readonly(arr.into_pyarray(py))
}

/// `(N, 2)` float64 from points.
pub fn points<'py>(py: Python<'py>, p: &[DVec2]) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let flat: Vec<f64> = p.iter().flat_map(|q| [q.x, q.y]).collect();
    owned(py, flat, &[p.len(), 2])
}
