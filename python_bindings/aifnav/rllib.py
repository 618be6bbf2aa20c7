"""PPO on RLlib's current API stack for the aifnav envs.

RLlib's env runners build their envs from a name in Ray's registry. This
module registers, for an aifnav id, the RLlib view of it::

    import ray
    from aifnav.rllib import ppo_config

    ray.init()
    algo = ppo_config("aifnav/SquaresNav-v0", action_mode="absolute").build_algo()
    for _ in range(10):
        result = algo.train()
    algo.save_to_path("runs/ppo")

The view is the id's registered creator (:mod:`aifnav.ray_envs`: only a
config crosses processes) with two changes a CNN policy needs:

- in navigation the goal frame sits beside the camera frame, one
  ``(80, 160, 3)`` image (``observation_layout="side_by_side"``), because
  RLlib's default encoders take one image ``Box``;
- pixels become ``float32`` in ``[0, 1]`` (RLlib's CNN encoder casts its
  input to float but does not scale it).

Every env runner steps its ``num_envs_per_env_runner`` envs together in Rust
(``gym_env_vectorize_mode="vector_entry_point"``: RLlib calls the creator
with ``num_envs``, which builds :class:`aifnav.AifnavVectorEnv`).

Needs the ``rl`` extra (``ray[rllib]``, torch). The learning curve, the
sampling throughput and the checkpointing are measured by
``examples/rllib_ppo.py``.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

import aifnav
from aifnav import ray_envs

try:
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError('aifnav.rllib needs RLlib and torch: pip install "aifnav[rl]"') from e

__all__ = [
    "CONV_FILTERS",
    "make_rllib_env",
    "ppo_config",
    "register_rllib_env",
    "rllib_env_name",
]

#: The CNN of the policy and value function (RLlib's
#: ``[channels, kernel, stride]`` rows), for 80 x 80 or 80 x 160 frames:
#: the Nature-DQN stack SB3's ``NatureCNN`` also uses.
CONV_FILTERS: list[list[Any]] = [[32, [8, 8], 4], [64, [4, 4], 2], [64, [3, 3], 1]]


def rllib_env_name(env_id: str) -> str:
    """The name the RLlib view of ``env_id`` is registered under."""
    return f"rllib:{env_id}"


def _float_space(space: spaces.Space[Any]) -> spaces.Box:
    assert isinstance(space, spaces.Box)
    return spaces.Box(0.0, 1.0, space.shape, np.float32)


def _to_unit(obs: np.ndarray) -> np.ndarray:
    return np.multiply(obs, np.float32(1.0 / 255.0), dtype=np.float32)


def _rllib_config(env_id: str, env_config: Mapping[str, Any]) -> dict[str, Any]:
    config = dict(env_config)
    if aifnav.ENV_IDS[env_id]["task"] == "navigation" or config.get("task") == "navigation":
        config.setdefault("observation_layout", "side_by_side")
    return config


def make_rllib_env(env_id: str, env_config: Mapping[str, Any]) -> Any:
    """The RLlib view of ``env_id`` (see the module docs): a native vector env
    when ``env_config`` has ``num_envs`` (how an env runner calls it), else
    one env. Raises the errors of :func:`aifnav.ray_envs.make_registered_env`."""
    env = ray_envs.make_registered_env(ray_envs.check_env_id(env_id), _rllib_config(env_id, env_config))
    if isinstance(env, gymnasium.vector.VectorEnv):
        from gymnasium.wrappers.vector import TransformObservation as VectorTransform

        single = _float_space(env.single_observation_space)
        return VectorTransform(env, _to_unit, single_observation_space=single)
    return gymnasium.wrappers.TransformObservation(env, _to_unit, _float_space(env.observation_space))


def register_rllib_env(env_id: str, env_config: Mapping[str, Any] | None = None) -> str:
    """Registers the RLlib view of ``env_id`` with ``ray.tune.register_env``
    and returns its name (:func:`rllib_env_name`). ``env_config``, when
    given, is checked now by building the env once here, so a bad world or
    keyword is an error in the driver, not in an env runner."""
    make_rllib_env(env_id, env_config or {}).close()
    name = rllib_env_name(env_id)
    register_env(name, functools.partial(make_rllib_env, env_id))
    return name


def ppo_config(
    env_id: str = "aifnav/SquaresNav-v0",
    *,
    action_mode: str = "absolute",
    env_config: Mapping[str, Any] | None = None,
    num_env_runners: int = 1,
    num_envs_per_env_runner: int = 8,
    rollout_fragment_length: int = 256,
    minibatch_size: int = 256,
    num_epochs: int = 4,
    lr: float = 3e-4,
    gamma: float = 0.99,
    seed: int = 0,
) -> PPOConfig:
    """PPO for ``env_id`` on RLlib's current API stack (``env_runners``,
    ``learners``, ``training``, ``rl_module``): the hyperparameters of the
    SB3 baseline (``examples/rl_baseline``: rollouts of 256 steps per env,
    minibatch 256, 4 epochs, lr 3e-4, gamma 0.99) and its CNN
    (:data:`CONV_FILTERS`, one 512-unit layer).

    ``action_mode`` is the env's (``"absolute"``, the thesis' pose action,
    or ``"delta"``); ``env_config`` adds other :class:`aifnav.AifnavEnv`
    keywords. One local learner (``num_learners=0``) on the driver; each of
    the ``num_env_runners`` runners (1 CPU) steps ``num_envs_per_env_runner``
    envs in Rust. The train batch is one rollout of every env of every
    runner. Raises ``ValueError`` for a bad id, config or size, before any
    runner starts.
    """
    for name, value in (
        ("num_env_runners", num_env_runners),
        ("num_envs_per_env_runner", num_envs_per_env_runner),
        ("rollout_fragment_length", rollout_fragment_length),
        ("minibatch_size", minibatch_size),
        ("num_epochs", num_epochs),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "num_env_runners" else 1):
            raise ValueError(f"{name} = {value!r} must be an int >= {0 if name == 'num_env_runners' else 1}")
    config = dict(env_config or {}, action_mode=action_mode)
    name = register_rllib_env(env_id, config)
    train_batch = rollout_fragment_length * num_envs_per_env_runner * max(num_env_runners, 1)
    return (
        PPOConfig()
        .environment(name, env_config=config)
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs_per_env_runner,
            gym_env_vectorize_mode="vector_entry_point",
            num_cpus_per_env_runner=1,
            rollout_fragment_length=rollout_fragment_length,
        )
        .learners(num_learners=0)
        .training(
            lr=lr,
            gamma=gamma,
            train_batch_size_per_learner=train_batch,
            minibatch_size=minibatch_size,
            num_epochs=num_epochs,
        )
        .rl_module(
            model_config=DefaultModelConfig(
                conv_filters=CONV_FILTERS, conv_activation="relu", head_fcnet_hiddens=[512], vf_share_layers=True
            )
        )
        .debugging(seed=seed)
    )
