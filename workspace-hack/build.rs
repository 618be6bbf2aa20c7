//! Empty: its only role is to make this crate's `[build-dependencies]` part
//! of every build (see Cargo.toml).
fn main() {}
