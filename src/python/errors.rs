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
    for (name, t) in [
        ("SwarmpcError", &base),
        ("ConfigError", &config),
        ("ActionError", &action),
        ("SolverError", &solver),
        ("NumericalError", &numerical),
        ("InternalError", &internal),
    ] {
        m.add(name, t.bind(py))?;
    }
    let _ = SWARMPC_ERROR.set(py, base);
    let _ = CONFIG_ERROR.set(py, config);
    let _ = ACTION_ERROR.set(py, action);
    let _ = SOLVER_ERROR.set(py, solver);
    let _ = NUMERICAL_ERROR.set(py, numerical);
    let _ = INTERNAL_ERROR.set(py, internal);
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
    match e {
        ActionError::NonFiniteState { .. } => raise(py, &NUMERICAL_ERROR, e.to_string()),
        _ => raise(py, &ACTION_ERROR, e.to_string()),
    }
}

pub fn internal_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, &INTERNAL_ERROR, msg)
}

pub fn solver_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, &SOLVER_ERROR, msg)
}

/// Run core code so that a panic becomes an InternalError instead of crossing into Python.
pub fn guard<T>(py: Python<'_>, f: impl FnOnce() -> T) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "unknown panic".into());
        internal_error(py, format!("internal error in the swarmpc core: {msg}"))
    })
}
