//! PyO3 glue for `thelen._core`: shape and dtype checks, copy in, release
//! the interpreter, compute in the Rust core, convert errors. No model code.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;

use thelen::batch::{self, Column, ParamColumns, StateColumns};
use thelen::curves;
use thelen::Formulation;

mod args;
mod checks;
mod errors;
mod format;
mod stepper;
mod threads;

use errors::{batch_error, error_object};
use threads::{max_threads, run};

/// Run `$body` with `$M` the formulation named `$name` ("opensim2", "opensim3", "opensim3.0", "opensim4").
macro_rules! with_formulation {
    ($name:expr, $M:ident => $body:expr) => {
        match $name {
            "opensim2" => {
                type $M = thelen::Muscle;
                $body
            }
            "opensim3" => {
                type $M = thelen::opensim3::Muscle31;
                $body
            }
            "opensim3.0" => {
                type $M = thelen::opensim3::Muscle30;
                $body
            }
            "opensim4" => {
                type $M = thelen::opensim4::Muscle;
                $body
            }
            other => Err(PyValueError::new_err(format!(
                "unknown formulation {other:?}: expected 'opensim2', 'opensim3', 'opensim3.0' or 'opensim4'"
            ))),
        }
    };
}

mod simulate;

/// A 1-D float64 array argument, read in place. Not NumPy-borrow-tracked
/// (that costs ~0.3 us per array, most of a small call): every array the
/// core reads is an input it never writes, and what it writes is an array it
/// allocated itself (or, for `Stepper.step`, an `out` checked to be none of
/// the inputs).
pub(crate) struct Arr<'py>(Bound<'py, PyArray1<f64>>);

impl<'a, 'py> FromPyObject<'a, 'py> for Arr<'py> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> Result<Self, Self::Error> {
        Ok(Arr(obj.cast::<PyArray1<f64>>()?.to_owned()))
    }
}

pub(crate) fn slice<'a>(a: &'a Arr<'_>, name: &str) -> PyResult<&'a [f64]> {
    // SAFETY: a live array, only read while the call runs (see `Arr`)
    unsafe { a.0.as_slice() }
        .map_err(|_| PyValueError::new_err(format!("{name}: expected a contiguous float64 array")))
}

fn column<'a>(a: &'a Arr<'_>, name: &str, n: usize) -> PyResult<Column<'a>> {
    let c = Column(slice(a, name)?);
    if !c.fits(n) {
        return Err(PyValueError::new_err(format!(
            "{name}: length {} is neither 1 nor {n}",
            c.0.len()
        )));
    }
    Ok(c)
}

/// The parameter columns of formulation `M`, each checked to fit `n`.
fn param_columns<'a, M: Formulation>(params: &'a [Arr<'_>], n: usize) -> PyResult<Vec<Column<'a>>> {
    param_columns_of(M::FIELDS, params, n)
}

/// The parameter columns of the fields `fields`, each checked to fit `n`.
fn param_columns_of<'a>(
    fields: &[&str],
    params: &'a [Arr<'_>],
    n: usize,
) -> PyResult<Vec<Column<'a>>> {
    if params.len() != fields.len() {
        return Err(PyValueError::new_err(format!(
            "expected {} parameter arrays, got {}",
            fields.len(),
            params.len()
        )));
    }
    params
        .iter()
        .enumerate()
        .map(|(k, p)| column(p, fields[k], n))
        .collect()
}

/// `numpy.empty(shape)` (float64): a failed allocation is Python's MemoryError, not a panic.
fn empty<'py>(py: Python<'py>, rows: usize, n: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    static EMPTY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let f = EMPTY.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("numpy")?.getattr("empty")?.unbind())
    })?;
    Ok(f.bind(py)
        .call1(((rows, n),))?
        .cast_into::<PyArray2<f64>>()?)
}

/// `empty` of one row, as a 1-D array.
fn empty1<'py>(py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
    static EMPTY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let f = EMPTY.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("numpy")?.getattr("empty")?.unbind())
    })?;
    Ok(f.bind(py).call1((n,))?.cast_into::<PyArray1<f64>>()?)
}

/// Calls of at least this many states run interruptibly (see `run`).
const LONG_CALL: usize = 1 << 16;

