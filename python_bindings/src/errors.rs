//! Mapping of the env crate's errors onto Python exceptions.

use aifnav_env::{EnvError, WorldError};
use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};

/// Converts an [`EnvError`] into the Python exception a user expects:
///
/// | Rust | Python |
/// | --- | --- |
/// | `World(Io)` with a missing file | `FileNotFoundError` |
/// | `World(Io)` otherwise | `OSError` |
/// | `World(Parse / Invalid / NotUtf8 / UnknownBuiltin)` | `ValueError` |
/// | `Pose`, `Action`, `Config` | `ValueError` |
/// | `State` (step before reset / after the end), `NoFreePose` | `RuntimeError` |
pub fn env_err(e: EnvError) -> PyErr {
    match e {
        EnvError::World(w) => world_err(w),
        EnvError::Pose(_) | EnvError::Action(_) | EnvError::Config(_) => {
            PyValueError::new_err(e.to_string())
        }
        EnvError::State(_) | EnvError::NoFreePose { .. } => PyRuntimeError::new_err(e.to_string()),
    }
}

/// Converts a [`WorldError`] (see [`env_err`]).
pub fn world_err(e: WorldError) -> PyErr {
    match &e {
        WorldError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(format!(
                "{e} (it is not a built-in world either: built-in worlds are {})",
                aifnav_env::world::BUILTIN_WORLDS.join(", ")
            ))
        }
        WorldError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A `RuntimeError` for a poisoned mutex (only after a Rust panic, which the
/// bindings are written never to cause).
pub fn poisoned() -> PyErr {
    PyRuntimeError::new_err(
        "the environment is unusable after an internal error (a Rust panic); create a new one",
    )
}
