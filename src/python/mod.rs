//! The Python binding layer (`swarmpc._core`): converts arguments, calls the core with
//! the GIL released, converts results. No simulation logic lives here. Every entry point
//! goes through `guard.rs` (panics, Ctrl-C, concurrent use, integer ranges).

mod batch;
mod cbf;
pub(crate) mod config;
mod convert;
mod errors;
mod guard;
mod mpc;
mod observation;
mod rollout;
pub(crate) mod world;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    guard::install_panic_hook();
    errors::register(m)?;
    m.add_function(wrap_pyfunction!(guard::debug_panic_next, m)?)?;
    m.add_class::<config::PyConfig>()?;
    m.add_class::<world::PyWorld>()?;
    m.add_function(wrap_pyfunction!(config::random_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(world::kind_names, m)?)?;
    mpc::register(m)?;
    cbf::register(m)?;
    rollout::register(m)?;
    batch::register(m)?;
    observation::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
