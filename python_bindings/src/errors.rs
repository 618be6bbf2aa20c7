//! Mapping of the Rust errors onto Python exceptions, and the panic guard of
//! every Rust state the bindings share with Python.
//!
//! # Panics
//! The bindings are written never to panic, but a bug could. pyo3 turns a
//! panic that reaches it into `pyo3_runtime.PanicException`, a
//! `BaseException` that `except Exception` does not catch, and a panic
//! while a mutex is held would poison it. Instead, every call into a Rust
//! env or agent runs through [`Guarded`]: a panic there becomes
//! [`InternalError`] (a `RuntimeError`, so ordinary handlers and RL loops
//! catch it), and the object is marked broken: every further call raises
//! `InternalError` until a successful `reset` rebuilds its state, after
//! which it works again. Panics anywhere else (argument conversion) still
//! reach pyo3 as `PanicException`.

use std::any::Any;
use std::convert::Infallible;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, PoisonError};

use aifnav_env::{EnvError, WorldError};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    aifnav._core,
    InternalError,
    PyRuntimeError,
    "A bug in aifnav's Rust code (a panic) surfaced as an exception instead of \
     aborting: the env or agent that raised it needs a successful `reset` \
     before its next use (see `aifnav._core._debug_panic`, the test hook)."
);

/// Converts an [`EnvError`] into the Python exception a user expects:
///
/// | Rust | Python |
/// | --- | --- |
/// | `World(Io)` with a missing file | `FileNotFoundError` |
/// | `World(Io)` otherwise | `OSError` |
/// | `World(Parse / Invalid / NotUtf8 / UnknownBuiltin)` | `ValueError` |
/// | `Pose`, `Action`, `Config` | `ValueError` |
/// | `State` (step before reset / after the end), `NoFreePose` | `RuntimeError` |
/// | a panic ([`Guarded`]) | [`InternalError`] (a `RuntimeError`) |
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

/// The text of a panic payload.
fn panic_message(payload: &(dyn Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_string())
}

fn internal_error(what: &str, message: &str) -> PyErr {
    InternalError::new_err(format!(
        "internal error in {what} (a Rust panic: {message}); this is a bug in aifnav. \
         The {what} needs a successful reset() before its next use"
    ))
}

/// Runs `f`, turning a panic into [`InternalError`] (for calls that touch no
/// shared state).
pub fn catch_panic<R>(what: &str, f: impl FnOnce() -> PyResult<R>) -> PyResult<R> {
    catch_unwind(AssertUnwindSafe(f))
        .unwrap_or_else(|p| Err(internal_error(what, &panic_message(p.as_ref()))))
}

/// Why a [`Guarded`] call did not run to its end.
enum Fault {
    /// An earlier panic left the state broken.
    Broken,
    /// `f` panicked with this message.
    Panicked(String),
}

/// A Rust value shared with Python threads: behind a mutex that is only
/// locked while the GIL is released (so concurrent Python threads serialise
/// instead of deadlocking), with a panic guard (see the module docs).
pub struct Guarded<T> {
    state: Mutex<T>,
    broken: AtomicBool,
    /// What the state is, for messages (`"environment"`, `"agent"`).
    what: &'static str,
}

impl<T: Send> Guarded<T> {
    /// Guards `state`; `what` names it in error messages.
    pub fn new(state: T, what: &'static str) -> Self {
        Self {
            state: Mutex::new(state),
            broken: AtomicBool::new(false),
            what,
        }
    }

    /// Runs `f` on the locked state (the GIL already released).
    fn locked<R, E>(
        &self,
        recover: bool,
        f: impl FnOnce(&mut T) -> Result<R, E>,
    ) -> Result<Result<R, E>, Fault> {
        // The panic is caught inside the lock, so the mutex is never
        // poisoned by `f`; `into_inner` covers anything else.
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if !recover && self.broken.load(Ordering::SeqCst) {
            return Err(Fault::Broken);
        }
        match catch_unwind(AssertUnwindSafe(|| f(&mut state))) {
            Ok(r) => {
                if recover && r.is_ok() {
                    self.broken.store(false, Ordering::SeqCst);
                }
                Ok(r)
            }
            Err(p) => {
                self.broken.store(true, Ordering::SeqCst);
                Err(Fault::Panicked(panic_message(p.as_ref())))
            }
        }
    }

    fn fault_err(&self, fault: Fault) -> PyErr {
        match fault {
            Fault::Broken => InternalError::new_err(format!(
                "the {} is unusable after an internal error (a Rust panic): call reset()",
                self.what
            )),
            Fault::Panicked(m) => internal_error(self.what, &m),
        }
    }

    fn call<R: Send, E: Send>(
        &self,
        py: Python<'_>,
        recover: bool,
        f: impl FnOnce(&mut T) -> Result<R, E> + Send,
    ) -> PyResult<Result<R, E>> {
        py.detach(|| self.locked(recover, f))
            .map_err(|fault| self.fault_err(fault))
    }

    /// [`Guarded::run`] on this state and `other`'s together, both locked
    /// (this one first: a caller pairing two states always locks them in
    /// one order). A panic in `f` breaks both.
    pub fn run_with<U: Send, R: Send, E: Send>(
        &self,
        other: &Guarded<U>,
        py: Python<'_>,
        f: impl FnOnce(&mut T, &mut U) -> Result<R, E> + Send,
    ) -> PyResult<Result<R, E>> {
        let r = py.detach(|| {
            self.locked(false, |t| {
                Ok::<_, Infallible>(other.locked(false, |u| f(t, u)))
            })
        });
        match r {
            Err(fault) => Err(self.fault_err(fault)),
            Ok(Err(never)) => match never {},
            Ok(Ok(Err(fault))) => {
                if matches!(fault, Fault::Panicked(_)) {
                    self.broken.store(true, Ordering::SeqCst);
                }
                Err(other.fault_err(fault))
            }
            Ok(Ok(Ok(r))) => Ok(r),
        }
    }

    /// Runs `f` on the state with the GIL released; `InternalError` if `f`
    /// panics (the state is then broken) or the state is broken.
    pub fn run<R: Send, E: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut T) -> Result<R, E> + Send,
    ) -> PyResult<Result<R, E>> {
        self.call(py, false, f)
    }

    /// [`Guarded::run`] for the call that rebuilds the state (`reset`): it
    /// also runs on a broken state, and an `Ok` from `f` repairs it.
    pub fn recover<R: Send, E: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut T) -> Result<R, E> + Send,
    ) -> PyResult<Result<R, E>> {
        self.call(py, true, f)
    }
}

/// The test hook `aifnav._core._debug_panic(message, guarded=True)`: panics
/// on purpose with `message`. `guarded=True` goes through the same guard as
/// every env and agent call (raises [`InternalError`]); `guarded=False`
/// panics straight into pyo3 (raises `pyo3_runtime.PanicException`, a
/// `BaseException`). Not part of the API: it exists to prove that a Rust
/// panic inside a Python call becomes a Python exception.
#[pyfunction]
#[pyo3(signature = (message = "deliberate panic (test hook)", guarded = true))]
pub fn _debug_panic(message: &str, guarded: bool) -> PyResult<()> {
    if guarded {
        catch_panic("test hook", || panic!("{message}"))
    } else {
        panic!("{message}")
    }
}
