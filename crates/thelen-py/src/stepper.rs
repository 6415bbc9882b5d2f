//! `_core.Stepper`: the co-simulation stepper (`thelen::stepper::Muscles`)
//! of either formulation, behind `thelen.Muscles`.

use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyString};
use thelen::batch::{self, Column, ParamColumns};
use thelen::simulate::{Options, Stats};
use thelen::stepper::{Muscles, StepError};
use thelen::Formulation;

use crate::{column, param_columns, run, Arr};

#[derive(Clone)]
enum Any {
    O2(Muscles<thelen::Muscle>),
    O31(Muscles<thelen::opensim3::Muscle31>),
    O30(Muscles<thelen::opensim3::Muscle30>),
    O4(Muscles<thelen::opensim4::Muscle>),
}

/// Calls `$body` with `$m` the stepper of either formulation and `$M` its type.
macro_rules! each {
    ($s:expr, $m:ident, $M:ident => $body:expr) => {
        match $s {
            Any::O2($m) => {
                #[allow(dead_code)]
                type $M = thelen::Muscle;
                $body
            }
            Any::O31($m) => {
                #[allow(dead_code)]
                type $M = thelen::opensim3::Muscle31;
                $body
            }
            Any::O30($m) => {
                #[allow(dead_code)]
                type $M = thelen::opensim3::Muscle30;
                $body
            }
            Any::O4($m) => {
                #[allow(dead_code)]
                type $M = thelen::opensim4::Muscle;
                $body
            }
        }
    };
}

/// Whether a step of `dt` may take long (more than about 1e5 step attempts
/// in all at the muscles' next step sizes `h`, 1e-5 s where not chosen
/// yet): it then runs interruptibly, Ctrl-C raising KeyboardInterrupt
/// within 0.2 s (docs/reliability.md); a short step runs on this thread.
fn long_step(dt: f64, h: &[f64]) -> bool {
    const ATTEMPTS: f64 = 1e5;
    let mut attempts = 0.0;
    for &hi in h {
        attempts += dt / if hi > 0.0 { hi } else { 1e-5 };
        if !(attempts <= ATTEMPTS) {
            return true;
        }
    }
    false
}

/// An input of a step: a float, or a float64 array of one value per muscle
/// (read in place when contiguous, else copied: a column of a 2-D array).
enum Input<'py> {
    Scalar([f64; 1]),
    Array(Bound<'py, PyArray1<f64>>),
    Copied(Vec<f64>),
}

impl Input<'_> {
    fn column(&self, name: &str) -> PyResult<Column<'_>> {
        match self {
            Input::Scalar(v) => Ok(Column(&v[..])),
            // SAFETY: a C-contiguous array (checked in `input`), only read while the step
            // runs; the step writes only `out`, which is none of the inputs (checked in `step`).
            Input::Array(a) => unsafe { a.as_slice() }.map(Column).map_err(|_| {
                PyValueError::new_err(format!("{name}: expected a contiguous float64 array"))
            }),
            Input::Copied(v) => Ok(Column(v)),
        }
    }
}

/// An `InputError` (thelen.errors) about argument `name`.
fn input_error(py: Python<'_>, name: &str, message: String, expected: &str) -> PyErr {
    let make = || -> PyResult<PyErr> {
        let kw = PyDict::new(py);
        kw.set_item("field", name)?;
        kw.set_item("expected", expected)?;
        let e = py
            .import("thelen.errors")?
            .getattr("InputError")?
            .call((message,), Some(&kw))?;
        Ok(PyErr::from_value(e))
    };
    make().unwrap_or_else(|e| e)
}

/// Whether `obj` is a bool (Python's, NumPy's, or an array of them): refused where a number is meant.
fn is_bool(obj: &Bound<'_, PyAny>) -> bool {
    obj.is_instance_of::<PyBool>()
        || obj
            .getattr("dtype")
            .and_then(|d| d.getattr("kind"))
            .is_ok_and(|k| k.extract::<String>().is_ok_and(|k| k == "b"))
}

