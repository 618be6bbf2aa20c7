"""The free-energy agent from Python (on untrained models: the loading path,
the step record and the error handling, not the agent's accuracy)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import aifnav


def test_agent_runs_on_a_navigation_env(bank: Path) -> None:
    agent = aifnav.Agent.load(bank, action_mode="absolute")
    assert agent.worlds == ["squares", "circles"] and agent.has_classifier
    assert agent.frame_shape == (80, 80, 3) and agent.area == (-8.0, 8.0, -8.0, 8.0)
    env = gym.make("aifnav/SquaresNav-v0", action_mode="absolute")
    obs, info = env.reset(seed=0)
    agent.reset(info["pose"][:2])
    np.testing.assert_allclose(agent.belief, info["pose"][:2])
    for step in range(1, 4):
        record = agent.step(obs)
        assert record["step"] == step
        assert set(record) >= {"belief", "belief_m", "free_energy", "action", "context", "hypotheses", "health"}
        assert np.isfinite(record["free_energy"]["total"])
        assert record["context"]["active"] in (0, 1) and len(record["context"]["probabilities"]) == 2
        a = record["env_action"]
        assert a.shape == (2,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        normalised = record["action"]["absolute"]["normalised"]
        np.testing.assert_allclose(a, 2 * np.asarray(normalised) - 1, atol=1e-6)
        obs, _, _, _, info = env.step(a)
    np.testing.assert_allclose(agent.belief, record["belief_m"])


def test_perception_only_steps_return_no_action(bank: Path) -> None:
    agent = aifnav.Agent.load(bank)
    env = gym.make("aifnav/Circles-v0")
    obs, info = env.reset(seed=2)
    agent.reset([[0.0, 0.0], [2.0, -3.0]])
    record = agent.step(obs, truth=info["pose"][:2])
    assert record["action"] is None and record["env_action"] is None
    assert len(record["hypotheses"]) == 2
    assert record["pose_error_m"] >= 0


def test_agent_steps_are_deterministic(bank: Path) -> None:
    env = gym.make("aifnav/SquaresNav-v0")
    obs, info = env.reset(seed=5)
    records = []
    for _ in range(2):
        agent = aifnav.Agent.load(bank)
        agent.reset(info["pose"][:2])
        records.append(json.dumps([agent.step(obs)["belief"] for _ in range(2)]))
    assert records[0] == records[1]


def test_global_mode_takes_the_jacobian_setting(bank: Path) -> None:
    # `auto` runs the Jacobian on AMX tiles where the CPU has them, `f32` on
    # the f32 kernels: the same first LM step up to the bf16 tangents' ~1%
    # (here 1.4 mm at most over the 8 beliefs, steps of metres).
    env = gym.make("aifnav/Squares-v0")
    obs, _ = env.reset(seed=4)
    steps = {}
    for jacobian in ("auto", "f32"):
        agent = aifnav.Agent.load(bank, mode="global", **{"global": {"hypotheses": 8, "jacobian": jacobian}})
        agent.reset([0.0, 0.0])  # global mode: the K beliefs start from the seeded cover
        record = agent.step(obs)
        assert len(record["hypotheses"]) == 8
        steps[jacobian] = np.asarray([h["belief_m"] for h in record["hypotheses"]])
    assert np.all(np.isfinite(steps["auto"]))
    np.testing.assert_allclose(steps["auto"], steps["f32"], atol=0.01)
    # An explicit list of hypotheses is kept as given.
    agent = aifnav.Agent.load(bank, mode="global", **{"global": {"hypotheses": 8}})
    agent.reset([[1.0, 2.0], [-3.0, 0.5]])
    assert len(agent.step(obs)["hypotheses"]) == 2


def test_missing_and_corrupt_model_files(bank: Path, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        aifnav.Agent.load(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="bank.json"):
        aifnav.Agent.load(tmp_path)
    broken = tmp_path / "broken"
    aifnav._core.write_untrained_bank(broken, ["squares"], classifier=False)
    (broken / "decoder-squares.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="decoder-squares"):
        aifnav.Agent.load(broken)
    (broken / "bank.json").write_text("{not json")
    with pytest.raises(ValueError, match="bank.json"):
        aifnav.Agent.load(broken)


@pytest.mark.parametrize(
    ("config", "exc", "match"),
    [
        ({"sigma_0": 1.0}, ValueError, "sigma_0"),
        ({"sigma_o": "big"}, TypeError, '^sigma_o: got str "big", expected a real number$'),
        ({"sigma_o": -1.0}, ValueError, "sigma_o"),
        ({"action_mode": "teleport"}, ValueError, "teleport"),
        ({"sigma_o": object()}, TypeError, "plain values"),
        ({"memory": 0}, ValueError, "memory"),
        ({"memory": 10**12}, ValueError, "memory"),
        ({"memory": -1}, ValueError, "^memory: got int -1, expected a non-negative int$"),
        ({"initial_context": 5}, ValueError, "initial_context"),
        ({"action_bounds": [2, -2]}, ValueError, "action_bounds"),
        ({"max_delta": -1.0}, ValueError, "max_delta"),
        ({"beta": float("nan")}, ValueError, "finite"),
    ],
)
def test_bad_agent_parameters(bank: Path, config: dict[str, object], exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        aifnav.Agent.load(bank, **config)


def test_bad_agent_inputs(bank: Path) -> None:
    agent = aifnav.Agent.load(bank)
    frame = np.zeros((80, 80, 3), np.uint8)
    with pytest.raises(ValueError, match="shape"):
        agent.step(np.zeros((64, 64, 3), np.uint8))
    with pytest.raises(TypeError, match="dtype"):
        agent.step(np.zeros((80, 80, 3), np.float32))
    with pytest.raises(TypeError, match="uint8"):
        agent.step([[0, 0, 0]])
    with pytest.raises(ValueError, match="image"):
        agent.step({"goal": frame})
    with pytest.raises(ValueError, match="goal.*shape"):
        agent.step(frame, goal=np.zeros((80, 80, 4), np.uint8))
    with pytest.raises(ValueError, match="non-finite"):
        agent.reset([np.nan, 0.0])
    with pytest.raises(ValueError, match=r"\[x, y\]"):
        agent.reset([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="at least one"):
        agent.reset([])
    with pytest.raises(ValueError, match="non-finite"):
        agent.step(frame, truth=[np.inf, 0.0])
    agent.reset([0.0, 0.0])
    assert agent.step(frame)["step"] == 1


def test_garbage_inputs_never_panic(bank: Path) -> None:
    """Only ordinary exceptions (a Rust panic would be pyo3's PanicException,
    a BaseException that `except Exception` does not catch)."""
    agent = aifnav.Agent.load(bank)
    agent.reset([0.0, 0.0])
    junk: list[object] = [
        None, 3, "x", [], [[]], {}, np.zeros((80, 80, 3), np.uint16), np.zeros((0, 0, 3), np.uint8),
        np.zeros((80, 80), np.uint8), [np.nan, np.nan], [1e308, -1e308], np.full((80, 80, 3), 255, np.uint8)[::2],
    ]
    calls = [agent.step, lambda x: agent.step(np.zeros((80, 80, 3), np.uint8), goal=x), agent.reset,
             lambda x: agent.reset([0.0, 0.0], action=x), lambda x: aifnav.Agent.load(bank, sigma_o=x)]
    for call in calls:
        for x in junk:
            try:
                call(x)
            except (ValueError, TypeError, OverflowError, RuntimeError, OSError):
                pass
    agent.reset([1.0, 1.0])
    assert agent.step(np.zeros((80, 80, 3), np.uint8))["step"] == 1
