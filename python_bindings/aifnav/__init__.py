"""aifnav: context-aware active inference for robot navigation, in Gymnasium.

Importing the package registers the environments (Gymnasium 1.x has no
plugin entry points)::

    import gymnasium
    import aifnav  # noqa: F401  (registers the ids)

    env = gymnasium.make("aifnav/Squares-v0")
    env = gymnasium.make("aifnav:aifnav/SquaresNav-v0")  # imports aifnav itself
    envs = gymnasium.make_vec("aifnav/Squares-v0", num_envs=8,
                              vectorization_mode="vector_entry_point")

Registered ids (all with ``max_episode_steps=100``):

- ``aifnav/Squares-v0``, ``aifnav/Circles-v0``, ``aifnav/TwoWalls-v0``:
  localization in the thesis worlds, image observation;
- ``aifnav/SquaresNav-v0``, ``aifnav/CirclesNav-v0``: navigation, dict
  observation ``{"image", "goal"}``;
- ``aifnav/BusyRoom-v0``, ``aifnav/SparseRoom-v0`` (localization) and
  ``aifnav/BusyRoomNav-v0``, ``aifnav/SparseRoomNav-v0`` (navigation): rooms
  walled on every side, pose ``(x, y, heading)``, driving actions;
- ``aifnav/Stripes-v0``, ``aifnav/StripesNav-v0``: a third wall world of
  the thesis' kind (vertical bars), the third context of a bank of three;
- ``aifnav/World-v0``: any world file, ``world="my.toml"`` (and
  ``task=...``).

See :class:`aifnav.AifnavEnv` for spaces, rewards and arguments.

``help(env.unwrapped)`` on what ``gymnasium.make`` returns (or
``help(aifnav.AifnavEnv)``) describes the env: spaces, rewards, arguments
(``help(env)`` itself shows Gymnasium's outermost wrapper, ``TimeLimit``).

The thesis' free-energy agent runs from Python on a model bank: the one
``./scripts/reproduce.sh`` writes to ``runs/quick/models``, or any written
by ``aifnav train``. The global mode localizes from anywhere in the area
and reaches the goal; the thesis mode (the default, the thesis' own rules)
needs the belief started at the true pose and ends metres off::

    agent = aifnav.Agent.load("runs/quick/models", mode="global", hypotheses=32)
    env = gymnasium.make("aifnav/SquaresNav-v0", action_mode="absolute")
    obs, info = env.reset(seed=0)
    agent.reset([0.0, 0.0])  # global mode: the beliefs start from a cover of the area
    for _ in range(100):
        record = agent.step(obs)  # dict: belief, free_energy, action, context, ...
        obs, reward, terminated, truncated, info = env.step(record["env_action"])
        if terminated or truncated:
            break

or the same loop in Rust, the one the CLI and the experiments run
(:func:`aifnav.rollout`)::

    obs, info = env.reset(seed=0)
    agent.reset([0.0, 0.0])
    for step in aifnav.rollout(agent, env, 100):
        print(step["belief_m"], step["pose"], step["reward"])
"""

from __future__ import annotations

from typing import Any

import gymnasium

from aifnav import _core
from aifnav._core import Agent
from aifnav.envs import RESET_OPTIONS, AifnavEnv, AifnavVectorEnv

__version__: str = _core.__version__

#: The registered ids and their default keyword arguments.
ENV_IDS: dict[str, dict[str, object]] = {
    "aifnav/Squares-v0": {"world": "squares", "task": "localization"},
    "aifnav/Circles-v0": {"world": "circles", "task": "localization"},
    "aifnav/TwoWalls-v0": {"world": "two_walls", "task": "localization"},
    "aifnav/SquaresNav-v0": {"world": "squares", "task": "navigation"},
    "aifnav/CirclesNav-v0": {"world": "circles", "task": "navigation"},
    "aifnav/BusyRoom-v0": {"world": "busy_room", "task": "localization", "action_mode": "drive"},
    "aifnav/SparseRoom-v0": {"world": "sparse_room", "task": "localization", "action_mode": "drive"},
    "aifnav/BusyRoomNav-v0": {"world": "busy_room", "task": "navigation", "action_mode": "drive"},
    "aifnav/SparseRoomNav-v0": {"world": "sparse_room", "task": "navigation", "action_mode": "drive"},
    "aifnav/Stripes-v0": {"world": "stripes", "task": "localization"},
    "aifnav/StripesNav-v0": {"world": "stripes", "task": "navigation"},
    "aifnav/AliasedWall-v0": {"world": "aliased_wall", "task": "localization"},
    "aifnav/AliasedWallNav-v0": {"world": "aliased_wall", "task": "navigation"},
    "aifnav/MarkedWall-v0": {"world": "marked_wall", "task": "localization"},
    "aifnav/MarkedWallNav-v0": {"world": "marked_wall", "task": "navigation"},
    "aifnav/World-v0": {"world": None, "task": "localization"},
}

#: Episode length of every registered id (the thesis' run length).
MAX_EPISODE_STEPS = 100


def register_envs() -> None:
    """Registers :data:`ENV_IDS` with Gymnasium (done on import; idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="aifnav.envs:AifnavEnv",
            vector_entry_point="aifnav.envs:AifnavVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=dict(kwargs),
        )


register_envs()


def rollout(agent: Agent, env: gymnasium.Env[Any, Any], steps: int) -> list[dict[str, Any]]:
    """Runs ``agent`` in ``env``'s current episode for at most ``steps``
    steps through the Rust rollout (the loop of the CLI and the experiments:
    the agent observes the camera frame and, navigating, the goal frame; its
    action goes to the env in metres; the run ends with the episode) and
    returns one dict per step: :meth:`Agent.step`'s record plus ``pose``
    (the true ``[x, y, yaw]`` of the observed frame) and ``reward``,
    ``terminated``, ``truncated``, ``info`` (after the env step, ``None``
    for steps without an action).

    ``env`` is an aifnav env or a wrapper of one (``gymnasium.make``'s);
    the run steps ``env.unwrapped``, so wrappers see none of its steps.
    Reset both first: ``env.reset(...)`` and ``agent.reset(...)``.

    Raises ``TypeError`` for another kind of env or a non-integer
    ``steps``, ``ValueError`` for a negative one, ``RuntimeError`` when the
    env was not reset or its episode has ended.
    """
    base = env.unwrapped
    if not isinstance(base, AifnavEnv):
        raise TypeError(f"rollout needs an aifnav env (or a wrapper of one), got {type(base).__name__}")
    if isinstance(steps, bool) or not isinstance(steps, int):
        raise TypeError(f"steps must be an int, got {type(steps).__name__}")
    if steps < 0:
        raise ValueError(f"steps = {steps} must be >= 0")
    return _core.rollout(agent, base._core, steps)

__all__ = [
    "Agent",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "RESET_OPTIONS",
    "AifnavEnv",
    "AifnavVectorEnv",
    "register_envs",
    "rollout",
]