/// A real number argument (a float, an int, a NumPy scalar; not a bool, a string, None).
fn number(py: Python<'_>, obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if let Ok(f) = obj.cast::<PyFloat>() {
        return Ok(f.value());
    }
    let shown = || {
        obj.repr()
            .map(|r| r.to_string())
            .unwrap_or_else(|_| "?".into())
    };
    if is_bool(obj) {
        return Err(input_error(
            py,
            name,
            format!("{name}: got the bool {}; expected a real number", shown()),
            "a real number",
        ));
    }
    if obj.is_instance_of::<PyString>()
        || obj.is_none()
        || obj.is_instance_of::<pyo3::types::PyComplex>()
    {
        return Err(input_error(
            py,
            name,
            format!(
                "{name}: got {} ({}); expected a real number",
                shown(),
                obj.get_type().name()?
            ),
            "a real number",
        ));
    }
    obj.extract::<f64>().map_err(|e| {
        input_error(
            py,
            name,
            format!("{name}: got {}: {e}; expected a real number", shown()),
            "a real number",
        )
    })
}

fn input<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Input<'py>> {
    if let Ok(f) = obj.cast::<PyFloat>() {
        return Ok(Input::Scalar([f.value()]));
    }
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        if a.is_c_contiguous() {
            return Ok(Input::Array(a.clone()));
        }
        // a strided view (a column of an (N, K) array, say): copied here, without NumPy calls
        // SAFETY: only read, while the interpreter is held (nothing else runs to change it).
        return Ok(Input::Copied(
            unsafe { a.as_array() }.iter().copied().collect(),
        ));
    }
    if is_bool(obj) {
        return Err(input_error(
            py,
            name,
            format!("{name}: got a bool; expected a real number or an array of real numbers"),
            "a real number",
        ));
    }
    // anything else array-like (ints, lists, 0-d arrays, other dtypes), through NumPy
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (obj, "float64")).map_err(|_| {
        input_error(
            py,
            name,
            format!("{name}: expected a real number or an array of real numbers"),
            "a real number or an array of real numbers",
        )
    })?;
    let arr = np.call_method1("ascontiguousarray", (arr,))?;
    let ndim: usize = arr.getattr("ndim")?.extract()?;
    match ndim {
        0 => Ok(Input::Scalar([arr.call_method0("item")?.extract()?])),
        1 => Ok(Input::Array(arr.cast_into::<PyArray1<f64>>()?)),
        _ => Err(PyValueError::new_err(format!(
            "{name}: expected a scalar or one value per muscle, got {ndim} dimensions"
        ))),
    }
}

/// A step's failure as thelen's typed exception (`crate::error_object`),
/// its message naming the muscle, `index` the muscle (None: the call).
fn step_error(py: Python<'_>, (i, e): StepError) -> PyErr {
    let who = i.map(|i| format!("muscle {i}: ")).unwrap_or_default();
    match crate::error_object(py, i, &e, &who) {
        Ok(obj) => PyErr::from_value(obj),
        Err(err) => err,
    }
}

/// The most muscles a step runs on the calling thread alone when no thread count was given.
const SERIAL_STEP: usize = 256;

fn writeable(a: &Bound<'_, numpy::PyArrayDyn<f64>>) -> bool {
    // SAFETY: reads the flags of a live array object.
    unsafe { (*a.as_array_ptr()).fields.flags & numpy::npyffi::flags::NPY_ARRAY_WRITEABLE != 0 }
}

/// N muscles advanced one step at a time (see `thelen.Muscles`).
#[pyclass(module = "thelen._core")]
#[derive(Clone)]
pub struct Stepper {
    inner: Any,
    /// The quantities a step returns (indices into the formulation's simulation outputs).
    outputs: Vec<usize>,
    threads: Option<usize>,
    last: Stats,
}

