"""Shared fixtures of the aifnav Python test suite."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

import aifnav

REPO = Path(__file__).resolve().parents[2]
WORLDS = REPO / "env" / "worlds"

#: Every registered id with the kwargs a test needs to make it.
MAKE_KWARGS: dict[str, dict[str, object]] = {
    env_id: ({"world": str(WORLDS / "circles.toml")} if env_id == "aifnav/World-v0" else {})
    for env_id in aifnav.ENV_IDS
}


@pytest.fixture(params=sorted(MAKE_KWARGS))
def env_id(request: pytest.FixtureRequest) -> str:
    """Each registered id in turn."""
    return str(request.param)


@pytest.fixture(scope="session")
def cli() -> Path:
    """The ``aifnav`` binary the README's test command builds (``cargo test
    --release --workspace`` builds it before the Python tests run)."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    binary = target / "release" / "aifnav"
    if not binary.exists():
        pytest.skip(f"{binary} is not built (run `cargo build --release --bin aifnav`)")
    return binary


@pytest.fixture
def worlds_dir() -> Path:
    """The directory of the built-in world files."""
    return WORLDS


@pytest.fixture(scope="session")
def bank(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A model bank of untrained (seeded) decoders for squares and circles
    with a classifier: the agent's loading path and step plumbing, not its
    accuracy."""
    path = tmp_path_factory.mktemp("bank")
    aifnav._core.write_untrained_bank(path, ["squares", "circles"], classifier=True, seed=1)
    return path


@pytest.fixture(scope="session")
def calibrated_bank(bank: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of ``bank`` with a calibration file per decoder, fitted on
    that decoder (its checkpoint metadata), with fit statistics: what the
    evidence filter needs."""
    out = tmp_path_factory.mktemp("calibrated") / "bank"
    shutil.copytree(bank, out)
    for world in ("squares", "circles"):
        meta = json.loads((out / f"decoder-{world}.json").read_text())
        calibration = {
            "noise": {"kind": "residual"},
            "inflation": 50.0,
            "samples": 20,
            "confidence": 0.95,
            "naive_coverage": None,
            "coverage": None,
            "fit_mse": {"mean": 0.02, "log_mean": -3.9, "log_sd": 0.2, "max": 0.04, "samples": 20},
        }
        (out / f"calibration-{world}.json").write_text(
            json.dumps({"decoder": meta, "frames": 20, "seed": 0, "calibration": calibration})
        )
    return out