/// (long, serial) for `run`, for a batch of `n` states.
fn size(n: usize) -> (bool, bool) {
    (n >= LONG_CALL, n <= batch::CHUNK)
}

/// (long, serial) for `run`, for `n` equilibria: interruptible from 512 on
/// (a search may take up to its scan bound, 1e5 evaluations).
fn equilibrium_size(n: usize) -> (bool, bool) {
    (n >= 512, 4 * n <= batch::CHUNK)
}

/// The state columns of a call, each checked to fit `n`.
fn state_columns<'a>(
    activation: &'a Arr<'_>,
    fiber_length: &'a Arr<'_>,
    mtu_length: &'a Arr<'_>,
    excitation: Option<&'a Arr<'_>>,
    mtu_speed: &'a Arr<'_>,
    n: usize,
) -> PyResult<StateColumns<'a>> {
    Ok(StateColumns {
        activation: column(activation, "activation", n)?,
        fiber_length: column(fiber_length, "fiber_length", n)?,
        mtu_length: column(mtu_length, "mtu_length", n)?,
        excitation: match excitation {
            Some(e) => Some(column(e, "excitation", n)?),
            None => None,
        },
        mtu_speed: column(mtu_speed, "mtu_speed", n)?,
    })
}

/// The rows of a fresh (rows, n) array as mutable slices.
fn rows_of<'a>(v: &'a mut numpy::PyReadwriteArray2<'_, f64>, n: usize) -> Vec<&'a mut [f64]> {
    let rows = v.shape()[0];
    let all = v.as_slice_mut().expect("a fresh C-contiguous array");
    if n == 0 {
        return (0..rows).map(|_| &mut [][..]).collect();
    }
    all.chunks_mut(n).collect()
}

/// A new array for a curve (every element is written before it is returned).
fn zeros<'py>(py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
    empty1(py, n)
}

#[pyfunction]
#[pyo3(signature = (formulation, params, activation, fiber_length, mtu_length, excitation, mtu_speed, n, threads=None))]
#[allow(clippy::too_many_arguments)]
fn evaluate<'py>(
    py: Python<'py>,
    formulation: &str,
    params: Vec<Arr<'py>>,
    activation: Arr<'py>,
    fiber_length: Arr<'py>,
    mtu_length: Arr<'py>,
    excitation: Option<Arr<'py>>,
    mtu_speed: Arr<'py>,
    n: usize,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let states = state_columns(
        &activation,
        &fiber_length,
        &mtu_length,
        excitation.as_ref(),
        &mtu_speed,
        n,
    )?;
    with_formulation!(formulation, M => {
        let cols = param_columns::<M>(&params, n)?;
        let pc = ParamColumns(&cols);
        let out = empty(py, M::OUTPUTS.len(), n)?;
        {
            let mut v = out.readwrite();
            let mut rows = rows_of(&mut v, n);
            run(py, threads, size(n), |c| batch::evaluate_many::<M>(&pc, &states, n, &mut rows, c))?.map_err(|e| batch_error(py, e))?;
        }
        Ok(out)
    })
}

/// `evaluate` of one state of one muscle from plain numbers (`params`: the
/// formulation's fields in order, one array): the lean path of a scalar
/// call, the same computation (`batch::evaluate_many` of one entry), done
/// without releasing the interpreter. Returns the (Q,) outputs.
#[pyfunction]
#[pyo3(signature = (formulation, params, activation, fiber_length, mtu_length, excitation, mtu_speed))]
#[allow(clippy::too_many_arguments)]
fn evaluate_one<'py>(
    py: Python<'py>,
    formulation: &str,
    params: Arr<'py>,
    activation: f64,
    fiber_length: f64,
    mtu_length: f64,
    excitation: Option<f64>,
    mtu_speed: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p = slice(&params, "params")?;
    let (a, l, lmt, v) = ([activation], [fiber_length], [mtu_length], [mtu_speed]);
    let u = excitation.map(|u| [u]);
    let states = StateColumns {
        activation: Column(&a),
        fiber_length: Column(&l),
        mtu_length: Column(&lmt),
        excitation: u.as_ref().map(|u| Column(&u[..])),
        mtu_speed: Column(&v),
    };
    with_formulation!(formulation, M => {
        if p.len() != M::FIELDS.len() {
            return Err(PyValueError::new_err(format!("expected {} parameters, got {}", M::FIELDS.len(), p.len())));
        }
        let cols: Vec<Column> = (0..p.len()).map(|k| Column(&p[k..k + 1])).collect();
        let out = empty1(py, M::OUTPUTS.len())?;
        {
            let mut w = out.readwrite();
            let flat = w.as_slice_mut().expect("a fresh array");
            let mut rows: Vec<&mut [f64]> = flat.chunks_mut(1).collect();
            batch::evaluate_many::<M>(&ParamColumns(&cols), &states, 1, &mut rows, &batch::NEVER).map_err(|e| batch_error(py, e))?;
        }
        Ok(out)
    })
}

