//! The core's errors as thelen's typed Python exceptions (`thelen.errors`),
//! mapped here once.

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyDict;
use thelen::ThelenError;

/// A core error as the exception of `thelen.errors` that it is, carrying
/// the enum's fields as attributes (`field`, `value`, `expected`, `reason`,
/// `t`) and `index` (the flat position of the state or muscle, None where
/// there is none). The one place where the core's errors become Python's:
/// `InvalidParam` is ParameterError, `InvalidInput` InputError,
/// `NoEquilibrium` EquilibriumError, `Integration` SimulationError, and
/// `Interrupted` KeyboardInterrupt. The message is the error's `Display`.
pub(crate) fn error_object<'py>(
    py: Python<'py>,
    index: Option<usize>,
    e: &ThelenError,
    prefix: &str,
) -> PyResult<Bound<'py, PyAny>> {
    static ERRORS: PyOnceLock<Py<PyModule>> = PyOnceLock::new();
    if let ThelenError::Interrupted = e {
        return Ok(PyKeyboardInterrupt::new_err("interrupted")
            .into_value(py)
            .into_bound(py)
            .into_any());
    }
    let errors = ERRORS
        .get_or_try_init(py, || -> PyResult<Py<PyModule>> {
            Ok(py.import("thelen.errors")?.unbind())
        })?
        .bind(py);
    let kw = PyDict::new(py);
    kw.set_item("index", index)?;
    let class = match e {
        ThelenError::InvalidParam {
            field,
            value,
            expected,
        }
        | ThelenError::InvalidInput {
            field,
            value,
            expected,
        } => {
            kw.set_item("field", *field)?;
            kw.set_item("value", *value)?;
            kw.set_item("expected", *expected)?;
            if matches!(e, ThelenError::InvalidParam { .. }) {
                "ParameterError"
            } else {
                "InputError"
            }
        }
        ThelenError::NoEquilibrium { reason } => {
            kw.set_item("reason", reason)?;
            "EquilibriumError"
        }
        ThelenError::Integration { t, reason, cause } => {
            kw.set_item("t", *t)?;
            kw.set_item("reason", reason)?;
            // the quantity that left its domain, where one did
            if let Some(
                ThelenError::InvalidParam {
                    field,
                    value,
                    expected,
                }
                | ThelenError::InvalidInput {
                    field,
                    value,
                    expected,
                },
            ) = cause.as_deref()
            {
                kw.set_item("field", *field)?;
                kw.set_item("value", *value)?;
                kw.set_item("expected", *expected)?;
            }
            "SimulationError"
        }
        ThelenError::Interrupted => unreachable!("handled above"),
    };
    errors
        .getattr(class)?
        .call((format!("{prefix}{e}"),), Some(&kw))
}

/// A core failure of a batch (the flat index of the state, its error) as
/// the typed Python exception (see `error_object`).
pub(crate) fn batch_error(py: Python<'_>, (i, e): (usize, ThelenError)) -> PyErr {
    match error_object(py, Some(i), &e, "") {
        Ok(obj) => PyErr::from_value(obj),
        Err(err) => err,
    }
}
