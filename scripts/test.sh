#!/usr/bin/env bash
# Runs every test of aifnav, on a fresh machine too: formatting, lints and
# the API docs' links, the Rust tests (unit, integration, doc) of the whole
# workspace, then the Python extension build and its pytest suite.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=python_env.sh
source scripts/python_env.sh

# rustfmt and clippy are rustup components a minimal toolchain lacks.
cargo fmt --version >/dev/null 2>&1 || rustup component add rustfmt
cargo clippy --version >/dev/null 2>&1 || rustup component add clippy

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --release --workspace --all-targets -- -D warnings
echo "== cargo doc (broken or private links are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --release --no-deps --workspace --quiet
echo "== cargo test"
cargo test --release --workspace
echo "== python extension"
# A version-specific extension left by an older (non-abi3) build would be
# imported before the abi3 one maturin writes.
rm -f python_bindings/aifnav/_core.cpython-*.so
maturin develop --release --quiet -m python_bindings/Cargo.toml
echo "== pytest"
python -m pytest -q python_bindings/tests
