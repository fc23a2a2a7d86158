//! Binding of observation building: the layout of the observation vector.
use pyo3::prelude::*;

use super::config::PyConfig;
use super::errors::config_error;
use super::guard::{call, core_py};
use crate::task::{Task, TaskSettings};
use crate::world::World;

/// (name, offset, length, slot_size) of each block of the observation vector for a
/// config and task settings (see src/task/observation.rs for what each block holds).
#[pyfunction]
#[pyo3(signature = (config, settings_json = "{}"))]
fn observation_layout(
    py: Python<'_>,
    config: PyRef<'_, PyConfig>,
    settings_json: &str,
) -> PyResult<Vec<(String, usize, usize, usize)>> {
    call(py, "observation_layout", || {
        let s = TaskSettings::from_json_str(settings_json).map_err(|e| config_error(py, &e))?;
        let scenario = config.inner.clone();
        let world = core_py(py, "observation_layout", move || World::new(scenario))?;
        let task = Task::new(s, &world).map_err(|e| config_error(py, &e))?;
        Ok(task.observer.spec.layout(world.model()).into_iter().map(|(a, b, c, d)| (a.to_string(), b, c, d)).collect())
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(observation_layout, m)?)?;
    Ok(())
}
