"""Seeding: the same seed gives the same episode, through every entry point."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import data_equivalence

import aifnav


def rollout(env: gym.Env[Any, Any], seed: int | None, steps: int, action_seed: int = 0) -> list[Any]:
    """Reset with `seed` and `steps` seeded random actions; resets on episode end."""
    env.action_space.seed(action_seed)
    out: list[Any] = [env.reset(seed=seed)]
    for _ in range(steps):
        t = env.step(env.action_space.sample())
        out.append(t)
        if t[2] or t[3]:
            out.append(env.reset())
    return out


def test_same_seed_same_episode_across_reset_and_step() -> None:
    a = rollout(gym.make("aifnav/SquaresNav-v0", success_radius=3.0), 7, 30)
    b = rollout(gym.make("aifnav/SquaresNav-v0", success_radius=3.0), 7, 30)
    assert data_equivalence(a, b, exact=True)
    c = rollout(gym.make("aifnav/SquaresNav-v0", success_radius=3.0), 8, 30)
    assert not np.array_equal(a[0][1]["pose"], c[0][1]["pose"])


def test_reset_without_seed_continues_deterministically() -> None:
    env = gym.make("aifnav/Circles-v0")
    env.reset(seed=11)
    first = [env.reset()[1]["pose"] for _ in range(3)]
    env.reset(seed=11)
    again = [env.reset()[1]["pose"] for _ in range(3)]
    assert data_equivalence(first, again, exact=True)
    assert not np.array_equal(first[0], first[1])


def test_first_unseeded_reset_is_driven_by_np_random() -> None:
    poses = []
    for _ in range(2):
        env = aifnav.AifnavEnv(world="squares")
        env.np_random = np.random.default_rng(123)
        poses.append(env.reset()[1]["pose"])
    assert np.array_equal(poses[0], poses[1])


def test_python_seed_is_the_rust_seed() -> None:
    """reset(seed=s) equals the raw Rust env reset with seed s."""
    env = aifnav.AifnavEnv(world="two_walls")
    core = aifnav._core.CoreEnv(world="two_walls")
    obs_a, info_a = env.reset(seed=42)
    obs_b, info_b = core.reset(42)
    assert data_equivalence((obs_a, info_a), (obs_b, info_b), exact=True)


def test_fixed_start_and_goal_poses() -> None:
    env = gym.make("aifnav/SquaresNav-v0", action_mode="absolute")
    _, info = env.reset(seed=0, options={"pose": [1.0, 2.0], "goal": [3.0, -4.0, 0.5]})
    np.testing.assert_allclose(info["pose"], [1.0, 2.0, np.pi / 2])
    np.testing.assert_allclose(info["goal"], [3.0, -4.0, 0.5])
    assert info["distance"] == np.hypot(2.0, 6.0)
    # pose mode: [-1, 1]^2 onto the area [-8, 8]^2; the goal is reached -> terminated
    obs, reward, terminated, truncated, info = env.step(np.array([3.0 / 8, -4.0 / 8], np.float32))
    np.testing.assert_allclose(info["pose"][:2], [3.0, -4.0], atol=1e-6)
    assert terminated is True and truncated is False and info["is_success"] is True
    assert reward == np.hypot(2.0, 6.0) - info["distance"]


def test_delta_actions_scale_by_max_step() -> None:
    env = gym.make("aifnav/Squares-v0", max_step=0.2)
    env.reset(seed=0, options={"pose": [0.0, 0.0]})
    _, _, _, _, info = env.step(np.array([1.0, -0.5], np.float32))
    np.testing.assert_allclose(info["pose"][:2], [0.2, -0.1], atol=1e-7)


def test_time_limit_and_own_limit_agree() -> None:
    via_make = gym.make("aifnav/Squares-v0", max_episode_steps=5)
    direct = aifnav.AifnavEnv(world="squares", max_episode_steps=5)
    for env in (via_make, direct):
        env.reset(seed=0)
        flags = [env.step(np.zeros(2, np.float32))[3] for _ in range(5)]
        assert flags == [False] * 4 + [True]


SOAK = Path(__file__).resolve().parents[1] / "soak.py"


def soak_digest(threads: int, *args: str) -> str:
    """Runs ``soak.py ... --digest`` in a fresh process with ``threads`` rayon threads."""
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run(
        [sys.executable, str(SOAK), *args, "--digest"], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stdout + out.stderr
    lines = [line for line in out.stdout.splitlines() if line.startswith("digest: ")]
    assert len(lines) == 1, out.stdout
    return lines[0].removeprefix("digest: ")


def assert_same_across_processes_and_threads(*args: str) -> None:
    two = soak_digest(2, *args)
    assert soak_digest(2, *args) == two, "two processes differ"
    assert soak_digest(1, *args) == two, "RAYON_NUM_THREADS=1 vs 2 differ"
    assert soak_digest(2, *args, "--seed", "1") != two, "another seed gives the same digest"


def test_env_is_bit_identical_across_processes_and_threads() -> None:
    assert_same_across_processes_and_threads("env", "--steps", "250")


def test_vector_env_is_bit_identical_across_processes_and_threads() -> None:
    assert_same_across_processes_and_threads("env", "--vector", "4", "--steps", "400")


def test_agent_beliefs_are_bit_identical_across_processes_and_threads(tmp_path: Path) -> None:
    aifnav._core.write_untrained_bank(tmp_path, ["squares", "circles"], seed=3)
    assert_same_across_processes_and_threads("agent", "--models", str(tmp_path), "--steps", "20")


def test_global_mode_beliefs_are_bit_identical_across_processes_and_threads(tmp_path: Path) -> None:
    # the global mode: K hypotheses batched through the decoder, LM steps, the Laplace covariance
    aifnav._core.write_untrained_bank(tmp_path, ["squares", "circles"], seed=3)
    assert_same_across_processes_and_threads(
        "agent", "--models", str(tmp_path), "--mode", "global", "--hypotheses", "8", "--steps", "20"
    )
