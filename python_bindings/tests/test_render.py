"""rgb_array rendering, recording an episode, and human rendering."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest

import aifnav


def test_rgb_array_is_the_upscaled_camera_frame() -> None:
    env = gym.make("aifnav/Squares-v0", render_mode="rgb_array", render_scale=3)
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (240, 240, 3) and frame.dtype == np.uint8
    assert np.array_equal(frame[::3, ::3], obs)
    assert env.render() is not frame


def test_navigation_render_shows_the_goal_to_the_right() -> None:
    env = gym.make("aifnav/SquaresNav-v0", render_mode="rgb_array", render_scale=1)
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (80, 160, 3)
    assert np.array_equal(frame[:, :80], obs["image"])
    assert np.array_equal(frame[:, 80:], obs["goal"])


def test_render_without_mode_warns_and_returns_none() -> None:
    env = aifnav.AifnavEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_render_at_shows_the_view_from_another_pose() -> None:
    env = aifnav.AifnavEnv()
    obs, info = env.reset(seed=0)
    assert np.array_equal(env.render_at(info["pose"]), obs)
    assert env.render_at([0.0, 0.0]).shape == (80, 80, 3)


def test_an_episode_records_to_a_video_file(tmp_path: Path) -> None:
    env = gym.make("aifnav/CirclesNav-v0", render_mode="rgb_array", max_episode_steps=12)
    env.reset(seed=4)
    frames = [env.render()]
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        frames.append(env.render())
        done = terminated or truncated
    path = tmp_path / "episode.gif"
    imageio.mimsave(path, frames, duration=1000 / env.metadata["render_fps"])
    back = imageio.mimread(path)
    assert len(back) == len(frames) <= 13
    assert back[0].shape[:2] == frames[0].shape[:2] == (320, 640)


def test_human_mode_is_native_and_checked_up_front(monkeypatch: pytest.MonkeyPatch) -> None:
    # the env renders `human` itself (gymnasium's HumanRendering is not
    # applied), so the missing display is reported when the env is made
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert "human" in aifnav.AifnavEnv.metadata["render_modes"]
    with pytest.raises(RuntimeError, match="no display"):
        gym.make("aifnav/Squares-v0", render_mode="human")
