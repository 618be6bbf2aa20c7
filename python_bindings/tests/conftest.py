"""Shared fixtures of the aifnav Python test suite."""

from __future__ import annotations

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