#[pymethods]
impl Stepper {
    #[new]
    #[pyo3(signature = (formulation, params, n, activation, fiber_length, time, rtol, atol_activation, atol_fiber_length, h_max, max_steps, events, outputs, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        formulation: &str,
        params: Vec<Arr<'_>>,
        n: usize,
        activation: Arr<'_>,
        fiber_length: Arr<'_>,
        time: f64,
        rtol: f64,
        atol_activation: f64,
        atol_fiber_length: Arr<'_>,
        h_max: f64,
        max_steps: u64,
        events: bool,
        outputs: Vec<usize>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let a = column(&activation, "activation", n)?;
        let l = column(&fiber_length, "fiber_length", n)?;
        let atol_l = column(&atol_fiber_length, "atol", n)?;
        let options: Vec<Options> = (0..n)
            .map(|i| Options {
                rtol,
                atol: [atol_activation, atol_l.at(i)],
                h_max,
                max_steps,
                events,
                h_init: 0.0,
            })
            .collect();
        let state: Vec<[f64; 2]> = (0..n).map(|i| [a.at(i), l.at(i)]).collect();
        fn make<M: Formulation>(
            params: &[Arr<'_>],
            n: usize,
            options: Vec<Options>,
            state: Vec<[f64; 2]>,
            time: f64,
            outputs: &[usize],
        ) -> PyResult<Result<Muscles<M>, StepError>> {
            let cols = param_columns::<M>(params, n)?;
            let pc = ParamColumns(&cols);
            let mut cache = None;
            let muscles = (0..n).map(|i| pc.muscle_at::<M>(i, &mut cache)).collect();
            let nq = batch::sim_quantities::<M>();
            if let Some(&q) = outputs.iter().find(|&&q| q >= nq) {
                return Err(PyValueError::new_err(format!(
                    "outputs: index {q} is not below {nq}"
                )));
            }
            Ok(Muscles::new(muscles, options, state, time))
        }
        let inner = match formulation {
            "opensim2" => make::<thelen::Muscle>(&params, n, options, state, time, &outputs)?.map(Any::O2),
            "opensim3" => make::<thelen::opensim3::Muscle31>(&params, n, options, state, time, &outputs)?.map(Any::O31),
            "opensim3.0" => make::<thelen::opensim3::Muscle30>(&params, n, options, state, time, &outputs)?.map(Any::O30),
            "opensim4" => make::<thelen::opensim4::Muscle>(&params, n, options, state, time, &outputs)?.map(Any::O4),
            other => return Err(PyValueError::new_err(format!("unknown formulation {other:?}: expected 'opensim2', 'opensim3', 'opensim3.0' or 'opensim4'"))),
        }
        .map_err(|e| step_error(py, e))?;
        Ok(Stepper {
            inner,
            outputs,
            threads,
            last: Stats::default(),
        })
    }

