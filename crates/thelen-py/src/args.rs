//! The lean forms of `simulate`'s arguments and results: one muscle's
//! parameters as one array, a plain float for a constant signal or a value
//! shared by every muscle, and fresh NumPy arrays made by NumPy's C API
//! without borrow tracking. Each of these saves a NumPy array (or 25) made
//! in Python and read here, most of the cost of a small call.

use std::os::raw::c_int;
use std::ptr;

use numpy::npyffi::{self, npy_intp, PY_ARRAY_API};
use numpy::{Element, PyArray, PyArray1, PyArrayDescrMethods, PyArrayMethods};
use pyo3::exceptions::{PyMemoryError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyFloat;

use thelen::batch::Column;

use crate::{column, slice, Arr};

/// A column of the muscles: one float shared by all (a Python float, or a
/// NumPy float64 scalar), or an array of length 1 or n.
pub(crate) enum Value<'py> {
    One([f64; 1]),
    Col(Arr<'py>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Value<'py> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> Result<Self, Self::Error> {
        if let Ok(f) = obj.cast::<PyFloat>() {
            return Ok(Value::One([f.value()]));
        }
        Ok(Value::Col(obj.extract()?))
    }
}

impl Value<'_> {
    /// The column, checked to fit `n`.
    pub(crate) fn column(&self, name: &str, n: usize) -> PyResult<Column<'_>> {
        match self {
            Value::One(x) => Ok(Column(&x[..])),
            Value::Col(a) => column(a, name, n),
        }
    }
}

/// The parameters: one (F,) array of one muscle's fields in the
/// formulation's order (shared by every muscle), or one column per field.
pub(crate) enum Params<'py> {
    One(Arr<'py>),
    Columns(Vec<Arr<'py>>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Params<'py> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> Result<Self, Self::Error> {
        if let Ok(a) = obj.cast::<PyArray1<f64>>() {
            return Ok(Params::One(Arr(a.to_owned())));
        }
        Ok(Params::Columns(obj.extract()?))
    }
}

impl Params<'_> {
    /// The columns of formulation `fields`, each checked to fit `n`.
    pub(crate) fn columns(&self, fields: &[&str], n: usize) -> PyResult<Vec<Column<'_>>> {
        match self {
            Params::One(a) => {
                let p = slice(a, "params")?;
                if p.len() != fields.len() {
                    return Err(PyValueError::new_err(format!(
                        "expected {} parameters, got {}",
                        fields.len(),
                        p.len()
                    )));
                }
                Ok((0..p.len()).map(|k| Column(&p[k..k + 1])).collect())
            }
            Params::Columns(cols) => crate::param_columns_of(fields, cols, n),
        }
    }
}

/// A D-dimensional NumPy array of T.
pub(crate) type Fresh<'py, T, const D: usize> =
    Bound<'py, PyArray<T, numpy::ndarray::Dim<[usize; D]>>>;

/// A fresh C-contiguous NumPy array of `dims`, its elements written by
/// `fill` (which must write every one: they start uninitialised) before
/// Python sees it; returns it with what `fill` returned. Made by NumPy's C
/// API without borrow tracking: nothing else holds the array while `fill`
/// runs. A failed allocation is Python's MemoryError (NumPy sets it), not a panic.
pub(crate) fn fresh<'py, T: Element, const D: usize, R>(
    py: Python<'py>,
    dims: [usize; D],
    fill: impl FnOnce(&mut [T]) -> R,
) -> PyResult<(Fresh<'py, T, D>, R)>
where
    numpy::ndarray::Dim<[usize; D]>: numpy::ndarray::Dimension,
{
    let mut d: [npy_intp; D] = [0; D];
    for k in 0..D {
        d[k] =
            npy_intp::try_from(dims[k]).map_err(|_| PyMemoryError::new_err("array too large"))?;
    }
    let len = dims
        .iter()
        .try_fold(1usize, |a, &b| a.checked_mul(b))
        .ok_or_else(|| PyMemoryError::new_err("array too large"))?;
    // SAFETY: NumPy's own constructor (as `PyArray::new` calls it), with its
    // NULL result (an error set) turned into a PyErr; the descriptor's
    // reference is stolen by the call. The new array is C-contiguous with
    // `len` elements of T and referenced only here while `fill` writes it.
    unsafe {
        let ptr = PY_ARRAY_API.PyArray_NewFromDescr(
            py,
            npyffi::get_type_object(py, npyffi::NpyTypes::PyArray_Type),
            T::get_dtype(py).into_dtype_ptr(),
            D as c_int,
            d.as_mut_ptr(),
            ptr::null_mut(),
            ptr::null_mut(),
            0,
            ptr::null_mut(),
        );
        let a: Fresh<'py, T, D> = Bound::from_owned_ptr_or_err(py, ptr)?.cast_into_unchecked();
        let r = if len == 0 {
            fill(&mut [])
        } else {
            fill(std::slice::from_raw_parts_mut(a.data(), len))
        };
        Ok((a, r))
    }
}
