"""The native vector env against single envs stepped in turn."""

from __future__ import annotations

import threading
import time
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import aifnav

N = 3
# A large success radius and a short limit so that both terminations and
# truncations (and thus autoresets) happen within a few steps.
KW: dict[str, Any] = {"success_radius": 4.0, "max_episode_steps": 6}


def actions(t: int, n: int = N) -> np.ndarray:
    rng = np.random.default_rng(t)
    return rng.uniform(-1, 1, (n, 2)).astype(np.float32)


@pytest.mark.parametrize("env_id", ["aifnav/SquaresNav-v0", "aifnav/Circles-v0"])
def test_vector_env_equals_single_envs_stepped_in_turn(env_id: str) -> None:
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **KW)
    singles = [gym.make(env_id, **KW) for _ in range(N)]
    obs, infos = venv.reset(seed=5)
    for i, env in enumerate(singles):
        o, info = env.reset(seed=5 + i)
        assert data_equivalence(aifnav_index(obs, i), o, exact=True)
        assert np.array_equal(infos["pose"][i], info["pose"])
    pending = [False] * N
    ends = 0
    for t in range(40):
        a = actions(t)
        obs, rewards, terminated, truncated, infos = venv.step(a)
        for i, env in enumerate(singles):
            if pending[i]:
                o, info = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = env.step(a[i])
            pending[i] = te or tr
            ends += te or tr
            assert data_equivalence(aifnav_index(obs, i), o, exact=True)
            assert (rewards[i], terminated[i], truncated[i]) == (r, te, tr)
            for key, value in info.items():
                assert np.array_equal(infos[key][i], value), key
                assert np.asarray(value).dtype == infos[key].dtype or key == "world", key
                assert infos[f"_{key}"][i]
    assert ends >= 2 * N


def test_vector_env_equals_gymnasium_sync_vector_env() -> None:
    kw: dict[str, Any] = {"num_envs": N, **KW}
    native = gym.make_vec("aifnav/CirclesNav-v0", vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec("aifnav/CirclesNav-v0", vectorization_mode="sync", **kw)
    assert data_equivalence(native.reset(seed=1), sync.reset(seed=1), exact=True)
    for t in range(30):
        a = actions(t)
        assert data_equivalence(native.step(a), sync.step(a), exact=True), t


def aifnav_index(obs: Any, i: int) -> Any:
    """Sub-env `i` of a batched observation."""
    if isinstance(obs, dict):
        return {k: v[i] for k, v in obs.items()}
    return obs[i]


def test_batches_are_fresh_contiguous_arrays() -> None:
    venv = aifnav.AifnavVectorEnv(num_envs=4, world="squares", task="navigation")
    obs0, _ = venv.reset(seed=0)
    obs1, rewards, terminated, truncated, infos = venv.step(np.zeros((4, 2), np.float32))
    for a in (obs1["image"], obs1["goal"], rewards, terminated, truncated, infos["pose"]):
        assert a.flags.c_contiguous and a.flags.writeable
        assert a.shape[0] == 4
    assert obs1["image"].shape == (4, 80, 80, 3) and obs1["image"].dtype == np.uint8
    assert rewards.dtype == np.float64 and terminated.dtype == np.bool_
    assert not np.shares_memory(obs0["image"], obs1["image"])
    assert not np.shares_memory(obs0["goal"], obs1["goal"])


def test_seed_lists_must_be_consecutive() -> None:
    venv = aifnav.AifnavVectorEnv(num_envs=2)
    a, _ = venv.reset(seed=[3, 4])
    b, _ = venv.reset(seed=3)
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="consecutive"):
        venv.reset(seed=[3, 9])
    with pytest.raises(ValueError, match="num_envs"):
        venv.reset(seed=[3])


def test_step_releases_the_gil() -> None:
    """A Python thread keeps running while the batch steps in Rust."""
    venv = aifnav.AifnavVectorEnv(num_envs=2, quality="reference")
    venv.reset(seed=0)
    ticks = 0
    stop = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not stop.is_set():
            ticks += 1
            time.sleep(0)

    thread = threading.Thread(target=count)
    thread.start()
    try:
        t0 = time.perf_counter()
        start = ticks
        venv.step(np.zeros((2, 2), np.float32))
        elapsed = time.perf_counter() - t0
        during = ticks - start
    finally:
        stop.set()
        thread.join()
    # Python's switch interval is 5 ms: a thread that never got the GIL during
    # a long step would count at most a few ticks.
    assert elapsed > 0.02, "the reference-quality step was too fast to tell"
    assert during > 50


def test_vector_render_returns_one_frame_per_env() -> None:
    venv = aifnav.AifnavVectorEnv(num_envs=2, task="navigation", render_mode="rgb_array", render_scale=2)
    venv.reset(seed=0)
    frames = venv.render()
    assert frames is not None and len(frames) == 2
    assert all(f.shape == (160, 320, 3) and f.dtype == np.uint8 for f in frames)
    assert aifnav.AifnavVectorEnv(num_envs=1).render() is None


def test_concurrent_calls_from_threads_serialise() -> None:
    """Two Python threads stepping one env: calls queue on the Rust mutex
    (taken only while the GIL is released), none fails or deadlocks."""
    env = aifnav.AifnavEnv(world="circles")
    env.reset(seed=0)
    errors: list[BaseException] = []

    def work() -> None:
        try:
            for _ in range(50):
                env.step(np.zeros(2, np.float32))
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert errors == [] and not any(t.is_alive() for t in threads)
    assert env.step(np.zeros(2, np.float32))[4]["step"] == 101
