//! # aifnav-workspace-hack
//!
//! No code: a dependency of the `aifnav` CLI and of the Python bindings that
//! asks for the union of the features the workspace's builds need from the
//! shared dependencies, so that `cargo test --workspace`, `cargo run --bin
//! aifnav` and `maturin develop` resolve one feature set and share one build
//! of the dependency tree (see its Cargo.toml).
