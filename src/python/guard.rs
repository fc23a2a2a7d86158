//! What every entry point of the binding goes through, so that no panic, Ctrl-C or
//! concurrent use reaches Python as anything but a typed error:
//! - [`call`] wraps each method body: a panic becomes `InternalError` with its message and
//!   place (the panic hook records them and prints nothing, unless `SWARMPC_PANIC_TRACE`
//!   is set);
//! - [`core`] runs core work with the GIL released and watched for Ctrl-C: checkpoints in
//!   the core's long loops poll Python's signal handlers every 50 ms (`crate::interrupt`),
//!   and an interrupted call returns Python's `KeyboardInterrupt`;
//! - [`Shared`] holds a class's state behind a mutex taken with `try_lock`: a second
//!   thread gets `BusyError` instead of waiting or pyo3's "Already borrowed"; a call whose
//!   core work was interrupted or panicked partway marks the state, and every later call
//!   but `reset()` and the size getters raises `StateError` until a reset clears it;
//! - argument helpers turn a negative or too large integer into a `ConfigError` (or
//!   `IndexError` for an index) stating the range, where pyo3 would raise OverflowError;
//! - `_debug_panic_next(entry)` makes the next call of a named entry point panic, for the
//!   tests.

use std::any::Any;
use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard, OnceLock, TryLockError};

use pyo3::prelude::*;
use pyo3::types::PyInt;

use super::errors::{busy_error, field_error, internal_error, state_error};
use crate::interrupt::{self, Interrupted};

thread_local! {
    /// The message and place of this thread's last panic (set by the hook).
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
    /// The KeyboardInterrupt (or other error) a signal handler raised during a watched call.
    static PENDING: RefCell<Option<PyErr>> = const { RefCell::new(None) };
}

/// Whether panics print as Rust's default hook does (`SWARMPC_PANIC_TRACE` set and not
/// "0"; `RUST_BACKTRACE` then adds backtraces). Read once.
fn trace_panics() -> bool {
    static TRACE: OnceLock<bool> = OnceLock::new();
    *TRACE.get_or_init(|| std::env::var_os("SWARMPC_PANIC_TRACE").is_some_and(|v| !v.is_empty() && v != "0"))
}

/// Replace the panic hook of this library (each Rust library has its own): record the
/// message and place for the exception, print nothing unless asked for.
pub fn install_panic_hook() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let msg = payload_message(info.payload());
            let text = match info.location() {
                Some(l) => format!("{msg} (at {}:{})", l.file(), l.line()),
                None => msg,
            };
            LAST_PANIC.with_borrow_mut(|p| *p = Some(text));
            if trace_panics() {
                default(info);
            }
        }));
    });
}

fn payload_message(p: &(dyn Any + Send)) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown panic".into())
}

/// Why guarded core code did not return.
pub enum Fault {
    /// A panic (a bug): its message and place.
    Panic(String),
    /// A checkpoint saw Ctrl-C (or another signal handler raised).
    Interrupted,
}

impl Fault {
    fn from_payload(p: Box<dyn Any + Send>) -> Fault {
        if p.is::<Interrupted>() {
            return Fault::Interrupted;
        }
        // On rayon workers the hook ran on another thread: fall back to the payload.
        let recorded = LAST_PANIC.with_borrow_mut(|l| l.take());
        let msg = payload_message(&*p);
        match recorded {
            Some(r) if r.starts_with(&msg) => Fault::Panic(r),
            _ => Fault::Panic(msg),
        }
    }

    /// The Python exception for this fault in entry point `entry`.
    pub fn into_py(self, py: Python<'_>, entry: &str) -> PyErr {
        match self {
            Fault::Panic(msg) => internal_error(py, format!("internal error in {entry}: {msg}")),
            Fault::Interrupted => PENDING
                .with_borrow_mut(|p| p.take())
                .unwrap_or_else(|| pyo3::exceptions::PyKeyboardInterrupt::new_err(format!("{entry} was interrupted"))),
        }
    }

