//! `_core.simulate`: the input signals as Python packs them, and the batch
//! simulation of either formulation with its results as arrays.

use super::*;

/// A signal from Python: a float (a constant), or (kind, times, coef (rows * pieces * 4, flat),
/// rows, initial (rows)) with kind 0 constant, 1 continuous (linear), 2 steps, 3 smooth
/// (natural cubic spline).
pub(crate) enum PySignal<'py> {
    Constant([[f64; 4]; 1], [f64; 1]),
    Packed((u8, Arr<'py>, Arr<'py>, usize, Arr<'py>)),
}

impl<'a, 'py> FromPyObject<'a, 'py> for PySignal<'py> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> Result<Self, Self::Error> {
        if let Ok(f) = obj.cast::<pyo3::types::PyFloat>() {
            let x = f.value();
            return Ok(PySignal::Constant([[x, 0.0, 0.0, 0.0]], [x]));
        }
        Ok(PySignal::Packed(obj.extract()?))
    }
}

struct SignalData<'a> {
    kind: thelen::signal::Kind,
    times: &'a [f64],
    coef: &'a [[f64; 4]],
    rows: usize,
    initial: &'a [f64],
}

fn signal_data<'a>(s: &'a PySignal<'_>, name: &str) -> PyResult<SignalData<'a>> {
    use thelen::signal::Kind;
    let s = match s {
        PySignal::Constant(coef, initial) => {
            return Ok(SignalData {
                kind: Kind::Constant,
                times: &[],
                coef: &coef[..],
                rows: 1,
                initial: &initial[..],
            })
        }
        PySignal::Packed(s) => s,
    };
    let kind = match s.0 {
        0 => Kind::Constant,
        1 => Kind::Continuous,
        2 => Kind::Steps,
        3 => Kind::Smooth,
        k => {
            return Err(PyValueError::new_err(format!(
                "{name}: unknown signal kind {k}"
            )))
        }
    };
    let times = slice(&s.1, name)?;
    let flat = slice(&s.2, name)?;
    let rows = s.3;
    let initial = slice(&s.4, name)?;
    if flat.len() % 4 != 0 || rows == 0 || initial.len() != rows {
        return Err(PyValueError::new_err(format!(
            "{name}: malformed signal arrays"
        )));
    }
    // SAFETY: [f64; 4] has the layout of 4 consecutive f64.
    let coef: &[[f64; 4]] =
        unsafe { std::slice::from_raw_parts(flat.as_ptr() as *const [f64; 4], flat.len() / 4) };
    let pieces = coef.len() / rows;
    let expect = if kind == Kind::Constant {
        1
    } else {
        times.len().saturating_sub(1)
    };
    if pieces * rows != coef.len()
        || pieces != expect
        || (kind != Kind::Constant && times.len() < 2)
    {
        return Err(PyValueError::new_err(format!(
            "{name}: {pieces} pieces per row for {} knots",
            times.len()
        )));
    }
    Ok(SignalData {
        kind,
        times,
        coef,
        rows,
        initial,
    })
}

impl<'a> SignalData<'a> {
    fn row(&self, i: usize) -> thelen::signal::Signal<'a> {
        let r = if self.rows == 1 { 0 } else { i };
        let pieces = self.coef.len() / self.rows;
        thelen::signal::Signal {
            kind: self.kind,
            times: self.times,
            coef: &self.coef[r * pieces..(r + 1) * pieces],
            initial: self.initial[r],
        }
    }
}

/// What `simulate` returns: the output rows, the stats rows, the statuses (None: all succeeded).
type SimResult<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
    Option<Vec<Option<Bound<'py, PyAny>>>>,
);