#[pyfunction]
#[pyo3(signature = (formulation, params, excitation, activation, fiber_length, mtu_length, mtu_speed, n, threads=None))]
#[allow(clippy::too_many_arguments)]
fn derivatives<'py>(
    py: Python<'py>,
    formulation: &str,
    params: Vec<Arr<'py>>,
    excitation: Arr<'py>,
    activation: Arr<'py>,
    fiber_length: Arr<'py>,
    mtu_length: Arr<'py>,
    mtu_speed: Arr<'py>,
    n: usize,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let states = state_columns(
        &activation,
        &fiber_length,
        &mtu_length,
        Some(&excitation),
        &mtu_speed,
        n,
    )?;
    with_formulation!(formulation, M => {
        let cols = param_columns::<M>(&params, n)?;
        let pc = ParamColumns(&cols);
        let out = empty(py, 2, n)?;
        {
            let mut v = out.readwrite();
            let mut rows = rows_of(&mut v, n).into_iter();
            let (sa, sl) = match (rows.next(), rows.next()) {
                (Some(a), Some(l)) => (a, l),
                _ => (&mut [][..], &mut [][..]),
            };
            run(py, threads, size(n), |c| batch::derivatives_many::<M>(&pc, &states, n, sa, sl, c))?.map_err(|e| batch_error(py, e))?;
        }
        Ok(out)
    })
}

/// Apply a curve elementwise over columns broadcast to `n`.
fn curve<'py, const K: usize>(
    py: Python<'py>,
    names: [&str; K],
    args: [&Arr<'py>; K],
    n: usize,
    f: impl Fn([f64; K]) -> f64 + Sync,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let mut cols = [Column(&[][..]); K];
    for k in 0..K {
        cols[k] = column(args[k], names[k], n)?;
    }
    let out = zeros(py, n)?;
    {
        let mut v = out.readwrite();
        let s = v.as_slice_mut().expect("fresh array");
        py.detach(|| {
            for (i, o) in s.iter_mut().enumerate() {
                *o = f(std::array::from_fn(|k| cols[k].at(i)));
            }
        });
    }
    Ok(out)
}

#[pyfunction]
fn active_force_length<'py>(
    py: Python<'py>,
    norm_fiber_length: Arr<'py>,
    kshape_active: Arr<'py>,
    n: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    curve(
        py,
        ["norm_fiber_length", "kshape_active"],
        [&norm_fiber_length, &kshape_active],
        n,
        |x| curves::active_force_length(x[0], x[1]),
    )
}

#[pyfunction]
fn passive_force_length<'py>(
    py: Python<'py>,
    norm_fiber_length: Arr<'py>,
    fmax_muscle_strain: Arr<'py>,
    kshape_passive: Arr<'py>,
    n: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    curve(
        py,
        ["norm_fiber_length", "fmax_muscle_strain", "kshape_passive"],
        [&norm_fiber_length, &fmax_muscle_strain, &kshape_passive],
        n,
        |x| curves::passive_force_length(x[0], x[1], x[2]),
    )
}

#[pyfunction]
fn tendon_force_length<'py>(
    py: Python<'py>,
    tendon_strain: Arr<'py>,
    fmax_tendon_strain: Arr<'py>,
    n: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    curve(
        py,
        ["tendon_strain", "fmax_tendon_strain"],
        [&tendon_strain, &fmax_tendon_strain],
        n,
        |x| curves::tendon_force_length(x[0], x[1]),
    )
}

