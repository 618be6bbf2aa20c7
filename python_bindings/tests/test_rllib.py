"""RLlib's PPO on the current API stack (``aifnav.rllib``), on a local Ray
instance of 2 CPUs: the env runners step the native vector env with float
frames, one training iteration runs, a checkpoint restores the same
weights, and bad sizes or ids are refused before any runner starts. Needs
the ``rl`` extra (RLlib and torch); skipped without it."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("ray.rllib")

import ray  # noqa: E402
from ray.rllib.algorithms.algorithm import Algorithm  # noqa: E402

from aifnav import rllib  # noqa: E402


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[None]:
    """A local Ray instance of 2 CPUs for this module's tests."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def tiny_config(**kwargs: Any) -> Any:
    """PPO with one runner of 2 envs and 32-step rollouts (a 64-step batch)."""
    return rllib.ppo_config(
        num_env_runners=1, num_envs_per_env_runner=2, rollout_fragment_length=32, minibatch_size=32, num_epochs=1,
        **kwargs,
    )


def weights(algo: Any) -> dict[str, np.ndarray]:
    """The learner's module weights as numpy arrays."""
    state = algo.get_module().get_state()
    return {k: np.asarray(v) for k, v in state.items()}


def test_ppo_trains_on_the_native_vector_env_and_its_checkpoint_restores(ray_instance: None, tmp_path: Path) -> None:
    algo = tiny_config().build_algo()
    try:
        envs = algo.env_runner_group.foreach_env_runner(
            lambda w: (type(w.env.unwrapped).__name__, w.env.num_envs, w.env.single_observation_space),
            local_env_runner=False,
        )
        assert [(name, n) for name, n, _ in envs] == [("AifnavVectorEnv", 2)]
        space = envs[0][2]
        assert space.shape == (80, 160, 3) and space.dtype == np.float32 and space.high.max() == 1.0
        result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] == 64
        saved = weights(algo)
        path = algo.save_to_path(str(tmp_path / "checkpoint"))
    finally:
        algo.stop()
    restored = Algorithm.from_checkpoint(path)
    try:
        again = weights(restored)
        assert saved.keys() == again.keys()
        assert all(np.array_equal(saved[k], again[k]) for k in saved)
    finally:
        restored.stop()


def test_the_rllib_view_scales_frames_and_puts_the_goal_beside_the_camera() -> None:
    env = rllib.make_rllib_env("aifnav/SquaresNav-v0", {"action_mode": "delta"})
    obs, _ = env.reset(seed=3)
    assert obs.shape == (80, 160, 3) and obs.dtype == np.float32
    assert 0.0 <= obs.min() and obs.max() <= 1.0 and obs.max() > 0.0
    env.close()


def test_bad_ids_and_sizes_are_refused_before_any_runner_starts() -> None:
    with pytest.raises(ValueError, match="unknown aifnav env id 'aifnav/Nowhere-v0'"):
        rllib.ppo_config("aifnav/Nowhere-v0")
    with pytest.raises(ValueError, match="num_envs_per_env_runner = 0 must be an int >= 1"):
        rllib.ppo_config(num_envs_per_env_runner=0)
    with pytest.raises(ValueError, match="unknown key.*'colour'"):
        rllib.ppo_config(env_config={"colour": "red"})
    with pytest.raises(ValueError, match="action_mode"):
        rllib.ppo_config(action_mode="fly")
