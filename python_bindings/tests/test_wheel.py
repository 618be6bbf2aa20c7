"""The binary wheel: ``scripts/build_wheel.sh`` builds one abi3 wheel with
the metadata a package index needs, and it installs and runs in a brand-new
venv whose PATH has no cargo or rustc (so nothing can be compiled)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# Runs in the new venv, from a directory outside the repository.
SMOKE = """
import pathlib, sys
import gymnasium as gym
import aifnav
assert pathlib.Path(aifnav.__file__).resolve().is_relative_to(pathlib.Path(sys.prefix).resolve()), aifnav.__file__
env = gym.make("aifnav/SquaresNav-v0", action_mode="absolute")
obs, info = env.reset(seed=0)
aifnav._core.write_untrained_bank("bank", ["squares"], classifier=False)
agent = aifnav.Agent.load("bank/bank.json", mode="global", hypotheses=4)
agent.reset([0.0, 0.0])
record = agent.step(obs)
obs, reward, terminated, truncated, info = env.step(record["env_action"])
print("ok", len(record["hypotheses"]), info["step"])
"""


def _without_toolchain(path: str) -> str:
    """PATH minus every directory holding cargo or rustc."""
    keep = [d for d in path.split(os.pathsep) if d and not any(Path(d, t).exists() for t in ("cargo", "rustc"))]
    return os.pathsep.join(keep)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([str(REPO / "scripts" / "build_wheel.sh"), str(out)], check=True, cwd=REPO)
    wheels = sorted(out.glob("aifnav-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.mark.slow
def test_the_wheel_is_abi3_with_index_metadata(wheel: Path) -> None:
    # one wheel for every CPython >= 3.10
    assert "-cp310-abi3-" in wheel.name, wheel.name
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert "aifnav/py.typed" in names and "aifnav/_core.pyi" in names
    assert any(n.startswith("aifnav/_core.abi3.") for n in names), names
    for line in (
        "Requires-Python: >=3.10",
        "Classifier: Typing :: Typed",
        "Classifier: License :: OSI Approved :: MIT License",
        "Project-URL: Documentation, ",
        "License: MIT OR Apache-2.0",
        "Requires-Dist: gymnasium",
    ):
        assert line in meta, line
    assert "Summary: Context-aware active inference" in meta


@pytest.mark.slow
def test_the_wheel_installs_and_runs_without_a_rust_toolchain(wheel: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    path = os.pathsep.join([str(venv / "bin"), _without_toolchain(os.environ.get("PATH", ""))])
    assert shutil.which("cargo", path=path) is None and shutil.which("rustc", path=path) is None
    env = {"PATH": path, "HOME": os.environ.get("HOME", str(tmp_path)), "LANG": "C.UTF-8"}
    py = str(venv / "bin" / "python")
    # --only-binary: pip may not fall back to building anything from source
    subprocess.run(
        [py, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--only-binary", ":all:", str(wheel)],
        check=True,
        env=env,
        cwd=tmp_path,
    )
    run = subprocess.run([py, "-c", SMOKE], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["ok", "4", "1"]
