//! # aifnav-testkit
//!
//! Test helpers of aifnav, used only as a dev-dependency: small analytic
//! models ([`analytic`]) implementing `aifnav-nn`'s `GenerativeModel` and
//! `ContextModel` with exact, closed-form Jacobians, for tests and benchmarks
//! of the inference code without trained networks.

pub mod analytic;
