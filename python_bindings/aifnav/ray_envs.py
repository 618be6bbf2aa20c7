"""The aifnav envs registered with Ray (``ray.tune.register_env``), for RLlib
and any Ray worker that builds an env by name.

Nothing unpicklable crosses processes: what is registered is a creator that
takes only a config dict (RLlib's ``env_config``, an ``EnvContext``) and
builds the env inside the worker with ``gymnasium.make(env_id, **config)``::

    import ray
    from aifnav.ray_envs import register_ray_envs

    ray.init()
    register_ray_envs()          # every id of aifnav.ENV_IDS
    # RLlib: PPOConfig().environment("aifnav/SquaresNav-v0",
    #                                env_config={"action_mode": "absolute"})

:func:`check_env_config` (also run by :func:`register_ray_envs` for the
configs it is given) refuses an unknown env id, an unknown world or a bad
keyword in the driver, before any task starts; a creator called in a worker
with a bad config raises the same errors there.

Needs Ray with its ``tune`` registry (``pip install "aifnav[ray]"``): the
registry RLlib reads is ``ray.tune.registry``, whose import needs the
``ray[tune]`` extra (pandas, pyarrow, fsspec, tensorboardX, pydantic; no
torch).
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Iterable, Mapping
from typing import Any

import gymnasium

import aifnav
from aifnav.envs import AifnavEnv, AifnavVectorEnv

try:
    from ray.tune.registry import ENV_CREATOR, _global_registry, register_env
except ImportError as e:  # pragma: no cover - exercised only without ray
    raise ImportError(
        'aifnav.ray_envs needs Ray with its tune registry: pip install "aifnav[ray]" '
        '(or "ray[tune]>=2.40,<3")'
    ) from e

__all__ = [
    "ENV_CONFIG_KEYS",
    "check_env_config",
    "check_env_id",
    "make_env",
    "make_registered_env",
    "make_vector_env",
    "register_ray_envs",
    "registered_env_creator",
]

#: The keys an env config may hold: :class:`aifnav.AifnavEnv`'s keyword
#: arguments (``world``, ``task``, ``action_mode``, ``max_step``, ...).
ENV_CONFIG_KEYS: tuple[str, ...] = tuple(
    name for name in inspect.signature(AifnavEnv.__init__).parameters if name != "self"
)


def check_env_id(env_id: Any) -> str:
    """``env_id`` when it is an aifnav id; else ``TypeError`` / ``ValueError``
    naming the ids."""
    if not isinstance(env_id, str):
        raise TypeError(f"env id must be a str, got {type(env_id).__name__}")
    if env_id not in aifnav.ENV_IDS:
        raise ValueError(f"unknown aifnav env id {env_id!r}: expected one of {', '.join(sorted(aifnav.ENV_IDS))}")
    return env_id


def _check_keys(env_id: str, config: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(config, Mapping):
        raise TypeError(f"env config of {env_id} must be a mapping (a dict), got {type(config).__name__}")
    unknown = sorted(str(k) for k in config if k not in ENV_CONFIG_KEYS)
    if unknown:
        raise ValueError(
            f"env config of {env_id}: unknown key(s) {', '.join(repr(k) for k in unknown)}; "
            f"expected some of {', '.join(ENV_CONFIG_KEYS)}"
        )
    return dict(config)


def make_env(env_id: str, config: Mapping[str, Any] | None = None) -> gymnasium.Env[Any, Any]:
    """Builds ``env_id`` with ``gymnasium.make(env_id, **config)`` (its
    ``TimeLimit`` of 100 steps included). ``config`` holds keyword arguments
    of :class:`aifnav.AifnavEnv` only (:data:`ENV_CONFIG_KEYS`).

    Raises ``ValueError`` for an unknown env id or key and, from the env
    itself, ``ValueError`` / ``TypeError`` / ``FileNotFoundError`` for a bad
    value (an unknown built-in world is a ``FileNotFoundError`` naming the
    built-in worlds).
    """
    kwargs = _check_keys(check_env_id(env_id), config or {})
    return gymnasium.make(env_id, **kwargs)


def check_env_config(env_id: str, config: Mapping[str, Any] | None = None) -> None:
    """Raises the error :func:`make_env` would raise in a worker, here: the
    env is built once in this process (milliseconds) and closed.

    World files are read where the env is built, so on a cluster a world
    file must be at the same path on every node (built-in worlds always are).
    """
    make_env(env_id, config).close()


def make_vector_env(env_id: str, num_envs: int, config: Mapping[str, Any] | None = None) -> AifnavVectorEnv:
    """``num_envs`` envs of ``env_id`` stepped together in Rust: the native
    :class:`aifnav.AifnavVectorEnv`, built by ``gymnasium.make_vec(env_id,
    num_envs, vectorization_mode="vector_entry_point", **config)`` (the
    id's 100-step limit included). ``config`` as in :func:`make_env`.

    Raises ``TypeError`` / ``ValueError`` for a non-integer or out-of-range
    ``num_envs``, and the errors of :func:`make_env` for the rest.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int):
        raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
    kwargs = _check_keys(check_env_id(env_id), config or {})
    venv = gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(venv, AifnavVectorEnv)
    return venv


