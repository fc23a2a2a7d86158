//! Conversions between core values and Python objects.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;

/// A JSON value as plain Python objects (dict, list, float, int, bool, None).
pub fn json_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else if let Some(u) = n.as_u64() {
                u.into_pyobject(py)?.into_any()
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any()
            }
        }
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A row-major buffer as an (rows, cols) float64 array.
pub fn array2<'py>(py: Python<'py>, data: Vec<f64>, rows: usize, cols: usize) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data).reshape([rows, cols])?.into_any())
}

pub fn array1<'py>(py: Python<'py>, data: Vec<f64>) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, data).into_any()
}

pub fn bool_array<'py>(py: Python<'py>, data: Vec<bool>) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, data).into_any()
}

pub fn points<'py>(py: Python<'py>, pts: &[[f64; 3]]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = pts.iter().flatten().copied().collect();
    array2(py, flat, pts.len(), 3)
}

/// `ActionError` unless `actions` holds real numbers: the dtype numpy gives it is float
/// or (un)signed integer. Bool, complex, string, bytes, object and datetime64 values are
/// refused, as the Python wrappers refuse them (`swarmpc._inputs`), instead of being
/// cast to float64.
pub(crate) fn require_real_numbers(py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
    let refused =
        |detail: String| super::errors::action_error(py, format!("actions must be real numbers, got {detail}"));
    let arr = py.import("numpy")?.getattr("asarray")?.call1((actions,)).map_err(|e| refused(e.to_string()))?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if matches!(kind.as_str(), "f" | "i" | "u") {
        Ok(())
    } else {
        Err(refused(format!("values of dtype {}", dtype.str()?)))
    }
}