/// `simulate` of `n` muscles. Lean forms (`args`): `params` one (F,) array
/// for one muscle's fields, a signal a float for a constant, the initial
/// state and `atol_fiber_length` a float for one value (NaN: the default
/// start). Returns (the rows of the chosen outputs, each n * T values; the
/// stats, rows accepted, rejected, evaluations, events, segments, each n
/// values (int64); None when every muscle succeeded, else per muscle None or
/// its typed error).
#[pyfunction]
#[pyo3(signature = (formulation, params, n, t_out, excitation, mtu_length, initial_activation, initial_fiber_length, rtol, atol_activation, atol_fiber_length, h_max, max_steps, events, threads=None, outputs=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    formulation: &str,
    params: args::Params<'py>,
    n: usize,
    t_out: Arr<'py>,
    excitation: PySignal<'py>,
    mtu_length: PySignal<'py>,
    initial_activation: args::Value<'py>,
    initial_fiber_length: args::Value<'py>,
    rtol: f64,
    atol_activation: f64,
    atol_fiber_length: args::Value<'py>,
    h_max: f64,
    max_steps: u64,
    events: bool,
    threads: Option<usize>,
    outputs: Option<Vec<usize>>,
) -> PyResult<SimResult<'py>> {
    let t = slice(&t_out, "t")?;
    let exc = signal_data(&excitation, "excitation")?;
    let mtu = signal_data(&mtu_length, "mtu_length")?;
    for (s, name) in [(&exc, "excitation"), (&mtu, "mtu_length")] {
        if s.rows != 1 && s.rows != n {
            return Err(PyValueError::new_err(format!(
                "{name}: {} rows for {n} muscles",
                s.rows
            )));
        }
    }
    let a0 = initial_activation.column("initial_activation", n)?;
    let l0 = initial_fiber_length.column("initial_fiber_length", n)?;
    let atol_l = atol_fiber_length.column("atol", n)?;
    with_formulation!(formulation, M => {
        let cols = params.columns(M::FIELDS, n)?;
        let pc = ParamColumns(&cols);
        let mut cache = None;
        let jobs: Vec<batch::Job<M>> = (0..n)
            .map(|i| batch::Job {
                muscle: pc.muscle_at::<M>(i, &mut cache),
                inputs: thelen::simulate::Inputs { excitation: exc.row(i), mtu_length: mtu.row(i) },
                initial: [a0.at(i), l0.at(i)],
                options: thelen::simulate::Options {
                    rtol,
                    atol: [atol_activation, atol_l.at(i)],
                    h_max,
                    max_steps,
                    events,
                    h_init: 0.0,
                },
            })
            .collect();
        let nt = t.len();
        let nq = batch::sim_quantities::<M>();
        let wanted = outputs.unwrap_or_else(|| (0..nq).collect());
        if let Some(&q) = wanted.iter().find(|&&q| q >= nq) {
            return Err(PyValueError::new_err(format!("outputs: index {q} is not below {nq}")));
        }
        let per_row = n.checked_mul(nt).ok_or_else(|| pyo3::exceptions::PyMemoryError::new_err("simulate: result too large"))?;
        // 10 muscle-seconds or more (~3 ms of work and up): interruptible (the
        // helper thread costs ~0.1-0.5 ms; a shorter call ends before Ctrl-C matters)
        let span = if nt > 0 { t[nt - 1] - t[0] } else { 0.0 };
        let long = n as f64 * span >= 10.0;
        let (out, results) = args::fresh::<f64, 2, _>(py, [wanted.len(), per_row], |all| {
            let mut rows: Vec<&mut [f64]> =
                if per_row == 0 { (0..wanted.len()).map(|_| &mut [][..]).collect() } else { all.chunks_mut(per_row).collect() };
            run(py, threads, (long, batch::simulate_is_serial(n)), |c| batch::simulate_some::<M>(&jobs, t, &wanted, &mut rows, c))
        })?;
        let results = results?;
        // rows of n values (the counts stay far below 2**63)
        let (stats_out, ()) = args::fresh::<i64, 2, _>(py, [5, n], |st| {
            for (i, (s, _)) in results.iter().enumerate() {
                for (k, v) in [s.n_accepted, s.n_rejected, s.n_fev, s.n_events, s.n_segments].into_iter().enumerate() {
                    st[k * n + i] = v as i64;
                }
            }
        })?;
        // per muscle: None, or its error as the typed exception (index: the muscle)
        let status = if results.iter().all(|(_, r)| r.is_ok()) {
            None
        } else {
            Some(
                results
                    .into_iter()
                    .enumerate()
                    .map(|(i, (_, r))| r.err().map(|e| error_object(py, Some(i), &e, "")).transpose())
                    .collect::<PyResult<_>>()?,
            )
        };
        Ok((out, stats_out, status))
    })
}
