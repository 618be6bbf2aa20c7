#!/usr/bin/env bash
# The main job on a fresh machine: builds aifnav and runs the thesis
# reproduction on the built-in worlds (quick profile: 8.7 min measured on an
# idle 2-core machine, ~2.3 of them the global-mode section; plus the build).
# Models, CSVs, figures and report.md go to runs/quick (or $1); further
# arguments go to `aifnav reproduce` (e.g. --profile thesis).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=system_deps.sh
source scripts/system_deps.sh
out="${1:-runs/quick}"
shift || true
cargo run --release --bin aifnav -- reproduce --profile quick --out "$out" "$@"
