"""The RL upper bound: PPO given the true pose and the goal's pose instead of
images (privileged information no camera robot has), on the same pairs."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .pairs import Pair

__all__ = ["PrivilegedPose", "PrivilegedPosePolicy", "pose_observation"]


def pose_observation(info: dict[str, Any], area: tuple[float, float, float, float]) -> np.ndarray:
    """``(x, y, goal x, goal y)`` from the env's info, each scaled to
    ``[-1, 1]`` over the area: the absolute action's own coordinates."""
    x0, x1, y0, y1 = area
    lo, span = np.array([x0, y0, x0, y0]), np.array([x1 - x0, y1 - y0, x1 - x0, y1 - y0])
    raw = np.array([info["pose"][0], info["pose"][1], info["goal"][0], info["goal"][1]])
    return (2.0 * (raw - lo) / span - 1.0).astype(np.float32)


class PrivilegedPose(gym.Wrapper[np.ndarray, np.ndarray, Any, np.ndarray]):
    """A navigation env whose observation is :func:`pose_observation`."""

    def __init__(self, env: gym.Env[Any, np.ndarray]) -> None:
        """Wraps an aifnav navigation env."""
        super().__init__(env)
        self.area: tuple[float, float, float, float] = env.unwrapped._core.area  # type: ignore[attr-defined]
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """The env's reset, observed as poses."""
        _, info = self.env.reset(**kwargs)
        return pose_observation(info, self.area), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The env's step, observed as poses."""
        _, reward, terminated, truncated, info = self.env.step(action)
        return pose_observation(info, self.area), float(reward), terminated, truncated, info


class PrivilegedPosePolicy:
    """An SB3 model trained on :class:`PrivilegedPose`, fed the poses from
    the evaluation's infos (deterministic actions, batched)."""

    def __init__(self, model: Any, area: tuple[float, float, float, float], batch: int = 50) -> None:
        """``model``: anything with SB3's ``predict``; ``area`` of the env."""
        self.batch, self.model, self.area = batch, model, area

    def begin(self, slot: int, pair: Pair, info: dict[str, Any]) -> None:
        """Nothing to reset."""

    def act(self, slots: list[int], obs: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> np.ndarray:
        """``model.predict`` on the stacked pose observations."""
        poses = np.stack([pose_observation(i, self.area) for i in infos])
        actions, _ = self.model.predict(poses, deterministic=True)
        return np.asarray(actions, np.float32)
