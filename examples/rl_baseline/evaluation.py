"""Runs a policy on the fixed (start, goal) pairs and measures it.

Every policy gets the same protocol: ``gymnasium.make(ENV_ID, **env_kwargs)``
reset with ``options={"pose": start, "goal": goal}``, then at most
:data:`aifnav.MAX_EPISODE_STEPS` steps; the episode ends early when the
robot is within the env's success radius (0.25 m, ``terminated``).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

import aifnav

from .pairs import ENV_ID, Pair

__all__ = ["Episode", "Evaluation", "Policy", "evaluate", "NEAR_M"]

#: The second success threshold: final distance within this (metres).
NEAR_M = 1.0


class Policy(Protocol):
    """What :func:`evaluate` drives: up to ``batch`` episodes in lockstep."""

    #: How many episodes the policy steps at once.
    batch: int

    def begin(self, slot: int, pair: Pair, info: dict[str, Any]) -> None:
        """A new episode starts in ``slot`` (``0 <= slot < batch``)."""

    def act(self, slots: list[int], obs: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> np.ndarray:
        """The actions (``(len(slots), 2)`` in ``[-1, 1]``) of the running
        episodes in ``slots``, given their stacked observations and infos."""
        ...


@dataclass
class Episode:
    """One evaluated episode."""

    pair: Pair
    #: Distance to the goal at the start and after every step (metres).
    distances: list[float]
    #: Ended within the success radius (``terminated``).
    success: bool

    @property
    def steps(self) -> int:
        """Steps taken."""
        return len(self.distances) - 1

    @property
    def final_distance(self) -> float:
        """Distance to the goal when the episode ended (metres)."""
        return self.distances[-1]


@dataclass
class Evaluation:
    """All episodes of one policy and what they cost."""

    name: str
    episodes: list[Episode] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def env_steps(self) -> int:
        """Env steps of all episodes."""
        return sum(e.steps for e in self.episodes)

    def success_rate(self) -> float:
        """Share of episodes that ended within the success radius."""
        return sum(e.success for e in self.episodes) / len(self.episodes)

    def near_rate(self) -> float:
        """Share of episodes that ended within :data:`NEAR_M`."""
        return sum(e.final_distance <= NEAR_M for e in self.episodes) / len(self.episodes)

    def final_distances(self) -> list[float]:
        """Final distance of every episode (metres)."""
        return [e.final_distance for e in self.episodes]

    def steps_to_success(self) -> list[int]:
        """Steps of the successful episodes."""
        return [e.steps for e in self.episodes if e.success]

    def summary(self) -> dict[str, Any]:
        """The measures as plain values (for CSV/JSON)."""
        d = self.final_distances()
        s = self.steps_to_success()
        return {
            "policy": self.name,
            "episodes": len(self.episodes),
            "success_025": self.success_rate(),
            "success_1m": self.near_rate(),
            "final_mean_m": statistics.fmean(d),
            "final_sd_m": statistics.pstdev(d),
            "final_median_m": statistics.median(d),
            "steps_to_success_median": statistics.median(s) if s else None,
            "steps_to_success_mean": statistics.fmean(s) if s else None,
            "eval_seconds": self.seconds,
            "eval_env_steps": self.env_steps,
        }


def evaluate(name: str, policy: Policy, pairs: list[Pair], env_kwargs: dict[str, Any]) -> Evaluation:
    """Runs ``policy`` on every pair (``policy.batch`` at a time)."""
    t0 = time.perf_counter()
    envs = [gym.make(ENV_ID, **env_kwargs) for _ in range(min(policy.batch, len(pairs)))]
    result = Evaluation(name)
    for lo in range(0, len(pairs), len(envs)):
        chunk = pairs[lo : lo + len(envs)]
        obs: list[dict[str, np.ndarray]] = []
        infos: list[dict[str, Any]] = []
        episodes = []
        for slot, pair in enumerate(chunk):
            o, info = envs[slot].reset(options={"pose": list(pair.start), "goal": list(pair.goal)})
            obs.append(o)
            infos.append(info)
            episodes.append(Episode(pair, [float(info["distance"])], False))
            policy.begin(slot, pair, info)
        running = list(range(len(chunk)))
        for _ in range(aifnav.MAX_EPISODE_STEPS):
            if not running:
                break
            stacked = {k: np.stack([obs[s][k] for s in running]) for k in obs[0]}
            actions = np.asarray(policy.act(running, stacked, [infos[s] for s in running]), np.float32)
            still = []
            for slot, action in zip(running, actions):
                o, _, terminated, truncated, info = envs[slot].step(action)
                obs[slot], infos[slot] = o, info
                episodes[slot].distances.append(float(info["distance"]))
                if terminated:
                    episodes[slot].success = True
                if not (terminated or truncated):
                    still.append(slot)
            running = still
        result.episodes.extend(episodes)
    for env in envs:
        env.close()
    result.seconds = time.perf_counter() - t0
    return result
