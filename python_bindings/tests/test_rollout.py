"""`aifnav.rollout`: the Rust env + agent loop from Python (on untrained
models: the loop's plumbing, determinism and errors, not the agent's
accuracy)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import aifnav


def test_a_localization_rollout_is_the_agent_stepping_on_the_frame(bank: Path) -> None:
    """Without a goal the agent does not act: every step observes the same
    frame, exactly as `Agent.step` on it with the true pose."""
    env = gym.make("aifnav/Circles-v0")
    obs, info = env.reset(seed=2)
    by_hand = aifnav.Agent.load(bank)
    by_hand.reset([0.0, 0.0])
    want = [by_hand.step(obs, truth=info["pose"][:2]) for _ in range(3)]
    agent = aifnav.Agent.load(bank)
    agent.reset([0.0, 0.0])
    got = aifnav.rollout(agent, env, 3)
    assert len(got) == 3
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g["pose"], info["pose"])
        assert g["reward"] is None and g["info"] is None
        for key in ("step", "belief_m", "free_energy", "mse", "pose_error_m", "context", "hypotheses"):
            assert g[key] == w[key], key


def test_a_navigation_rollout_drives_the_env_and_is_deterministic(bank: Path) -> None:
    runs = []
    for _ in range(2):
        env = gym.make("aifnav/SquaresNav-v0", action_mode="pose")
        obs, info = env.reset(seed=4)
        agent = aifnav.Agent.load(bank, action_mode="absolute")
        agent.reset(info["pose"][:2])
        steps = aifnav.rollout(agent, env, 4)
        assert 1 <= len(steps) <= 4
        # Each step's frame is taken where the previous step left the robot.
        np.testing.assert_array_equal(steps[0]["pose"], info["pose"])
        for before, after in zip(steps, steps[1:]):
            np.testing.assert_array_equal(after["pose"], before["info"]["pose"])
        for s in steps:
            assert s["action"] is not None and np.isfinite(s["reward"])
            assert isinstance(s["terminated"], bool) and isinstance(s["truncated"], bool)
        runs.append(steps)
    a, b = runs
    assert [s["belief_m"] for s in a] == [s["belief_m"] for s in b]
    np.testing.assert_array_equal([s["info"]["pose"] for s in a], [s["info"]["pose"] for s in b])


def test_rollout_rejects_bad_input(bank: Path) -> None:
    agent = aifnav.Agent.load(bank)
    env = gym.make("aifnav/Squares-v0")
    with pytest.raises(RuntimeError, match="call reset before step"):
        aifnav.rollout(agent, env, 1)
    env.reset(seed=0)
    agent.reset([0.0, 0.0])
    with pytest.raises(ValueError, match="must be >= 0"):
        aifnav.rollout(agent, env, -1)
    with pytest.raises(TypeError, match="steps must be an int"):
        aifnav.rollout(agent, env, 2.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="needs an aifnav env"):
        aifnav.rollout(agent, gym.make("CartPole-v1"), 1)
    # The agent and the env still work.
    assert len(aifnav.rollout(agent, env, 1)) == 1