    /// Why an object is unusable after this fault in `entry`.
    fn reason(&self, entry: &str) -> String {
        match self {
            Fault::Panic(_) => format!("{entry} failed inside the core (InternalError) partway"),
            Fault::Interrupted => format!("{entry} was interrupted (KeyboardInterrupt) partway"),
        }
    }
}

static DEBUG_ARMED: AtomicBool = AtomicBool::new(false);
/// (entry point, inside the core region) of the armed forced panic.
static DEBUG_TARGET: Mutex<Option<(String, bool)>> = Mutex::new(None);

fn debug_panic(entry: &str, in_core: bool) {
    if !DEBUG_ARMED.load(Ordering::Relaxed) {
        return;
    }
    let mut t = DEBUG_TARGET.lock().unwrap_or_else(|e| e.into_inner());
    if t.as_ref().is_some_and(|(e, c)| e == entry && *c == in_core) {
        *t = None;
        DEBUG_ARMED.store(false, Ordering::Relaxed);
        drop(t);
        panic!("forced panic in {entry} (_debug_panic_next)");
    }
}

/// For tests: the next call of entry point `entry` ("World.step", "certify", ...) panics,
/// at its start or, with `inside_core`, in its core work with the GIL released (entry
/// points without such work then never panic). `None` disarms.
#[pyfunction]
#[pyo3(name = "_debug_panic_next", signature = (entry, inside_core = false))]
pub fn debug_panic_next(entry: Option<String>, inside_core: bool) {
    let mut t = DEBUG_TARGET.lock().unwrap_or_else(|e| e.into_inner());
    DEBUG_ARMED.store(entry.is_some(), Ordering::Relaxed);
    *t = entry.map(|e| (e, inside_core));
}

/// Run an entry point's body; a panic becomes InternalError naming `entry`.
pub fn call<R>(py: Python<'_>, entry: &str, f: impl FnOnce() -> PyResult<R>) -> PyResult<R> {
    match catch_unwind(AssertUnwindSafe(|| {
        debug_panic(entry, false);
        f()
    })) {
        Ok(r) => r,
        Err(p) => Err(Fault::from_payload(p).into_py(py, entry)),
    }
}

fn poll_signals() -> bool {
    Python::attach(|py| match py.check_signals() {
        Ok(()) => false,
        Err(e) => {
            PENDING.with_borrow_mut(|p| *p = Some(e));
            true
        }
    })
}

/// Run core work with the GIL released, watched for Ctrl-C, catching panics.
pub fn core<R: Send>(py: Python<'_>, entry: &str, f: impl FnOnce() -> R + Send) -> Result<R, Fault> {
    py.detach(|| {
        catch_unwind(AssertUnwindSafe(|| {
            interrupt::watched(poll_signals, || {
                debug_panic(entry, true);
                f()
            })
        }))
        .map_err(Fault::from_payload)
    })
}

/// [`core`] for work without state to mark: a fault is its Python exception.
pub fn core_py<R: Send>(py: Python<'_>, entry: &str, f: impl FnOnce() -> R + Send) -> PyResult<R> {
    core(py, entry, f).map_err(|e| e.into_py(py, entry))
}

/// A class's state, used by one thread at a time.
pub struct Shared<T> {
    class: &'static str,
    cell: Mutex<Slot<T>>,
}

/// The state and whether a call left it half-updated.
pub struct Slot<T> {
    pub v: T,
    broken: Option<String>,
}

impl<T> Shared<T> {
    pub fn new(class: &'static str, v: T) -> Shared<T> {
        Shared { class, cell: Mutex::new(Slot { v, broken: None }) }
    }