#[pyfunction]
fn force_velocity<'py>(
    py: Python<'py>,
    norm_fiber_velocity: Arr<'py>,
    af: Arr<'py>,
    flen: Arr<'py>,
    n: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    curve(
        py,
        ["norm_fiber_velocity", "af", "flen"],
        [&norm_fiber_velocity, &af, &flen],
        n,
        |x| curves::force_velocity(x[0], x[1], x[2]),
    )
}

#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn force_velocity_inverse<'py>(
    py: Python<'py>,
    contractile_force: Arr<'py>,
    activation: Arr<'py>,
    active_force_length: Arr<'py>,
    af: Arr<'py>,
    flen: Arr<'py>,
    damping: Arr<'py>,
    n: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    curve(
        py,
        [
            "contractile_force",
            "activation",
            "active_force_length",
            "af",
            "flen",
            "damping",
        ],
        [
            &contractile_force,
            &activation,
            &active_force_length,
            &af,
            &flen,
            &damping,
        ],
        n,
        |x| curves::force_velocity_inverse(x[0], x[1], x[2], x[3], x[4], x[5]),
    )
}

/// One row of a parameter table for Python: (name, symbol, unit,
/// description, default, (lo, lo_open, hi, hi_open, expected, floor, floor_expected)).
type ParamRow = (
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    f64,
    (f64, bool, f64, bool, &'static str, f64, &'static str),
);

fn param_table(table: &[thelen::params::Field]) -> Vec<ParamRow> {
    table
        .iter()
        .map(|f| {
            let r = &f.range;
            (
                f.name,
                f.symbol,
                f.unit,
                f.description,
                f.default,
                (
                    r.lo,
                    r.lo_open,
                    r.hi,
                    r.hi_open,
                    r.expected,
                    f.floor,
                    f.floor_expected,
                ),
            )
        })
        .collect()
}

/// The natural cubic splines through `(times, values[r])` for each row r
/// (`values`: rows * K, flat): coefficients (rows * (K - 1) * 4, flat), as
/// `thelen::signal::natural_cubic` computes them (O(K) per row).
#[pyfunction]
fn natural_cubic<'py>(
    py: Python<'py>,
    times: Arr<'py>,
    values: Arr<'py>,
    rows: usize,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let t = slice(&times, "times")?;
    let y = slice(&values, "values")?;
    let k = t.len();
    if k < 2 || y.len() != rows * k {
        return Err(PyValueError::new_err(format!(
            "natural_cubic: {} values for {rows} rows of {k} knots (K >= 2)",
            y.len()
        )));
    }
    let out = empty1(py, rows * (k - 1) * 4)?;
    {
        let mut w = out.readwrite();
        let o = w.as_slice_mut().expect("fresh array");
        py.detach(|| {
            for (r, row) in o.chunks_exact_mut(4 * (k - 1)).enumerate() {
                thelen::signal::natural_cubic_into(t, &y[r * k..(r + 1) * k], row);
            }
        });
    }
    Ok(out)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("OUTPUTS", thelen::OUTPUTS.to_vec())?;
    m.add("FIELDS", thelen::params::FIELDS.to_vec())?;
    m.add("OUTPUTS_OPENSIM4", thelen::opensim4::OUTPUTS.to_vec())?;
    m.add("FIELDS_OPENSIM4", thelen::opensim4::FIELDS.to_vec())?;
    m.add("PARAMS", param_table(&thelen::params::TABLE))?;
    m.add(
        "PARAMS_OPENSIM4",
        param_table(&thelen::opensim4::params::TABLE),
    )?;
    m.add(
        "SIGNIFICANT_REAL",
        thelen::opensim4::params::SIGNIFICANT_REAL,
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(format::format_rows, m)?)?;
    m.add_function(wrap_pyfunction!(checks::check_times, m)?)?;
    m.add_function(wrap_pyfunction!(checks::first_non_finite, m)?)?;
    m.add_function(wrap_pyfunction!(checks::first_outside, m)?)?;
    m.add_function(wrap_pyfunction!(checks::check_pieces, m)?)?;
    m.add_function(wrap_pyfunction!(checks::cubic_outside, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_one, m)?)?;
    m.add_function(wrap_pyfunction!(derivatives, m)?)?;
    m.add_function(wrap_pyfunction!(active_force_length, m)?)?;
    m.add_function(wrap_pyfunction!(passive_force_length, m)?)?;
    m.add_function(wrap_pyfunction!(tendon_force_length, m)?)?;
    m.add_function(wrap_pyfunction!(force_velocity, m)?)?;
    m.add_function(wrap_pyfunction!(force_velocity_inverse, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(equilibrium, m)?)?;
    m.add_function(wrap_pyfunction!(equilibrium_opensim, m)?)?;
    m.add_function(wrap_pyfunction!(natural_cubic, m)?)?;
    m.add_class::<stepper::Stepper>()?;
    m.add("SIM_OUTPUTS", batch::sim_outputs::<thelen::Muscle>())?;
    m.add("MAX_THREADS", max_threads())?;
    m.add(
        "SIM_OUTPUTS_OPENSIM4",
        batch::sim_outputs::<thelen::opensim4::Muscle>(),
    )?;
    Ok(())
}

