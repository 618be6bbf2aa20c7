//! # aifnav-python
//!
//! The compiled half (`aifnav._core`) of the `aifnav` Python package: thin
//! pyo3 classes over the Rust env ([`CoreEnv`]), the rayon vector env
//! ([`CoreVectorEnv`]), the free-energy agent ([`PyAgent`], `aifnav.Agent`),
//! decoder training one world at a time ([`training`]) and a benchmark helper. The Gymnasium classes
//! (`aifnav.AifnavEnv`, `aifnav.AifnavVectorEnv`) are pure Python on top of
//! these (`python_bindings/aifnav/`).
//!
//! Conventions of every binding:
//! - every bad input is a Python exception (`ValueError`, `TypeError`,
//!   `FileNotFoundError`, `RuntimeError`) naming the problem, never a panic;
//!   a panic (a bug) inside an env or agent call is `InternalError`, a
//!   `RuntimeError`, and a `reset` repairs the object ([`errors`]);
//! - every returned array is freshly allocated (Gymnasium's checker rejects
//!   shared buffers);
//! - the GIL is released (`Python::detach`) while the Rust side steps or
//!   renders, and the Rust state sits behind a mutex that is only ever
//!   locked while detached ([`errors::Guarded`]), so concurrent calls from
//!   several Python threads serialise instead of deadlocking.

use pyo3::prelude::*;

pub mod action;
pub mod agent;
pub mod bench;
pub mod config;
pub mod env;
pub mod errors;
pub mod info;
pub mod pose_agent;
pub mod rollout;
pub mod training;
pub mod vector;

pub use agent::PyAgent;
pub use env::CoreEnv;
pub use vector::CoreVectorEnv;

/// The compiled module `aifnav._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // A kernel copy asked for (AIFNAV_KERNELS) that this CPU cannot run.
    aifnav_nn::ops::kernel_isa::requested()
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    m.add_class::<CoreEnv>()?;
    m.add_class::<PyAgent>()?;
    m.add_function(wrap_pyfunction!(agent::write_untrained_bank, m)?)?;
    m.add_function(wrap_pyfunction!(rollout::rollout, m)?)?;
    m.add_function(wrap_pyfunction!(training::train_decoder, m)?)?;
    m.add_function(wrap_pyfunction!(training::train_classifier, m)?)?;
    m.add_function(wrap_pyfunction!(training::assemble_bank, m)?)?;
    m.add_class::<CoreVectorEnv>()?;
    m.add_function(wrap_pyfunction!(bench::bench_rust_steps, m)?)?;
    m.add_function(wrap_pyfunction!(config::builtin_worlds, m)?)?;
    m.add("InternalError", m.py().get_type::<errors::InternalError>())?;
    m.add_function(wrap_pyfunction!(errors::_debug_panic, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_NUM_ENVS", vector::MAX_NUM_ENVS)?;
    m.add("MAX_RENDER_SCALE", env::MAX_RENDER_SCALE)?;
    Ok(())
}