    /// Advance by `dt`; the outputs at the new time, (N,) for one quantity, else (Q, N).
    /// `mtu_speed` defaults to 0 (a length held over the step), as `thelen.Muscles.step` documents.
    #[pyo3(signature = (dt, excitation, mtu_length, mtu_speed=None, out=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        dt: &Bound<'py, PyAny>,
        excitation: &Bound<'py, PyAny>,
        mtu_length: &Bound<'py, PyAny>,
        mtu_speed: Option<&Bound<'py, PyAny>>,
        out: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let dt = number(py, dt, "dt")?;
        let zero; // made only when mtu_speed is left out (the lean path allocates nothing)
        let mtu_speed = match mtu_speed {
            Some(v) => v,
            None => {
                zero = PyFloat::new(py, 0.0).into_any();
                &zero
            }
        };
        let n = each!(&self.inner, m, M => m.len());
        let q = self.outputs.len();
        let (u, l, v) = (
            input(py, excitation, "excitation")?,
            input(py, mtu_length, "mtu_length")?,
            input(py, mtu_speed, "mtu_speed")?,
        );
        let (u, l, v) = (
            u.column("excitation")?,
            l.column("mtu_length")?,
            v.column("mtu_speed")?,
        );
        if let Some(o) = &out {
            if [excitation, mtu_length, mtu_speed].iter().any(|x| x.is(o)) {
                return Err(PyValueError::new_err("out: must not be one of the inputs"));
            }
        }
        let want: &[usize] = if q == 1 { &[n][..] } else { &[q, n][..] };
        let out = match out {
            Some(o) => {
                let ok = o
                    .cast::<numpy::PyArrayDyn<f64>>()
                    .is_ok_and(|a| a.shape() == want && a.is_c_contiguous() && writeable(a));
                if !ok {
                    let shape = o
                        .getattr("shape")
                        .map(|s| s.to_string())
                        .unwrap_or_else(|_| "none".into());
                    return Err(PyValueError::new_err(format!(
                        "out: expected a writeable, C-contiguous float64 array of shape {want:?}, got {} of shape {shape}",
                        o.get_type().name()?
                    )));
                }
                o
            }
            None if q == 1 => crate::empty1(py, n)?.into_any(),
            None => crate::empty(py, q, n)?.into_any(),
        };
        let outputs = &self.outputs;
        let threads = self.threads;
        let inner = &mut self.inner;
        let arr = out.cast::<numpy::PyArrayDyn<f64>>()?;
        // SAFETY: checked C-contiguous and writeable above; nothing else holds a
        // Rust view of it, and the interpreter is held while a small step runs
        // (a large one releases it, as NumPy's own functions do).
        let flat = unsafe { arr.as_slice_mut() }
            .map_err(|_| PyValueError::new_err("out: expected a C-contiguous array"))?;
        let mut rows: Vec<&mut [f64]> = if n == 0 {
            (0..q).map(|_| &mut [][..]).collect()
        } else {
            flat.chunks_mut(n).collect()
        };
        let serial = batch::simulate_is_serial(n);
        let here = threads == Some(1) || (threads.is_none() && n <= SERIAL_STEP);
        let result = if long_step(dt, each!(&*inner, m, M => m.h_next())) {
            // maybe long (a large dt for the step sizes): interruptible by Ctrl-C (`run`)
            run(
                py,
                threads,
                (true, here || serial),
                |c| each!(inner, m, M => { m.serial = here; m.step(dt, u, l, v, outputs, &mut rows, c) }),
            )?
        } else if here {
            // one thread asked for, or too few muscles for a step to be worth sharing (handing
            // it to a pool and back costs more than it saves: 92 muscles at 1 ms, 50 vs 57 ms
            // for 1 s): done here, on this thread
            each!(inner, m, M => { m.serial = true; m.step(dt, u, l, v, outputs, &mut rows, &batch::NEVER) })
        } else {
            run(
                py,
                threads,
                (false, serial),
                |c| each!(inner, m, M => m.step(dt, u, l, v, outputs, &mut rows, c)),
            )?
        };
        self.last = result.map_err(|e| step_error(py, e))?;
        Ok(out)
    }

    /// Set every state (activation, fiber length: one value or one per muscle) and the time.
    fn set_state(
        &mut self,
        py: Python<'_>,
        activation: Arr<'_>,
        fiber_length: Arr<'_>,
        time: f64,
    ) -> PyResult<()> {
        let n = each!(&self.inner, m, M => m.len());
        let a = column(&activation, "activation", n)?;
        let l = column(&fiber_length, "fiber_length", n)?;
        let state = (0..n).map(|i| [a.at(i), l.at(i)]).collect();
        each!(&mut self.inner, m, M => m.set_state(state, time)).map_err(|e| step_error(py, e))
    }

    #[getter]
    fn activation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = each!(&self.inner, m, M => m.state().iter().map(|y| y[0]).collect());
        PyArray1::from_vec(py, v)
    }

    #[getter]
    fn fiber_length<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = each!(&self.inner, m, M => m.state().iter().map(|y| y[1]).collect());
        PyArray1::from_vec(py, v)
    }

    /// Each muscle's next step size, s (0: chosen automatically).
    #[getter]
    fn h_next<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, each!(&self.inner, m, M => m.h_next()))
    }

    fn set_h_next(&mut self, py: Python<'_>, h: Arr<'_>) -> PyResult<()> {
        let h = crate::slice(&h, "h_next")?;
        each!(&mut self.inner, m, M => m.set_h_next(h)).map_err(|e| step_error(py, e))
    }

    /// An independent copy (states, time, step sizes, failure).
    fn copy(&self) -> Self {
        self.clone()
    }

    #[getter]
    fn time(&self) -> f64 {
        each!(&self.inner, m, M => m.time())
    }

    /// The failure that stopped the stepping (a message), or None.
    #[getter]
    fn failure(&self) -> Option<String> {
        each!(&self.inner, m, M => m.failure().map(|(i, e)| match i { Some(i) => format!("muscle {i}: {e}"), None => e.to_string() }))
    }

    /// The work of the last step, summed over the muscles.
    #[getter]
    fn last_stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let s = &self.last;
        d.set_item("n_accepted", s.n_accepted)?;
        d.set_item("n_rejected", s.n_rejected)?;
        d.set_item("n_fev", s.n_fev)?;
        d.set_item("n_events", s.n_events)?;
        d.set_item("n_segments", s.n_segments)?;
        Ok(d)
    }
}
