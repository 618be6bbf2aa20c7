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
"""

from __future__ import annotations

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

__all__ = [
    "Agent",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "RESET_OPTIONS",
    "AifnavEnv",
    "AifnavVectorEnv",
    "register_envs",
]