def make_registered_env(
    env_id: str, env_config: Mapping[str, Any]
) -> gymnasium.Env[Any, Any] | AifnavVectorEnv:
    """The creator registered for ``env_id`` (bound with ``functools.partial``):
    RLlib and :func:`ray.tune.registry` callers call it with the env config
    alone, inside the worker. RLlib's ``EnvContext`` is a dict of the config
    (its ``worker_index`` etc. are attributes, not keys), so it passes as is.

    A config with ``num_envs`` builds the native vector env
    (:func:`make_vector_env`): that is how an RLlib env runner calls it
    with ``gym_env_vectorize_mode="vector_entry_point"``, so its
    ``num_envs_per_env_runner`` envs step together in Rust.
    """
    config = dict(env_config)
    if "num_envs" in config:
        return make_vector_env(env_id, config.pop("num_envs"), config)
    return make_env(env_id, config)


def register_ray_envs(
    env_ids: Iterable[str] | None = None, configs: Mapping[str, Mapping[str, Any]] | None = None
) -> list[str]:
    """Registers ``env_ids`` (default every id of :data:`aifnav.ENV_IDS`) with
    ``ray.tune.register_env`` under their Gymnasium ids, and returns them.

    ``configs`` maps env ids to the env configs they will be run with;
    each is checked now (:func:`check_env_config`), so an unknown world or a
    bad keyword is an error here and not in a worker. Before ``ray.init``
    Ray keeps the registrations and publishes them at init; after it they
    are published at once. Idempotent.

    Raises ``ValueError`` / ``TypeError`` for an unknown env id, a config of
    an id not registered here, or a bad config.
    """
    ids = sorted(aifnav.ENV_IDS) if env_ids is None else [check_env_id(i) for i in env_ids]
    for env_id, config in (configs or {}).items():
        if check_env_id(env_id) not in ids:
            raise ValueError(f"config given for {env_id}, which is not among the ids registered: {', '.join(ids)}")
        check_env_config(env_id, config)
    for env_id in ids:
        register_env(env_id, functools.partial(make_registered_env, env_id))
    return ids


def registered_env_creator(env_id: str) -> Any:
    """The creator Ray's registry holds for ``env_id`` (what an RLlib env
    runner looks up by name): call it with an env config. In a Ray worker it
    is read from the cluster's key-value store.

    Raises ``ValueError`` when ``env_id`` is not an aifnav id or was not
    registered in this Ray job.
    """
    check_env_id(env_id)
    if not _global_registry.contains(ENV_CREATOR, env_id):
        raise ValueError(f"{env_id} is not registered with Ray in this job: call aifnav.ray_envs.register_ray_envs() first")
    return _global_registry.get(ENV_CREATOR, env_id)
