"""What a new user types first: the agent's keyword arguments, the model
path forms ``Agent.load`` takes, one name for the absolute action, ``help``
on the env, the ``human`` render mode and the side-by-side layout."""

from __future__ import annotations

import pydoc
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import aifnav


@pytest.fixture(scope="module")
def bank(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bank")
    aifnav._core.write_untrained_bank(path, ["squares"], classifier=False, seed=2)
    return path


def _hypotheses(agent: aifnav.Agent) -> int:
    agent.reset([0.0, 0.0])
    env = aifnav.AifnavEnv()
    obs, _ = env.reset(seed=0)
    return len(agent.step(obs)["hypotheses"])


def test_global_mode_settings_are_plain_keyword_arguments(bank: Path) -> None:
    by_keyword = aifnav.Agent.load(bank, mode="global", hypotheses=6, jacobian="f32")
    in_dict = aifnav.Agent.load(bank, mode="global", **{"global": {"hypotheses": 6, "jacobian": "f32"}})
    assert _hypotheses(by_keyword) == _hypotheses(in_dict) == 6


def test_agent_parameter_errors_are_in_python_terms(bank: Path) -> None:
    with pytest.raises(TypeError, match=r"^hypotheses: got str \"many\", expected a non-negative int$"):
        aifnav.Agent.load(bank, mode="global", hypotheses="many")
    with pytest.raises(ValueError, match=r"^hypotheses: got int -1, expected a non-negative int$"):
        aifnav.Agent.load(bank, hypotheses=-1)
    with pytest.raises(ValueError, match=r"unknown agent parameter \"hypothesis\"; the parameters are .*hypotheses"):
        aifnav.Agent.load(bank, hypothesis=16)
    with pytest.raises(ValueError, match="hypotheses is given both as a keyword and in global"):
        aifnav.Agent.load(bank, hypotheses=4, **{"global": {"hypotheses": 8}})
    with pytest.raises(ValueError) as e:
        aifnav.Agent.load(bank, mode="fast")
    assert "line 1" not in str(e.value) and "mode: unknown value 'fast'" in str(e.value)


def test_load_takes_the_directory_or_its_bank_json(bank: Path) -> None:
    assert aifnav.Agent.load(bank / "bank.json").worlds == aifnav.Agent.load(bank).worlds == ["squares"]
    with pytest.raises(ValueError, match="is a file: Agent.load takes a model bank directory"):
        aifnav.Agent.load(bank / "decoder-squares.json")
    with pytest.raises(FileNotFoundError, match=r"runs/quick/models"):
        aifnav.Agent.load(bank / "missing")


def test_absolute_is_the_one_name_of_the_thesis_action(bank: Path) -> None:
    env = aifnav.AifnavEnv(task="navigation", action_mode="absolute")
    old = aifnav.AifnavEnv(task="navigation", action_mode="pose")  # the former name, an alias
    assert env.config["action_mode"] == old.config["action_mode"] == "absolute"
    agent = aifnav.Agent.load(bank, action_mode="pose")
    obs, info = env.reset(seed=0, options={"pose": [0.0, -4.0]})
    agent.reset(info["pose"][:2])
    record = agent.step(obs)
    assert "absolute" in record["action"]
    moved, *_ = env.step(record["env_action"])
    assert moved["image"].shape == (80, 80, 3)


def test_help_on_the_unwrapped_env_shows_the_env_description() -> None:
    env = gym.make("aifnav/SquaresNav-v0")
    text = pydoc.render_doc(env.unwrapped, renderer=pydoc.plaintext)
    assert "## Observation Space" in text and "camera-only robot" in text and "## Pickling" in text


def test_human_mode_without_a_display_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="no display .* render_mode='rgb_array'"):
        gym.make("aifnav/Squares-v0", render_mode="human")


def test_human_mode_without_pygame_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setitem(__import__("sys").modules, "pygame", None)  # import pygame fails
    with pytest.raises(gym.error.DependencyNotInstalled, match="pip install pygame"):
        aifnav.AifnavEnv(render_mode="human")


def test_side_by_side_layout_is_the_dict_observation_in_one_image() -> None:
    d = aifnav.AifnavEnv(world="circles", task="navigation")
    s = aifnav.AifnavEnv(world="circles", task="navigation", observation_layout="side_by_side")
    od, _ = d.reset(seed=3)
    os_, _ = s.reset(seed=3)
    assert s.observation_space.shape == (80, 160, 3) and os_ in s.observation_space
    assert np.array_equal(os_, np.concatenate([od["image"], od["goal"]], axis=1))
    v = aifnav.AifnavVectorEnv(num_envs=2, world="circles", task="navigation", observation_layout="side_by_side")
    ov, _ = v.reset(seed=3)
    assert ov.shape == (2, 80, 160, 3) and np.array_equal(ov[0], os_)
