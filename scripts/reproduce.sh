#!/usr/bin/env bash
# The main job on a fresh machine: builds aifnav and runs the thesis
# reproduction on the built-in worlds. Until `aifnav reproduce` lands this
# renders every built-in world (frames + contact sheet) into runs/frames.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/frames}"
cargo run --release --example render_worlds -- "$out"