#[pyfunction]
#[pyo3(signature = (formulation, params, activation, mtu_length, n, threads=None))]
fn equilibrium<'py>(
    py: Python<'py>,
    formulation: &str,
    params: Vec<Arr<'py>>,
    activation: Arr<'py>,
    mtu_length: Arr<'py>,
    n: usize,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let a = column(&activation, "activation", n)?;
    let lmt = column(&mtu_length, "mtu_length", n)?;
    with_formulation!(formulation, M => {
        let cols = param_columns::<M>(&params, n)?;
        let pc = ParamColumns(&cols);
        let out = empty1(py, n)?;
        {
            let mut v = out.readwrite();
            let s = v.as_slice_mut().expect("fresh array");
            run(py, threads, equilibrium_size(n), |c| batch::equilibrium_many::<M>(&pc, a, lmt, s, c))?.map_err(|e| batch_error(py, e))?;
        }
        Ok(out)
    })
}

/// OpenSim's own initialisation of the formulation named `formulation`
/// (opensim3, opensim3.0, opensim4): rows fiber length, status, iterations.
#[pyfunction]
#[pyo3(signature = (formulation, params, activation, mtu_length, mtu_speed, n, threads=None))]
#[allow(clippy::too_many_arguments)]
fn equilibrium_opensim<'py>(
    py: Python<'py>,
    formulation: &str,
    params: Vec<Arr<'py>>,
    activation: Arr<'py>,
    mtu_length: Arr<'py>,
    mtu_speed: Arr<'py>,
    n: usize,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    fn go<'py, M: thelen::opensim4::equilibrium::OpenSimInit>(
        py: Python<'py>,
        params: &[Arr<'py>],
        a: Column<'_>,
        lmt: Column<'_>,
        vmt: Column<'_>,
        n: usize,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let cols = param_columns::<M>(params, n)?;
        let pc = ParamColumns(&cols);
        // rows: fiber length, status, iterations
        let out = empty(py, 3, n)?;
        {
            let mut v = out.readwrite();
            let mut rows = rows_of(&mut v, n).into_iter();
            if let (Some(sf), Some(ss), Some(si)) = (rows.next(), rows.next(), rows.next()) {
                run(py, threads, equilibrium_size(n), |c| {
                    batch::opensim_equilibrium_many::<M>(&pc, a, lmt, vmt, sf, ss, si, c)
                })?
                .map_err(|e| batch_error(py, e))?;
            }
        }
        Ok(out)
    }
    let a = column(&activation, "activation", n)?;
    let lmt = column(&mtu_length, "mtu_length", n)?;
    let vmt = column(&mtu_speed, "mtu_speed", n)?;
    match formulation {
        "opensim3" => go::<thelen::opensim3::Muscle31>(py, &params, a, lmt, vmt, n, threads),
        "opensim3.0" => go::<thelen::opensim3::Muscle30>(py, &params, a, lmt, vmt, n, threads),
        "opensim4" => go::<thelen::opensim4::Muscle>(py, &params, a, lmt, vmt, n, threads),
        other => Err(PyValueError::new_err(format!(
            "OpenSim's initialisation is that of opensim3, opensim3.0 or opensim4, not {other:?}"
        ))),
    }
}
