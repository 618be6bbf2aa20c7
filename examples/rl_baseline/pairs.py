"""The fixed, seeded (start, goal) pairs every policy is evaluated on."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym

import aifnav  # noqa: F401  (registers the ids)

__all__ = ["ENV_ID", "ENV_KWARGS", "Pair", "make_pairs", "read_pairs", "write_pairs"]

#: The navigation env of the comparison.
ENV_ID = "aifnav/SquaresNav-v0"
#: Every env of the comparison uses the thesis' absolute (pose) action.
ENV_KWARGS: dict[str, object] = {"action_mode": "absolute"}
_FORMAT = "aifnav-rl-pairs-1"


@dataclass(frozen=True)
class Pair:
    """One evaluation episode: the start and goal positions (metres) and the
    env seed that drew them."""

    seed: int
    start: tuple[float, float]
    goal: tuple[float, float]


def make_pairs(count: int, seed: int) -> list[Pair]:
    """``count`` pairs as the env draws them: pair ``k`` is the start and goal
    of ``reset(seed=seed + k)`` (start uniform over the free area, goal
    uniform at least the success radius away), so they are reproducible from
    the seed alone."""
    env = gym.make(ENV_ID)
    pairs = []
    for k in range(count):
        _, info = env.reset(seed=seed + k)
        pairs.append(
            Pair(
                seed=seed + k,
                start=(float(info["pose"][0]), float(info["pose"][1])),
                goal=(float(info["goal"][0]), float(info["goal"][1])),
            )
        )
    env.close()
    return pairs


def write_pairs(path: Path, pairs: list[Pair]) -> None:
    """Writes the pairs as JSON (``env_id``, ``pairs``: ``seed``, ``start``,
    ``goal``)."""
    doc = {"format": _FORMAT, "env_id": ENV_ID, "pairs": [asdict(p) for p in pairs]}
    path.write_text(json.dumps(doc, indent=1) + "\n")


def read_pairs(path: Path) -> list[Pair]:
    """Reads a file of :func:`write_pairs`; raises ``ValueError`` on another
    format or env."""
    doc = json.loads(path.read_text())
    if doc.get("format") != _FORMAT or doc.get("env_id") != ENV_ID:
        raise ValueError(f"{path}: not an {_FORMAT} file for {ENV_ID}")
    return [Pair(seed=int(p["seed"]), start=tuple(p["start"]), goal=tuple(p["goal"])) for p in doc["pairs"]]
