"""Gymnasium's (and stable-baselines3's) environment checkers."""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

from conftest import MAKE_KWARGS


# The render check of `check_env` also makes the env in every declared
# render mode, `human` included, which needs a display: skipped here as
# Gymnasium advises for CI (its classic-control envs declare `human` too),
# and the `rgb_array` mode is checked by the passive render checker.


def test_gymnasium_check_env_passes_without_warnings(env_id: str) -> None:
    env = gym.make(env_id, **MAKE_KWARGS[env_id])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_check_env_with_rgb_array_render_mode(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", **MAKE_KWARGS[env_id])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        env.unwrapped.reset(seed=0)
        env_render_passive_checker(env.unwrapped)
    env.close()


def test_wrapped_env_passes_the_passive_checker_without_warnings(env_id: str) -> None:
    env = gym.make(env_id, **MAKE_KWARGS[env_id])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=3)
        for _ in range(3):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            assert type(reward) is float
            assert terminated is False or terminated is True
            assert truncated is False or truncated is True
    env.close()


# The default spaces, the thesis' absolute action (the RL baseline's setting,
# examples/rl_baseline) and the 3-component turning action.
SB3_VARIANTS: list[dict[str, object]] = [{}, {"action_mode": "absolute"}, {"turn": True}]


@pytest.mark.parametrize("variant", SB3_VARIANTS, ids=["default", "pose", "turn"])
def test_stable_baselines3_check_env(env_id: str, variant: dict[str, object]) -> None:
    """SB3's checker, with its warnings as errors, on every registered id."""
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    if "turn" in variant and gym.spec(env_id).kwargs.get("action_mode") == "drive":
        # `turn` gives delta or absolute actions their heading component; the
        # rooms' ids drive by default (a drive action always turns), so their
        # turning variant is the delta action with `turn`.
        variant = {"action_mode": "delta", **variant}
    env = gym.make(env_id, **MAKE_KWARGS[env_id], **variant)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        sb3_checker.check_env(env.unwrapped, warn=True)
    env.close()


def test_the_checked_ids_are_every_registered_aifnav_id() -> None:
    """The `env_id` fixture behind the checks covers Gymnasium's whole
    registry of aifnav ids (a newly registered id is checked too)."""
    registered = {i for i in gym.registry if i.startswith("aifnav/")}
    assert registered == set(MAKE_KWARGS)
