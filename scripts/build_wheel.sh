#!/usr/bin/env bash
# Builds the Python package as a binary wheel: one abi3 wheel (CPython >=
# 3.10, pyo3's abi3-py310) for this platform, into dist/ (or $1). It installs
# with pip where no Rust toolchain is: `pip install dist/aifnav-*.whl`.
# Shares the build of the dependency tree with ./scripts/test.sh and
# ./scripts/reproduce.sh (same profile, same features).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=python_env.sh
source scripts/python_env.sh
out="${1:-dist}"
maturin build --release -m python_bindings/Cargo.toml --out "$out"
