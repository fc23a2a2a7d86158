//! The exception tree: SwarmpcError and its typed subclasses. Created once per
//! interpreter with two bases where the Python convention asks for it (a ConfigError is
//! also a ValueError), which `create_exception!` cannot express.

use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyTuple, PyType};

use crate::config::ConfigError;
use crate::world::ActionError;

static SWARMPC_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static CONFIG_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static ACTION_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static SOLVER_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static NUMERICAL_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INTERNAL_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static BUSY_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static STATE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn make_type(py: Python<'_>, name: &str, doc: &str, bases: Vec<Bound<'_, PyAny>>) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "swarmpc")?;
    ns.set_item("__doc__", doc)?;
    let t = py.import("builtins")?.getattr("type")?.call1((name, PyTuple::new(py, bases)?, ns))?;
    Ok(t.cast_into::<PyType>()?.unbind())
}

fn get<'py>(py: Python<'py>, cell: &'static PyOnceLock<Py<PyType>>) -> Bound<'py, PyType> {
    // register() runs at import, before any error can be raised; fall back to Exception
    // rather than panic if it somehow did not.
    match cell.get(py) {
        Some(t) => t.bind(py).clone(),
        None => py.get_type::<PyException>(),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let builtins = py.import("builtins")?;
    let base = make_type(
        py,
        "SwarmpcError",
        "Base class of every error raised by swarmpc.",
        vec![builtins.getattr("Exception")?],
    )?;
    let b = base.bind(py).clone().into_any();
    let sub = |name: &str, doc: &str, std: &str| -> PyResult<Py<PyType>> {
        make_type(py, name, doc, vec![b.clone(), builtins.getattr(std)?])
    };
    let config =
        sub("ConfigError", "A config was rejected; `issues` lists every (field path, message).", "ValueError")?;
    let action = sub(
        "ActionError",
        "An action array had the wrong shape or non-finite values; the world is unchanged.",
        "ValueError",
    )?;
    let solver = sub("SolverError", "An optimisation solver failed in a way the caller must handle.", "RuntimeError")?;
    let numerical = sub(
        "NumericalError",
        "The world produced a non-finite state (named agent); it stopped there and needs reset().",
        "ArithmeticError",
    )?;
    let internal =
        sub("InternalError", "A broken invariant inside the core (a bug: please report it).", "RuntimeError")?;
    let busy = sub(
        "BusyError",
        "The object is in use by another thread: swarmpc objects are not thread-safe, use one per thread.",
        "RuntimeError",
    )?;
    let state = sub(
        "StateError",
        "The object must be reset first: a call on it was interrupted (KeyboardInterrupt) or failed inside the core partway.",
        "RuntimeError",
    )?;
    for (name, t) in [
        ("SwarmpcError", &base),
        ("ConfigError", &config),
        ("ActionError", &action),
        ("SolverError", &solver),
        ("NumericalError", &numerical),
        ("InternalError", &internal),
        ("BusyError", &busy),
        ("StateError", &state),
    ] {
        m.add(name, t.bind(py))?;
    }
    let _ = SWARMPC_ERROR.set(py, base);
    let _ = CONFIG_ERROR.set(py, config);
    let _ = ACTION_ERROR.set(py, action);
    let _ = SOLVER_ERROR.set(py, solver);
    let _ = NUMERICAL_ERROR.set(py, numerical);
    let _ = INTERNAL_ERROR.set(py, internal);
    let _ = BUSY_ERROR.set(py, busy);
    let _ = STATE_ERROR.set(py, state);
    Ok(())
}

fn raise(py: Python<'_>, cell: &'static PyOnceLock<Py<PyType>>, msg: String) -> PyErr {
    match get(py, cell).call1((msg.clone(),)) {
        Ok(v) => PyErr::from_value(v),
        Err(e) => e,
    }
}

pub fn config_error(py: Python<'_>, e: &ConfigError) -> PyErr {
    let inner = || -> PyResult<PyErr> {
        let exc = get(py, &CONFIG_ERROR).call1((e.to_string(),))?;
        let issues = PyList::empty(py);
        for i in e.issues() {
            issues.append((i.path, i.message))?;
        }
        exc.setattr("issues", issues)?;
        Ok(PyErr::from_value(exc))
    };
    inner().unwrap_or_else(|err| err)
}

pub fn action_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, &ACTION_ERROR, msg)
}

/// A refused step is an ActionError; a step stopped by a non-finite state a NumericalError.
pub fn step_error(py: Python<'_>, e: &ActionError) -> PyErr {
    step_error_in(py, e, "")
}

/// As [`step_error`], the message prefixed (e.g. with the env of a batch).
pub fn step_error_in(py: Python<'_>, e: &ActionError, prefix: &str) -> PyErr {
    let msg = format!("{prefix}{e}");
    match e {
        ActionError::NonFiniteState { .. } => raise(py, &NUMERICAL_ERROR, msg),
        _ => raise(py, &ACTION_ERROR, msg),
    }
}

pub fn internal_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, &INTERNAL_ERROR, msg)
}

pub fn solver_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, &SOLVER_ERROR, msg)
}

pub fn busy_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, &BUSY_ERROR, msg)
}

pub fn state_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, &STATE_ERROR, msg)
}

/// A ConfigError on one field (`path`) with one message.
pub fn field_error(py: Python<'_>, path: &str, message: String) -> PyErr {
    config_error(py, &ConfigError::Invalid(vec![crate::config::ConfigIssue { path: path.into(), message }]))
}
