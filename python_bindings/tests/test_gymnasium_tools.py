"""Gymnasium's own tools on every registered id: the observation and
recording wrappers, ``rgb_array`` at a chosen scale, ``gymnasium.make_vec``'s
three vectorization modes giving equal batches, and pickling (how
multiprocessing vector envs ship an env to a worker process)."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import aifnav
from conftest import MAKE_KWARGS

W = gym.wrappers


def _steps(env: gym.Env[Any, Any], n: int, seed: int = 0) -> list[Any]:
    """Observations of a reset and `n` seeded random steps."""
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(obs)
        if terminated or truncated:
            obs, _ = env.reset()
    return out


def _box_env(env_id: str, **kw: Any) -> gym.Env[Any, Any]:
    """The id's env with a Box observation: the navigation ids' side-by-side
    layout (camera | goal), which the image wrappers take."""
    if aifnav.ENV_IDS[env_id]["task"] == "navigation":
        kw["observation_layout"] = "side_by_side"
    return gym.make(env_id, **MAKE_KWARGS[env_id], **kw)


def test_record_episode_statistics(env_id: str) -> None:
    env = W.RecordEpisodeStatistics(gym.make(env_id, max_episode_steps=5, **MAKE_KWARGS[env_id]))
    env.reset(seed=0)
    info: dict[str, Any] = {}
    done = False
    total = 0.0
    while not done:
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        total += float(reward)
        done = terminated or truncated
    assert info["episode"]["l"] <= 5 and info["episode"]["r"] == pytest.approx(total)


def test_frame_stack_observation(env_id: str) -> None:
    env = W.FrameStackObservation(gym.make(env_id, **MAKE_KWARGS[env_id]), stack_size=3)
    obs = _steps(env, 2)
    assert obs[-1] in env.observation_space
    inner = gym.make(env_id, **MAKE_KWARGS[env_id])
    plain = _steps(inner, 2)
    # the newest frame of the stack is the unwrapped env's observation
    assert data_equivalence(
        obs[-1]["image"][-1] if isinstance(obs[-1], dict) else obs[-1][-1],
        plain[-1]["image"] if isinstance(plain[-1], dict) else plain[-1],
    )


def test_grayscale_resize_and_normalize(env_id: str) -> None:
    env = _box_env(env_id)
    h, w, _ = env.observation_space.shape
    gray = W.GrayscaleObservation(env, keep_dim=True)
    assert gray.observation_space.shape == (h, w, 1)
    small = W.ResizeObservation(gray, (h // 2, w // 2))
    assert small.observation_space.shape == (h // 2, w // 2, 1)
    norm = W.NormalizeObservation(W.DtypeObservation(small, np.float32))
    for obs in _steps(norm, 3):
        assert obs.shape == (h // 2, w // 2, 1) and obs.dtype == np.float32
        assert np.all(np.isfinite(obs))


def test_record_video_writes_an_mp4(env_id: str, tmp_path: Path) -> None:
    env = gym.make(env_id, render_mode="rgb_array", render_scale=1, max_episode_steps=6, **MAKE_KWARGS[env_id])
    env = W.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


@pytest.mark.parametrize("scale", [1, 3])
def test_rgb_array_at_a_chosen_scale(env_id: str, scale: int) -> None:
    env = gym.make(env_id, render_mode="rgb_array", render_scale=scale, **MAKE_KWARGS[env_id])
    obs, _ = env.reset(seed=0)
    frame = env.render()
    nav = isinstance(obs, dict)
    assert frame.shape == (80 * scale, 80 * scale * (2 if nav else 1), 3) and frame.dtype == np.uint8
    camera = obs["image"] if nav else obs
    assert np.array_equal(frame[::scale, : 80 * scale : scale], camera)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_modes_equal_the_native_vector_env(mode: str) -> None:
    kw: dict[str, Any] = {"num_envs": 2, "action_mode": "absolute"}
    native = gym.make_vec("aifnav/SquaresNav-v0", vectorization_mode="vector_entry_point", **kw)
    other = gym.make_vec("aifnav/SquaresNav-v0", vectorization_mode=mode, **kw)
    try:
        assert data_equivalence(native.reset(seed=5), other.reset(seed=5), exact=True)
        rng = np.random.default_rng(0)
        for t in range(6):
            a = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
            n_out, o_out = native.step(a), other.step(a)
            assert data_equivalence(n_out[:4], o_out[:4], exact=True), t
    finally:
        native.close()
        other.close()


def test_a_pickled_env_is_rebuilt_from_its_configuration(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", render_scale=2, **MAKE_KWARGS[env_id])
    env.reset(seed=1)
    back = pickle.loads(pickle.dumps(env))
    assert back.unwrapped.config == env.unwrapped.config
    assert back.unwrapped is not env.unwrapped and back.spec == env.spec
    assert back.render_mode == "rgb_array" and back.unwrapped.render_scale == 2
    assert data_equivalence(_steps(back, 3, seed=9), _steps(env, 3, seed=9), exact=True)


def test_a_pickled_vector_env_is_rebuilt_too() -> None:
    venv = aifnav.AifnavVectorEnv(num_envs=2, world="circles", task="navigation")
    back = pickle.loads(pickle.dumps(venv))
    assert back.num_envs == 2 and back.config == venv.config
    assert data_equivalence(back.reset(seed=3), venv.reset(seed=3), exact=True)


def test_async_vector_env_ships_a_built_env_to_spawned_workers() -> None:
    env = gym.make("aifnav/Circles-v0", action_mode="absolute")
    # the workers are new interpreters (spawn): each unpickles `env`, i.e.
    # builds one from its configuration
    envs = gym.vector.AsyncVectorEnv([lambda: env, lambda: env], context="spawn")
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("aifnav/Circles-v0", action_mode="absolute")] * 2)
    try:
        assert data_equivalence(envs.reset(seed=2), sync.reset(seed=2), exact=True)
        a = np.array([[0.5, -0.5], [-0.25, 0.75]], np.float32)
        assert data_equivalence(envs.step(a)[:4], sync.step(a)[:4], exact=True)
    finally:
        envs.close()
        sync.close()


def test_stable_baselines3_subproc_vec_env() -> None:
    # stable-baselines3 comes with the optional `rl` extra (torch, ~3 GB),
    # which CI does not install: this runs with AIFNAV_PY_EXTRAS=rl.
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")
    env = gym.make("aifnav/Squares-v0")
    envs = vec_env.SubprocVecEnv([lambda: env, lambda: env], start_method="spawn")
    try:
        envs.seed(4)
        obs = envs.reset()
        assert obs.shape == (2, 80, 80, 3)
        obs, rewards, dones, infos = envs.step(np.zeros((2, 2), np.float32))
        assert obs.shape == (2, 80, 80, 3) and rewards.shape == (2,) and len(infos) == 2
    finally:
        envs.close()
