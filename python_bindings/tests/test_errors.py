"""Bad input raises a Python exception naming the problem, never a panic."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import aifnav
from aifnav import AifnavEnv, AifnavVectorEnv


@pytest.fixture
def env() -> AifnavEnv:
    e = AifnavEnv(world="squares", task="navigation")
    e.reset(seed=0)
    return e


@pytest.mark.parametrize(
    ("action", "exc", "match"),
    [
        (np.zeros(3, np.float32), ValueError, r"shape \(3,\), expected \(2,\)"),
        (np.zeros((1, 2), np.float32), ValueError, r"shape \(1, 2\)"),
        (np.array(0.5, np.float32), ValueError, r"shape \(\)"),
        (np.float32(0.5), TypeError, "float32"),
        (0.5, TypeError, "float"),
        ([0.1, 0.2, 0.3], ValueError, "3 components"),
        (np.array([np.nan, 0.0], np.float32), ValueError, "not finite"),
        (np.array([0.0, np.inf]), ValueError, "not finite"),
        ([1.5, 0.0], ValueError, r"outside \[-1, 1\]"),
        (np.array(["a", "b"]), TypeError, "dtype"),
        (np.array([True, False]), TypeError, "dtype"),
        (np.array([1 + 2j, 0j]), TypeError, "dtype"),
        (np.array([0.1, None], dtype=object), TypeError, "dtype"),
        ("ab", TypeError, "str"),
        (None, TypeError, "NoneType"),
        ([0.1, "x"], TypeError, "component 1"),
        ([True, 0.0], TypeError, "bool"),
    ],
)
def test_bad_actions(env: AifnavEnv, action: Any, exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        env.step(action)
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert info["step"] == 1


def test_other_real_dtypes_and_sequences_are_accepted(env: AifnavEnv) -> None:
    for action in (np.zeros(2, np.float64), np.zeros(2, np.int8), np.zeros(2, np.float16), (0, 0.0), [0.0, 0.0]):
        env.step(action)
    strided = np.zeros((2, 2), np.float32)[:, 0]
    env.step(strided)


def test_step_before_reset_and_after_the_end() -> None:
    env = AifnavEnv(world="squares", task="navigation", action_mode="pose")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0, options={"pose": [0.0, 0.0], "goal": [0.0, 0.5]})
    _, _, terminated, _, _ = env.step(np.array([0.0, 0.5 / 8], np.float32))
    assert terminated is True
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2, np.float32))
    env.reset()
    env.step(np.zeros(2, np.float32))


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"task": "flying"}, ValueError, "task"),
        ({"task": 3}, TypeError, "task"),
        ({"action_mode": "teleport"}, ValueError, "action_mode"),
        ({"quality": "ultra"}, ValueError, "quality"),
        ({"max_step": -1.0}, ValueError, "max_step"),
        ({"max_step": math.nan}, ValueError, "max_step"),
        ({"max_step": "far"}, TypeError, "max_step"),
        ({"success_radius": 0}, ValueError, "success_radius"),
        ({"max_turn": True}, TypeError, "max_turn"),
        ({"turn": "yes"}, TypeError, "turn"),
        ({"turn": True, "action_mode": "pose"}, ValueError, "turn"),
        ({"max_episode_steps": 0}, ValueError, "max_episode_steps"),
        ({"max_episode_steps": 2.5}, TypeError, "max_episode_steps"),
        ({"render_mode": "human"}, ValueError, "HumanRendering"),
        ({"render_mode": "ansi"}, ValueError, "render_mode"),
        ({"render_scale": 0}, ValueError, "render_scale"),
        ({"render_scale": 1000}, ValueError, "render_scale"),
        ({"world": None}, TypeError, "world is required"),
        ({"world": 42}, TypeError, "world"),
        ({"colour": "red"}, TypeError, "colour"),
    ],
)
def test_bad_constructor_arguments(kwargs: dict[str, Any], exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        AifnavEnv(**kwargs)


def test_world_v0_needs_a_world() -> None:
    with pytest.raises(TypeError, match="world is required"):
        gym.make("aifnav/World-v0")


def test_missing_world_file(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.toml"
    with pytest.raises(FileNotFoundError, match="nowhere.toml"):
        gym.make("aifnav/World-v0", world=missing)
    with pytest.raises(FileNotFoundError, match="built-in worlds are squares, circles, two_walls"):
        AifnavEnv(world="sqares")
    with pytest.raises(OSError):
        AifnavEnv(world=str(tmp_path))


def test_bad_world_files_name_the_field(tmp_path: Path, worlds_dir: Path) -> None:
    text = (worlds_dir / "squares.toml").read_text()
    cases = {
        "garbage.toml": ("this is = = not toml", "garbage.toml"),
        "unknown.toml": ("colour = 3\n" + text, "colour"),
        "negative.json": ('{"name": 3}', "negative.json"),
        "binary.toml": (None, "UTF-8"),
    }
    for name, (content, match) in cases.items():
        path = tmp_path / name
        if content is None:
            path.write_bytes(b"\xff\xfe\x00 not text")
        else:
            path.write_text(content)
        with pytest.raises(ValueError, match=match):
            AifnavEnv(world=path)
    ok = tmp_path / "copy.toml"
    ok.write_text(text)
    assert AifnavEnv(world=ok).reset(seed=0)[1]["world"] == "squares"


@pytest.mark.parametrize(
    ("options", "exc", "match"),
    [
        ({"start": [0, 0]}, ValueError, "unknown reset option.*'start'"),
        ({"pose": [0, 0], "seed": 3}, ValueError, "'seed'"),
        ({"pose": [50.0, 0.0]}, ValueError, "outside the robot area"),
        ({"pose": [0.0, np.nan]}, ValueError, "non-finite"),
        ({"pose": [0.0]}, ValueError, "2 .* or 3"),
        ({"pose": [0.0, 1.0, 2.0, 3.0]}, ValueError, "2 .* or 3"),
        ({"pose": "origin"}, TypeError, "pose"),
        ({"pose": [0.0, "y"]}, TypeError, "pose"),
        ({"goal": [90.0, 0.0]}, ValueError, "outside"),
        ([("pose", [0, 0])], TypeError, "options must be a dict"),
    ],
)
def test_bad_reset_options(env: AifnavEnv, options: Any, exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        env.reset(seed=1, options=options)
    env.reset(seed=1)


def test_goal_option_needs_navigation() -> None:
    with pytest.raises(ValueError, match="navigation"):
        AifnavEnv().reset(options={"goal": [0.0, 0.0]})


def test_bad_vector_inputs() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        AifnavVectorEnv(num_envs=0)
    with pytest.raises(TypeError, match="num_envs"):
        AifnavVectorEnv(num_envs=2.0)  # type: ignore[arg-type]
    venv = AifnavVectorEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 2), np.float32))
    _, infos = venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 2\), expected \(2, 2\)"):
        venv.step(np.zeros((3, 2), np.float32))
    with pytest.raises(ValueError, match="env 1"):
        venv.step(np.array([[0.5, 0.5], [np.nan, 0.0]], np.float32))
    with pytest.raises(ValueError, match="1 rows"):
        venv.step([[0.0, 0.0]])
    with pytest.raises(TypeError, match="dtype"):
        venv.step(np.zeros((2, 2), bool))
    with pytest.raises(ValueError, match="options"):
        venv.reset(options={"pose": [0, 0]})
    # nothing moved
    _, _, _, _, after = venv.step([[0.0, 0.0], [0.0, 0.0]])
    assert np.array_equal(after["pose"], infos["pose"])
    assert list(after["step"]) == [1, 1]


def test_random_garbage_never_panics() -> None:
    """Fuzz the entry points with junk: only ordinary exceptions come out
    (a Rust panic would surface as pyo3's PanicException, a BaseException
    that `except Exception` does not catch)."""
    rng = np.random.default_rng(0)
    junk: list[Any] = [
        None, "", "x", b"\x00", 1e308, -1e308, 2**70, -(2**70), [], [[]], {}, object(),
        np.empty((0,)), np.full(2, 1e30), np.full(2, -1e-300), np.array([2**63], np.uint64),
        [float("nan")] * 2, [1e400, 0], np.zeros((2, 2, 2)), rng.normal(size=2) * 1e6,
    ]
    env = AifnavEnv(task="navigation")
    venv = AifnavVectorEnv(num_envs=2, task="navigation")
    env.reset(seed=0)
    venv.reset(seed=0)
    calls = [
        env.step,
        venv.step,
        env.render_at,
        lambda x: env.reset(options={"pose": x}),
        lambda x: env.reset(options={"goal": x}),
        lambda x: AifnavEnv(world=x),
        lambda x: AifnavEnv(max_step=x),
        lambda x: AifnavEnv(max_episode_steps=x),
        lambda x: AifnavVectorEnv(num_envs=x),
        lambda x: aifnav._core.CoreEnv(max_episode_steps=x),
        lambda x: aifnav._core.CoreEnv().reset(x),
    ]
    raised = 0
    for call in calls:
        for x in junk:
            try:
                call(x)
            except (ValueError, TypeError, OverflowError, RuntimeError, OSError):
                raised += 1
    assert raised > len(calls) * len(junk) // 2
    env.reset(seed=0)
    env.step([0.0, 0.0])


def test_huge_vector_batches_are_refused(tmp_path: Path, worlds_dir: Path) -> None:
    text = (worlds_dir / "squares.toml").read_text().replace("output_px = [80, 80]", "output_px = [1024, 1024]")
    big = tmp_path / "big.toml"
    big.write_text(text)
    with pytest.raises(ValueError, match="bytes per batch"):
        AifnavVectorEnv(num_envs=4096, world=big)
    with pytest.raises(ValueError, match="num_envs"):
        AifnavVectorEnv(num_envs=aifnav._core.MAX_NUM_ENVS + 1)
