# Sourced by the project's scripts: creates (once) the project's Python venv
# in .venv with what the bindings and their tests need, activates it, and
# gives cargo and maturin the same pyo3 build settings (otherwise pyo3,
# numpy and the bindings rebuild on every switch between them).
# Optional extras: AIFNAV_PY_EXTRAS="rl" also installs stable-baselines3, torch, RLlib and safetensors.

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=system_deps.sh
source "$root/scripts/system_deps.sh"
venv="$root/.venv"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  # Debian/Ubuntu ship `venv` without ensurepip until python3-venv (or
  # python3.X-venv) is installed: install it rather than fail on a fresh machine.
  if ! "$py" -c "import ensurepip" >/dev/null 2>&1; then
    ver="$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
    apt_install "python${ver}-venv" || apt_install python3-venv
  fi
  "$py" -m venv "$venv"
fi
# shellcheck disable=SC1091
source "$venv/bin/activate"
stamp="$venv/.aifnav-deps-$(sha256sum "$root/scripts/python-requirements.txt" | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  python -m pip install --quiet --upgrade pip
  python -m pip install --quiet -r "$root/scripts/python-requirements.txt"
  touch "$stamp"
fi
case " ${AIFNAV_PY_EXTRAS:-} " in
  *" rl "*)
    if [ ! -f "$venv/.aifnav-extras-rl-3" ]; then
      # The [rl] extra of python_bindings/pyproject.toml (examples/rl_baseline,
      # examples/rllib_ppo.py): stable-baselines3 pulls in torch (from PyPI,
      # ~3 GB with its CUDA libs); tqdm + rich for SB3's progress bar,
      # matplotlib for the plot; RLlib; safetensors for the pose CNN's frames.
      python -m pip install --quiet "stable-baselines3>=2.3" "torch>=2.3" "tqdm>=4.66" "rich>=13" "matplotlib>=3.8" \
        "ray[rllib]>=2.40,<3" "safetensors>=0.4"
      touch "$venv/.aifnav-extras-rl-3"
    fi
    ;;
esac
export PYO3_PYTHON="$venv/bin/python"
# maturin builds the extension with PYO3_BUILD_EXTENSION_MODULE=1 and, for
# an abi3 wheel, a pyo3 config file of the stable ABI (CPython 3.10+); set
# both for every build, so that `cargo clippy/doc/test --workspace` see the
# same pyo3 build as `maturin develop/build` (maturin keeps a config file it
# is given). The bindings' crate has no Rust tests (`test = false`): an
# extension module does not link libpython.
export PYO3_BUILD_EXTENSION_MODULE=1
export PYO3_CONFIG_FILE="$root/python_bindings/pyo3-abi3.cfg"
