//! `swarmcover._swarmcover`: the native half of the `swarmcover` Python package.
//!
//! One module per job: [`errors`] maps the library's typed errors onto Python exceptions,
//! [`arrays`] converts numpy input and builds read-only numpy output without copying where
//! the layout allows, [`engine`] holds `Engine`, `Density` and `CellResult`, [`simulation`]
//! the closed loop (`Simulation`, `run`), [`batch`] the batched coverage environments that
//! `swarmcover.envs` wraps, and [`policies`] the batched reference controllers.
//!
//! Every call that does real work releases the GIL (`Python::detach`), so other Python
//! threads run beside it.

mod arrays;
mod batch;
mod engine;
mod env;
mod errors;
mod policies;
mod render;
mod run;
mod simulation;
mod sweep;

use pyo3::prelude::*;

/// The native module; `swarmcover/__init__.py` re-exports its names.
#[pymodule]
fn _swarmcover(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add(
        "NoAdapterError",
        m.py().get_type::<errors::NoAdapterError>(),
    )?;
    m.add("GpuError", m.py().get_type::<errors::GpuError>())?;
    m.add_class::<engine::PyEngine>()?;
    m.add_class::<engine::PyDensity>()?;
    m.add_class::<engine::PyCellResult>()?;
    m.add_class::<simulation::PySimulation>()?;
    m.add_class::<batch::PyCoverageBatch>()?;
    m.add_class::<policies::PyBgfBatch>()?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add_function(wrap_pyfunction!(engine::presets, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_definition, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_ids, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_prepare, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_collect, m)?)?;
    Ok(())
}
