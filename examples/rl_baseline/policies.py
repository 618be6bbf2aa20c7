"""The compared policies behind one interface (:class:`evaluation.Policy`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

import aifnav

from .pairs import Pair

__all__ = ["AgentPolicy", "RandomPolicy", "SB3Policy"]


class RandomPolicy:
    """Uniform random actions in ``[-1, 1]^2`` (seeded)."""

    def __init__(self, seed: int, batch: int = 50) -> None:
        """A generator seeded with ``seed``; ``batch`` episodes in lockstep."""
        self.batch = batch
        self._rng = np.random.default_rng(seed)

    def begin(self, slot: int, pair: Pair, info: dict[str, Any]) -> None:
        """Nothing to reset."""

    def act(self, slots: list[int], obs: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> np.ndarray:
        """One uniform action per running episode."""
        return self._rng.uniform(-1.0, 1.0, (len(slots), 2)).astype(np.float32)


class SB3Policy:
    """A stable-baselines3 model's deterministic actions (batched)."""

    def __init__(self, model: Any, batch: int = 50) -> None:
        """``model``: anything with SB3's ``predict``."""
        self.batch = batch
        self.model = model

    def begin(self, slot: int, pair: Pair, info: dict[str, Any]) -> None:
        """Nothing to reset (the MultiInputPolicy has no memory)."""

    def act(self, slots: list[int], obs: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> np.ndarray:
        """``model.predict(obs, deterministic=True)``."""
        actions, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(actions, np.float32)


class AgentPolicy:
    """The free-energy agent (:class:`aifnav.Agent`) on a model bank, one
    episode at a time.

    The env must be in ``action_mode="absolute"``: the agent's absolute action is
    its ``env_action``. A step without an action (the global mode's first
    perception-only steps) holds the robot where it is. ``reset`` gets the
    true start, as in the thesis (the thesis mode starts its belief there;
    the global mode starts from its cover of the area and uses it only as the
    initial action)."""

    batch = 1

    def __init__(self, models: Path, **config: Any) -> None:
        """Loads the bank with ``config`` (``aifnav.Agent.load`` keywords)."""
        self.agent = aifnav.Agent.load(models, action_mode="absolute", **config)
        x0, x1, y0, y1 = self.agent.area
        self._lo = np.array([x0, y0])
        self._span = np.array([x1 - x0, y1 - y0])

    def begin(self, slot: int, pair: Pair, info: dict[str, Any]) -> None:
        """Starts the run at the true start."""
        self.agent.reset(list(pair.start))

    def act(self, slots: list[int], obs: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> np.ndarray:
        """One agent step on the (single) running episode."""
        record = self.agent.step({"image": obs["image"][0], "goal": obs["goal"][0]})
        action = record["env_action"]
        if action is None:
            here = np.asarray(infos[0]["pose"][:2], np.float64)
            action = np.clip(2.0 * (here - self._lo) / self._span - 1.0, -1.0, 1.0)
        return np.asarray(action, np.float32).reshape(1, 2)