    /// The state, usable or not (for resets and size getters); BusyError while another
    /// thread holds it.
    pub fn lock(&self, py: Python<'_>) -> PyResult<MutexGuard<'_, Slot<T>>> {
        match self.cell.try_lock() {
            Ok(g) => Ok(g),
            // A panic is caught inside the lock, so poisoning only follows a bug in here;
            // the state is marked by the call that panicked.
            Err(TryLockError::Poisoned(e)) => Ok(e.into_inner()),
            Err(TryLockError::WouldBlock) => Err(busy_error(
                py,
                format!(
                    "this {} is in use by another thread (or by a call still running on it): swarmpc objects are not thread-safe, use one per thread",
                    self.class
                ),
            )),
        }
    }

    /// The state, or StateError when a call left it half-updated.
    pub fn usable(&self, py: Python<'_>) -> PyResult<MutexGuard<'_, Slot<T>>> {
        let g = self.lock(py)?;
        if let Some(why) = &g.broken {
            return Err(state_error(py, format!("this {} must be reset first: {why}", self.class)));
        }
        Ok(g)
    }
}

impl<T: Send> Slot<T> {
    /// Run core work on the state ([`core`]); a fault marks the state unusable.
    pub fn run<R: Send>(&mut self, py: Python<'_>, entry: &str, f: impl FnOnce(&mut T) -> R + Send) -> PyResult<R> {
        let v = &mut self.v;
        core(py, entry, move || f(v)).map_err(|fault| {
            self.broken = Some(fault.reason(entry));
            fault.into_py(py, entry)
        })
    }

    /// Mark the state unusable after a fault elsewhere (another object's call).
    pub fn mark(&mut self, why: String) {
        self.broken = Some(why);
    }

    /// A reset succeeded: the state is whole again.
    pub fn restored(&mut self) {
        self.broken = None;
    }

    pub fn is_broken(&self) -> bool {
        self.broken.is_some()
    }
}

/// The range message of an integer argument.
fn int_of(arg: &Bound<'_, PyAny>) -> Option<String> {
    arg.cast::<PyInt>().ok().map(|i| i.to_string()).or_else(|| {
        // numpy integers and other __index__ types
        arg.call_method0("__index__").ok().map(|i| i.to_string())
    })
}

/// A seed (0 ..= 2**64 − 1) or ConfigError on field `name`; TypeError for a non-integer.
pub fn seed_arg(py: Python<'_>, arg: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<u64>> {
    let Some(a) = arg.filter(|a| !a.is_none()) else { return Ok(None) };
    match a.extract::<u64>() {
        Ok(s) => Ok(Some(s)),
        Err(e) => match int_of(a) {
            Some(v) => Err(field_error(py, name, format!("must be an integer in 0 ..= 2**64 - 1, got {v}"))),
            None => Err(e),
        },
    }
}

/// A count or size (0 ..= `max`) or ConfigError on field `name`.
pub fn count_arg(py: Python<'_>, a: &Bound<'_, PyAny>, name: &str, max: usize) -> PyResult<usize> {
    let out_of_range = |v: String| field_error(py, name, format!("must be an integer in 0 ..= {max}, got {v}"));
    match a.extract::<usize>() {
        Ok(n) if n <= max => Ok(n),
        Ok(n) => Err(out_of_range(n.to_string())),
        Err(e) => match int_of(a) {
            Some(v) => Err(out_of_range(v)),
            None => Err(e),
        },
    }
}

/// An index into `0..len` of `what` ("agent", "env"), or IndexError stating the range.
pub fn index_arg(a: &Bound<'_, PyAny>, what: &str, len: usize) -> PyResult<usize> {
    let out_of_range =
        |v: String| pyo3::exceptions::PyIndexError::new_err(format!("{what} index {v} out of range 0..{len}"));
    match a.extract::<usize>() {
        Ok(i) if i < len => Ok(i),
        Ok(i) => Err(out_of_range(i.to_string())),
        Err(e) => match int_of(a) {
            Some(v) => Err(out_of_range(v)),
            None => Err(e),
        },
    }
}
