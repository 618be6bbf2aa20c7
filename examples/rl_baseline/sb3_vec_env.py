"""A stable-baselines3 ``VecEnv`` over aifnav's native (Rust) vector env.

Why an adapter: SB3 does not take a Gymnasium ``VectorEnv``. Its ``VecEnv``
API differs in three ways that matter here:

- ``reset()`` returns only the observations, ``step`` returns
  ``(obs, rewards, dones, infos)`` with ``dones = terminated | truncated`` and
  ``infos`` a list of one dict per sub-env (Gymnasium batches infos into
  arrays with ``_key`` masks);
- truncation is flagged per sub-env as ``info["TimeLimit.truncated"]`` so that
  PPO bootstraps the value of ``info["terminal_observation"]``;
- SB3 expects *same-step* autoreset: the observation returned with
  ``done=True`` is already the first one of the next episode. The native env
  (:class:`aifnav.AifnavVectorEnv`) does Gymnasium's *next-step* autoreset:
  it returns the terminal observation, and the following step ignores that
  sub-env's action and returns the first observation of its new episode
  (reward 0). It cannot reset one sub-env alone, so the same-step semantics
  cannot be emulated without also stepping the others.

What the adapter does at an episode end of sub-env ``i``: it reports
``done=True`` with the terminal observation in ``infos[i]``, and hands SB3
the terminal observation again as sub-env ``i``'s current observation. The
next native step is the autoreset step: SB3's action for ``i`` is ignored,
the reward is 0 and the observation is the new episode's first. SB3 thus
records one extra transition per episode whose action had no effect (its
expected policy gradient is zero; it adds a little noise and teaches the
value function ``V(terminal frame) ~ gamma V(new start)``). It is counted in
the env steps (SB3's ``num_timesteps``): that step is a real native step
(one reset and render). :class:`aifnav.AifnavVectorEnv` steps the sub-envs
in parallel in Rust (rayon) with the GIL released.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

import aifnav

__all__ = ["NativeVecEnv", "split_infos"]


def split_infos(infos: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Gymnasium's batched infos (``key`` -> array, ``_key`` -> mask) as one
    dict per sub-env, holding the keys whose mask is set."""
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, values in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get(f"_{key}", np.ones(num_envs, bool))
        for i in range(num_envs):
            if mask[i]:
                out[i][key] = values[i]
    return out


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` of ``num_envs`` navigation envs stepped by the native
    vector env (see the module docstring for the autoreset handling).

    ``env_kwargs`` are :class:`aifnav.AifnavVectorEnv` arguments (``world``,
    ``action_mode``, ...); episodes are truncated after
    :data:`aifnav.MAX_EPISODE_STEPS` steps, as ``gymnasium.make`` does."""

    def __init__(self, num_envs: int, **env_kwargs: Any) -> None:
        """Builds the native vector env (navigation task)."""
        kwargs: dict[str, Any] = {"task": "navigation", "max_episode_steps": aifnav.MAX_EPISODE_STEPS}
        kwargs.update(env_kwargs)
        self.native = aifnav.AifnavVectorEnv(num_envs=num_envs, **kwargs)
        self._actions: np.ndarray | None = None
        # Sub-envs whose next native step is the (action-ignoring) autoreset.
        self._autoreset = np.zeros(num_envs, bool)
        #: Native steps so far, and how many of them were autoreset steps
        #: (one per sub-env and episode end; their actions were ignored).
        self.native_steps = 0
        self.autoreset_steps = 0
        super().__init__(num_envs, self.native.single_observation_space, self.native.single_action_space)

    def reset(self) -> VecEnvObs:
        """Resets every sub-env (sub-env ``i`` with ``seed + i`` after
        :meth:`seed`) and returns the observations."""
        seed = self._seeds[0]
        obs, infos = self.native.reset(seed=seed)
        self.reset_infos = split_infos(infos, self.num_envs)
        self._autoreset[:] = False
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Stores the actions of the next :meth:`step_wait`."""
        self._actions = np.asarray(actions, np.float32).reshape(self.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        """One native step: ``(obs, rewards, dones, infos)`` in SB3's form."""
        if self._actions is None:
            raise RuntimeError("step_wait() without a step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, batched = self.native.step(actions)
        self.native_steps += self.num_envs
        self.autoreset_steps += int(self._autoreset.sum())
        infos = split_infos(batched, self.num_envs)
        dones = np.logical_or(terminated, truncated)
        for i in np.flatnonzero(dones):
            terminal = {k: v[i].copy() for k, v in obs.items()} if isinstance(obs, dict) else obs[i].copy()
            infos[i]["terminal_observation"] = terminal
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        self._autoreset = dones
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Closes the native env."""
        self.native.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The native env's attribute, once per selected sub-env (they share it)."""
        return [getattr(self.native, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Not supported: the sub-envs live in Rust."""
        raise AttributeError(f"cannot set {attr_name!r} on the native vector env's sub-envs")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        """Not supported: the sub-envs live in Rust."""
        raise AttributeError(f"the native vector env's sub-envs have no Python method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """No sub-env is wrapped (there are no Python sub-envs)."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """The sub-envs' frames, when built with ``render_mode="rgb_array"``."""
        frames = self.native.render()
        return list(frames) if frames is not None else [None] * self.num_envs
