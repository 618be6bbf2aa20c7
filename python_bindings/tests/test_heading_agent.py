"""The agent on a bank of the rooms (poses with a heading): the dimension
comes from the bank, the step dict and the rollout carry the heading, and
mismatched poses, banks and worlds are clear errors."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import aifnav


@pytest.fixture(scope="module")
def room_bank(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Untrained (seeded) 3-DoF decoders of both rooms with a classifier:
    the plumbing, not the accuracy."""
    path = tmp_path_factory.mktemp("room_bank")
    aifnav._core.write_untrained_bank(path, ["busy_room", "sparse_room"], classifier=True, seed=10)
    return path


def test_a_room_bank_gives_a_heading_agent(room_bank: Path) -> None:
    agent = aifnav.Agent.load(room_bank, mode="global", hypotheses=4)
    assert agent.pose_dim == 3 and agent.worlds == ["busy_room", "sparse_room"]
    agent.reset([0.5, -0.5, 1.0])
    assert len(agent.belief) == 3
    env = gym.make("aifnav/BusyRoom-v0")
    obs, info = env.reset(seed=0)
    record = agent.step(obs, truth=info["pose"])
    assert len(record["belief_m"]) == 3 and -math.pi <= record["belief_m"][2] < math.pi
    assert len(record["hypotheses"]) == 4 and all(len(h["belief_m"]) == 3 for h in record["hypotheses"])
    assert np.asarray(record["covariance_m"]).shape == (3, 3)


def test_the_rollout_drives_with_the_heading(room_bank: Path) -> None:
    agent = aifnav.Agent.load(room_bank, mode="global", hypotheses=4, action_mode="drive", settle_steps=0)
    env = gym.make("aifnav/BusyRoomNav-v0")
    env.reset(seed=1)
    agent.reset([0.0, 0.0, 0.0])
    steps = aifnav.rollout(agent, env, 3)
    assert len(steps) == 3
    for s in steps:
        assert set(s["action"]) == {"drive"}
        assert set(s["action"]["drive"]) == {"forward_m", "turn_rad"}
        assert s["env_action"] is None  # drive actions go to the env in metres
        assert len(s["pose"]) == 3 and "heading_error" in s["info"]


def test_absolute_heading_actions_map_onto_the_env(room_bank: Path) -> None:
    agent = aifnav.Agent.load(room_bank, mode="global", hypotheses=4, action_mode="absolute", settle_steps=0)
    env = gym.make("aifnav/SparseRoomNav-v0", action_mode="absolute")
    obs, _ = env.reset(seed=2)
    agent.reset([0.0, 0.0, 0.0])
    record = agent.step(obs)
    a = record["env_action"]
    assert a.shape == (3,) and np.all(np.abs(a) <= 1.0)
    target = record["action"]["absolute"]["target_m"]
    _, _, _, _, info = env.step(a)
    # The env's pose is the agent's target (unless a contact stopped it).
    if not info["blocked"]:
        assert info["pose"] == pytest.approx(target, abs=1e-5)


def test_dimension_mismatches_are_clear_errors(room_bank: Path, bank: Path) -> None:
    heading = aifnav.Agent.load(room_bank, mode="global", hypotheses=4)
    with pytest.raises(ValueError, match=r"\[x, y, heading\].*got 2 numbers"):
        heading.reset([0.0, 0.0], action=[0.0, 0.0])
    with pytest.raises(ValueError, match="got 4 numbers"):
        heading.reset([0.0, 0.0, 0.0, 0.0])
    # A heading agent in a thesis world (fixed heading), and the reverse.
    env = gym.make("aifnav/Squares-v0")
    env.reset(seed=0)
    heading.reset([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="pose dimension mismatch"):
        aifnav.rollout(heading, env, 1)
    planar = aifnav.Agent.load(bank, mode="global", hypotheses=4)
    assert planar.pose_dim == 2
    room = gym.make("aifnav/BusyRoom-v0")
    room.reset(seed=0)
    planar.reset([0.0, 0.0])
    with pytest.raises(ValueError, match="pose dimension mismatch"):
        aifnav.rollout(planar, room, 1)
    with pytest.raises(ValueError, match=r"\[x, y\].*got 3 numbers"):
        planar.reset([[0.0, 0.0, 0.0]])
