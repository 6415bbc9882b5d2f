//! Threads for the core's batches: the pools (one per thread count, built
//! once and reused) and `run`, which releases the interpreter and keeps a
//! long call interruptible by Ctrl-C.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use thelen::batch::Cancel;

/// The most worker threads a call may ask for: 4 per core (more only
/// oversubscribes the machine; each distinct count keeps a pool alive).
pub(crate) fn max_threads() -> usize {
    static MAX: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *MAX.get_or_init(|| 4 * std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// The most thread pools kept alive at once (distinct `threads` counts).
const MAX_POOLS: usize = 4;

/// The pool of `threads` threads (None: rayon's global pool), built once per
/// count and reused by every later call (at most `MAX_POOLS` counts are kept).
pub(crate) fn pool(threads: Option<usize>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
    static POOLS: Mutex<Option<HashMap<usize, Arc<rayon::ThreadPool>>>> = Mutex::new(None);
    let Some(k) = threads else { return Ok(None) };
    if k == 0 || k > max_threads() {
        return Err(PyValueError::new_err(format!(
            "threads must be in [1, {}], got {k}",
            max_threads()
        )));
    }
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    let pools = pools.get_or_insert_with(HashMap::new);
    if let Some(p) = pools.get(&k) {
        return Ok(Some(p.clone()));
    }
    if pools.len() >= MAX_POOLS {
        // a pool's threads end when its last user drops it
        pools.clear();
    }
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start {k} threads: {e}")))?,
    );
    pools.insert(k, p.clone());
    Ok(Some(p))
}

/// Run `work` on `threads` threads with the interpreter released. A `long`
/// call runs on a helper thread while this one checks for signals every
/// 20 ms: Ctrl-C (or any signal whose handler raises) sets the work's
/// `Cancel` flag, waits for it to stop (between chunks or step attempts) and
/// raises the handler's exception, KeyboardInterrupt for SIGINT. A short call
/// runs here directly (it ends before a signal would matter).
///
/// `serial`: the work runs on the calling thread whatever the pool (one
/// chunk of states, a few muscles), so no pool is entered: `threads=` then
/// costs nothing.
pub(crate) fn run<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    (long, serial): (bool, bool),
    work: impl FnOnce(&Cancel) -> T + Send,
) -> PyResult<T> {
    let pool = if serial && threads.is_some_and(|k| k >= 1 && k <= max_threads()) {
        None
    } else {
        pool(threads)?
    };
    let cancel = Cancel::new(false);
    let exec = |c: &Cancel| match &pool {
        Some(p) => p.install(|| work(c)),
        None => work(c),
    };
    if !long {
        return Ok(py.detach(|| exec(&cancel)));
    }
    let done = (Mutex::new(false), std::sync::Condvar::new());
    std::thread::scope(|scope| {
        let (cancel, done) = (&cancel, &done);
        let handle = scope.spawn(move || {
            // says "done" when the work ends, also by a panic (then join reports it)
            struct Done<'d>(&'d (Mutex<bool>, std::sync::Condvar));
            impl Drop for Done<'_> {
                fn drop(&mut self) {
                    *self.0 .0.lock().unwrap_or_else(|e| e.into_inner()) = true;
                    self.0 .1.notify_all();
                }
            }
            let _done = Done(done);
            exec(cancel)
        });
        loop {
            let finished = py.detach(|| {
                let g = done.0.lock().unwrap_or_else(|e| e.into_inner());
                let (g, _) = done
                    .1
                    .wait_timeout_while(g, Duration::from_millis(20), |d| !*d)
                    .unwrap_or_else(|e| e.into_inner());
                *g
            });
            if finished {
                break;
            }
            if let Err(e) = py.check_signals() {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                let _ = py.detach(|| handle.join());
                return Err(e);
            }
        }
        handle
            .join()
            .map_err(|_| PyRuntimeError::new_err("the computation panicked"))
    })
}
