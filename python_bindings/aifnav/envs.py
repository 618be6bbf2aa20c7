"""Gymnasium environments over the Rust simulator (``aifnav._core``).

:class:`AifnavEnv` is the single environment behind every registered id
(``aifnav/Squares-v0`` ...), :class:`AifnavVectorEnv` the native (Rust,
rayon) vector environment that ``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")`` builds.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any, SupportsFloat, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from aifnav import _core

__all__ = ["AifnavEnv", "AifnavVectorEnv", "RESET_OPTIONS"]

#: Keys accepted in ``reset(options=...)``.
RESET_OPTIONS = ("pose", "goal")

_TASKS = ("localization", "navigation")
_ACTION_MODES = ("delta", "absolute", "drive")
#: Former names still accepted: ``action_mode="pose"`` is ``"absolute"``.
_ACTION_ALIASES = {"pose": "absolute"}
_QUALITIES = ("fast", "default", "reference")
_RENDER_MODES = ("rgb_array", "human")
_U64 = (1 << 64) - 1

Obs = Union[NDArray[np.uint8], dict[str, NDArray[np.uint8]]]
WorldArg = Union[str, "os.PathLike[str]"]


def _real(name: str, value: Any, *, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0):
        raise ValueError(f"{name} = {v} must be finite and > 0")
    return v


def _heading_tolerance(value: Any) -> float:
    v = _real("heading_tolerance", value)
    if v > math.pi:
        raise ValueError(f"heading_tolerance = {v} must be <= pi (radians)")
    return v


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a str (one of {', '.join(options)}), got {type(value).__name__}")
    if value not in options:
        raise ValueError(f"{name} = {value!r}: expected one of {', '.join(repr(o) for o in options)}")
    return value


def _int_or_none(name: str, value: Any, minimum: int) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int or None, got {type(value).__name__}")
    if int(value) < minimum:
        raise ValueError(f"{name} = {value} must be >= {minimum}")
    return int(value)


def _core_kwargs(
    world: Any,
    task: Any,
    action_mode: Any,
    max_step: Any,
    max_turn: Any,
    turn: Any,
    success_radius: Any,
    heading_tolerance: Any,
    max_episode_steps: Any,
    quality: Any,
) -> dict[str, Any]:
    """Validates the constructor arguments shared by both env classes."""
    if world is None:
        raise TypeError(
            "world is required: a built-in world name "
            f"({', '.join(_core.builtin_worlds())}) or the path of a world file (TOML or JSON)"
        )
    if not isinstance(world, (str, os.PathLike)):
        raise TypeError(f"world must be a str or a path, got {type(world).__name__}")
    world_str = os.fspath(world)
    if not isinstance(world_str, str):
        raise TypeError("world must be a str path, not bytes")
    if not isinstance(turn, bool):
        raise TypeError(f"turn must be a bool, got {type(turn).__name__}")
    return {
        "world": world_str,
        "task": _choice("task", task, _TASKS),
        "action_mode": _choice(
            "action_mode", _ACTION_ALIASES.get(action_mode, action_mode) if isinstance(action_mode, str) else action_mode,
            _ACTION_MODES,
        ),
        "max_step": _real("max_step", max_step),
        "max_turn": _real("max_turn", max_turn),
        "turn": turn,
        "success_radius": _real("success_radius", success_radius),
        "heading_tolerance": _heading_tolerance(heading_tolerance),
        "max_episode_steps": _int_or_none("max_episode_steps", max_episode_steps, 1),
        "quality": _choice("quality", quality, _QUALITIES),
    }


def _render_args(render_mode: Any, render_scale: Any, *, vector: bool = False) -> tuple[str | None, int]:
    modes = ("rgb_array",) if vector else _RENDER_MODES
    if render_mode is not None and render_mode not in modes:
        raise ValueError(
            f"render_mode = {render_mode!r}: expected None or {' or '.join(repr(m) for m in modes)}"
        )
    scale = _int_or_none("render_scale", render_scale, 1)
    if scale is None or scale > _core.MAX_RENDER_SCALE:
        raise ValueError(f"render_scale = {render_scale} must be within 1..={_core.MAX_RENDER_SCALE}")
    if render_mode == "human":
        _check_human()
    return render_mode, scale


def _check_human() -> None:
    """Refuses ``render_mode="human"`` where no window can open."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError(
            "render_mode='human' opens a window, but there is no display (neither DISPLAY nor "
            "WAYLAND_DISPLAY is set); on a headless machine use render_mode='rgb_array' "
            "(e.g. with gymnasium.wrappers.RecordVideo)"
        )
    try:
        import pygame  # noqa: F401
    except ImportError as e:
        raise gym.error.DependencyNotInstalled(
            "render_mode='human' draws its window with pygame, which is not installed: "
            "pip install pygame (or use render_mode='rgb_array')"
        ) from e


class _Window:
    """The ``human`` render mode's pygame window."""

    def __init__(self, fps: int) -> None:
        import pygame

        self.pygame = pygame
        self.fps = fps
        self.screen: Any = None
        self.clock = pygame.time.Clock()

    def show(self, frame: NDArray[np.uint8]) -> None:
        pg = self.pygame
        if self.screen is None:
            pg.init()
            pg.display.init()
            pg.display.set_caption("aifnav")
            self.screen = pg.display.set_mode((frame.shape[1], frame.shape[0]))
        surface = pg.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self.screen.blit(surface, (0, 0))
        pg.event.pump()
        pg.display.flip()
        self.clock.tick(self.fps)

    def close(self) -> None:
        if self.screen is not None:
            self.pygame.display.quit()
            self.pygame.quit()
            self.screen = None


def _rebuild(cls: type, kwargs: dict[str, Any], state: dict[str, Any]) -> Any:
    """Unpickles an env: a new one built from its configuration."""
    env = cls(**kwargs)
    env.__dict__.update(state)
    return env


_LAYOUTS = ("dict", "side_by_side")


def _layout(value: Any, navigation: bool) -> bool:
    """Validates ``observation_layout``; whether it is ``side_by_side``."""
    layout = _choice("observation_layout", value, _LAYOUTS)
    if layout == "side_by_side" and not navigation:
        raise ValueError("observation_layout='side_by_side' needs a navigation env (it puts the goal frame beside the camera frame)")
    return layout == "side_by_side"


def _spaces(
    frame_shape: tuple[int, int, int], navigation: bool, action_dim: int, side_by_side: bool = False
) -> tuple[spaces.Space[Any], spaces.Space[Any]]:
    image = spaces.Box(0, 255, frame_shape, np.uint8)
    obs: spaces.Space[Any]
    if side_by_side:
        h, w, c = frame_shape
        obs = spaces.Box(0, 255, (h, 2 * w, c), np.uint8)
    elif navigation:
        obs = spaces.Dict({"image": image, "goal": spaces.Box(0, 255, frame_shape, np.uint8)})
    else:
        obs = image
    return obs, spaces.Box(-1.0, 1.0, (action_dim,), np.float32)


class AifnavEnv(gym.Env[Obs, NDArray[np.float32]]):
    """A camera-only robot in a flat arena (the thesis' active-inference world).

    ## Description
    A TurtleBot3-sized robot with an 80x80 RGB camera as its only sensor.
    In the thesis worlds it stands in a flat arena (16 x 16 m) facing a
    painted wall of coloured squares or circles, with a fixed heading, and is
    moved by teleporting it (as in the thesis); in the rooms (``busy_room``,
    ``sparse_room``: 10 x 10 m, walled on every side, each wall painted
    differently) its pose is ``(x, y, heading)``, reset samples the heading,
    and the room ids drive it (turn, then forward). Every motion stops at the
    area boundary and at the first contact with an object. Two tasks:
    **localization** (no goal: an observer infers the pose from the images;
    ids ``aifnav/Squares-v0``, ``aifnav/Circles-v0``, ``aifnav/TwoWalls-v0``,
    ``aifnav/BusyRoom-v0``, ``aifnav/SparseRoom-v0``) and **navigation**
    (reach the pose whose camera image is given as the goal;
    ``aifnav/SquaresNav-v0``, ``aifnav/CirclesNav-v0``,
    ``aifnav/BusyRoomNav-v0``, ``aifnav/SparseRoomNav-v0``).
    ``aifnav/World-v0`` loads any world file.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, or ``(3,)`` where actions carry a heading
    (``turn=True``, and always in the rooms for ``delta`` and ``absolute``).

    - ``action_mode="delta"`` (default of the thesis ids): ``(dx, dy)``
      relative move in world axes, scaled by ``max_step`` metres (``[-1,
      1]`` -> ``[-max_step, max_step]``, default 0.5 m); with a heading a
      third component turns by up to ``max_turn`` radians.
    - ``action_mode="absolute"`` (the thesis' action, the agent's
      ``action_mode`` of the same name; ``"pose"``, its former name, is
      accepted as an alias): an absolute target position, ``[-1, 1]^2``
      mapped linearly onto the area (``-1`` = the minimum, ``1`` = the
      maximum coordinate; ``[-8, 8]^2`` m in the thesis worlds), with a
      heading a third component ``h`` -> ``pi * h`` radians (``[-pi, pi)``);
      the robot is teleported there, stopped at the first contact.
    - ``action_mode="drive"`` (default of the room ids): ``(forward, turn)``,
      a differential-drive base's command: turn in place by up to
      ``max_turn`` radians, then move up to ``max_step`` metres along the
      new heading (negative backs up), each motion stopped by rapier at the
      first contact.

    Values outside ``[-1, 1]`` (beyond float32 rounding), NaN/inf, a wrong
    shape or a non-real dtype raise ``ValueError`` / ``TypeError``.

    ## Observation Space
    Localization: the camera frame, ``Box(0, 255, (80, 80, 3), uint8)``
    (HWC; the shape comes from the world's camera). Navigation:
    ``Dict({"image": <camera frame>, "goal": <the frame at the goal pose>})``,
    the goal frame fixed for the episode. With
    ``observation_layout="side_by_side"`` (navigation only) the two frames
    are one image, camera left and goal right, ``Box(0, 255, (80, 160, 3),
    uint8)``: the layout Gymnasium's image wrappers (``GrayscaleObservation``,
    ``ResizeObservation``, ``NormalizeObservation``), which take a ``Box``
    only, and CNN policies expect.

    ## Rewards
    Navigation: the decrease of the distance to the goal this step,
    ``d_{t-1} - d_t`` with ``d`` the metres to the goal plus, when the
    actions can turn (a heading component, or ``drive``), the heading error
    counted in ``success_radius`` per ``heading_tolerance`` (so both
    tolerances weigh the same; without turning actions ``d`` is metres). Localization: always 0 (the task
    is the observer's, not the policy's).

    ## Starting State
    Position uniform in the area among poses where the robot overlaps no
    object; heading the world's ``start_yaw`` (thesis worlds: facing the
    wall) or, in the rooms, uniform on ``[-pi, pi)``. The navigation goal is
    drawn the same way, at least ``success_radius`` from the start.
    ``reset(options={"pose": [x, y(, yaw)], "goal": [x, y(, yaw)]})`` fixes
    either (metres, radians; a heading outside ``[-pi, pi]`` raises
    ``ValueError``).

    ## Episode End
    Terminated: navigation only, when the robot is within ``success_radius``
    (default 0.25 m) of the goal and, when the actions can turn, within
    ``heading_tolerance`` (default 10 degrees) of its heading. Truncated: after 100 steps through
    ``gymnasium.make`` (its ``TimeLimit``, the thesis' run length); an env
    built directly with ``max_episode_steps=N`` truncates itself after N
    steps, and otherwise never.

    ## Arguments
    ```python
    import aifnav, gymnasium
    env = gymnasium.make("aifnav/SquaresNav-v0", action_mode="absolute")
    env = gymnasium.make("aifnav/World-v0", world="my_world.toml", task="navigation")
    env = gymnasium.make("aifnav/Squares-v0", render_mode="rgb_array", render_scale=2)
    ```

    - ``world``: a built-in world (``"squares"``, ``"circles"``,
      ``"two_walls"``, ``"busy_room"``, ``"sparse_room"``) or the path of a world file (TOML, or JSON by
      extension); missing files raise ``FileNotFoundError``.
    - ``task``: ``"localization"`` or ``"navigation"``.
    - ``action_mode``: ``"delta"``, ``"absolute"`` (alias ``"pose"``) or
      ``"drive"`` (see Action Space).
    - ``max_step``: metres per unit of a delta or drive action (default 0.5).
    - ``max_turn``: radians per unit of a turn (default pi/4); ``turn``: a
      heading component of delta and absolute actions in the thesis worlds
      (default off; always on in the rooms).
    - ``success_radius``: navigation success radius in metres (default 0.25).
    - ``heading_tolerance``: navigation heading tolerance in radians (default
      10 degrees).
    - ``max_episode_steps``: the env's own truncation (default ``None``:
      left to ``gymnasium.make``'s ``TimeLimit``).
    - ``quality``: renderer quality, ``"fast"``, ``"default"`` or
      ``"reference"`` (slow, for tests).
    - ``observation_layout``: ``"dict"`` (default) or ``"side_by_side"``
      (navigation; see Observation Space).
    - ``render_mode``: ``None``, ``"rgb_array"`` (``render()`` returns the
      camera frame and, in navigation, the goal frame to its right, upscaled
      ``render_scale`` times, default 4: ``(80 * s, 80 * s, 3)`` or ``(80 *
      s, 160 * s, 3)`` uint8) or ``"human"`` (that image in a pygame window,
      updated on every reset and step; needs pygame and a display, else the
      constructor raises ``DependencyNotInstalled`` / ``RuntimeError``;
      on such a machine run Gymnasium's ``check_env(env,
      skip_render_check=True)``, as for its classic-control envs).

    ## Pickling
    An env pickles as its configuration (the arguments above and its
    ``spec``): unpickling, e.g. in a ``gymnasium.vector.AsyncVectorEnv`` or
    stable-baselines3 ``SubprocVecEnv`` worker, builds a new env that needs
    a ``reset`` (the episode in progress and the generator state are not
    carried over).

    ## Info
    ``pose`` (``[x, y, yaw]`` float64 array), ``world`` (name),
    ``world_class`` (context class index, ``-1`` for none), ``step``,
    ``blocked`` (the last move was shortened); navigation adds ``goal``,
    ``distance`` (metres), ``heading_error`` (radians, ``[0, pi]``) and
    ``is_success`` (the env's success: within the radius and, when the actions can turn, the heading tolerance).

    ## Randomness
    ``reset(seed=s)`` seeds Gymnasium's ``np_random`` and the Rust generator
    (ChaCha8) with ``s`` (so the same seed gives the same episodes as the Rust
    API); ``reset()`` continues the Rust stream, whose very first seed, if
    ``reset`` was never given one, is drawn from ``np_random``.

    ## Version History
    - v0: initial version (``action_mode="absolute"`` was first called
      ``"pose"``, still accepted). Added to v0 without changing its thesis-world
      episodes: the rooms and their ids, ``action_mode="drive"``, headings in
      absolute actions, ``heading_tolerance`` (with turning actions a
      success also needs the heading) and the ``heading_error`` info.
    """

    metadata: dict[str, Any] = {"render_modes": list(_RENDER_MODES), "render_fps": 30}

    def __init__(
        self,
        world: WorldArg | None = "squares",
        task: str = "localization",
        action_mode: str = "delta",
        max_step: float = 0.5,
        max_turn: float = math.pi / 4,
        turn: bool = False,
        success_radius: float = 0.25,
        heading_tolerance: float = math.radians(10.0),
        max_episode_steps: int | None = None,
        quality: str = "default",
        render_mode: str | None = None,
        render_scale: int = 4,
        observation_layout: str = "dict",
    ) -> None:
        """Builds the Rust env; arguments as in the class docstring."""
        kwargs = _core_kwargs(
            world, task, action_mode, max_step, max_turn, turn, success_radius, heading_tolerance,
            max_episode_steps, quality,
        )
        self._side_by_side = _layout(observation_layout, kwargs["task"] == "navigation")
        self.render_mode, self.render_scale = _render_args(render_mode, render_scale)
        self._core = _core.CoreEnv(**kwargs)
        self._window: _Window | None = _Window(self.metadata["render_fps"]) if self.render_mode == "human" else None
        self.config: dict[str, Any] = kwargs
        self.observation_layout: str = observation_layout
        self.navigation: bool = self._core.navigation
        self.observation_space, self.action_space = _spaces(
            self._core.frame_shape, self.navigation, self._core.action_dim, self._side_by_side
        )
        self._rust_seeded = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        """Starts an episode: ``(observation, info)``.

        ``options`` may hold ``"pose"`` and (navigation) ``"goal"``, each
        ``[x, y]`` or ``[x, y, yaw]``; an unknown key, a pose outside the area
        or inside an object raises ``ValueError``.
        """
        super().reset(seed=seed)
        pose, goal = _reset_options(options, navigation=self.navigation)
        if seed is not None:
            rust_seed: int | None = seed & _U64
        elif not self._rust_seeded:
            rust_seed = int(self.np_random.integers(0, 1 << 63))
        else:
            rust_seed = None
        try:
            obs, info = self._core.reset(rust_seed, pose, goal)
        finally:
            self._rust_seeded = self._rust_seeded or rust_seed is not None
        if self._window is not None:
            self._window.show(self._core.render(self.render_scale))
        return (_beside(obs, 1) if self._side_by_side else obs), info

    def step(self, action: Any) -> tuple[Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """Applies an action: ``(observation, reward, terminated, truncated, info)``.

        Raises ``RuntimeError`` before the first reset and after the episode
        terminated (call ``reset``).
        """
        obs, reward, terminated, truncated, info = self._core.step(action)
        if self._window is not None:
            self._window.show(self._core.render(self.render_scale))
        return (_beside(obs, 1) if self._side_by_side else obs), reward, terminated, truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        """The ``rgb_array`` frame (see the class docstring); ``None`` in the
        ``human`` mode (whose window is updated by ``reset`` and ``step``)
        and without a render mode."""
        if self.render_mode == "human":
            return None
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                "You can specify the render_mode at initialization, "
                f'e.g. gymnasium.make("{self.spec.id if self.spec else "aifnav/Squares-v0"}", render_mode="rgb_array")'
            )
            return None
        return self._core.render(self.render_scale)

    def render_at(self, pose: Sequence[float] | NDArray[np.floating[Any]]) -> NDArray[np.uint8]:
        """What the camera would see at ``pose`` (``[x, y]`` or ``[x, y, yaw]``)
        without moving the robot, as an observation-shaped uint8 array."""
        return self._core.render_at(pose)

    def close(self) -> None:
        """Closes the ``human`` window, if any (the Rust env is freed with
        the object)."""
        if self._window is not None:
            self._window.close()
        super().close()

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickles the configuration (see the class docstring)."""
        kwargs = dict(
            self.config,
            render_mode=self.render_mode,
            render_scale=self.render_scale,
            observation_layout=self.observation_layout,
        )
        return (_rebuild, (type(self), kwargs, {"spec": self.spec}))


def _beside(obs: dict[str, NDArray[np.uint8]], axis: int) -> NDArray[np.uint8]:
    """The ``side_by_side`` layout: camera and goal frames along ``axis``
    (the width: 1 for a frame, 2 for a batch)."""
    return np.concatenate((obs["image"], obs["goal"]), axis=axis)


def _reset_options(
    options: Mapping[str, Any] | None, *, navigation: bool
) -> tuple[Any, Any]:
    if options is None:
        return None, None
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(str(k) for k in options if k not in RESET_OPTIONS)
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {', '.join(map(repr, unknown))}; "
            f"known options: {', '.join(RESET_OPTIONS)}"
        )
    goal = options.get("goal")
    if goal is not None and not navigation:
        raise ValueError("reset option 'goal' needs a navigation env (e.g. aifnav/SquaresNav-v0)")
    return options.get("pose"), goal


class AifnavVectorEnv(VectorEnv[Obs, NDArray[np.float32], NDArray[Any]]):
    """``num_envs`` :class:`AifnavEnv` stepped in parallel in Rust (rayon).

    Built by ``gymnasium.make_vec(id, num_envs=N,
    vectorization_mode="vector_entry_point")`` (which passes the id's
    ``max_episode_steps=100``), or directly with the arguments of
    :class:`AifnavEnv` plus ``num_envs``.

    - Autoreset: ``AutoresetMode.NEXT_STEP``: the step after a sub-env ends
      ignores its action and returns the first observation of its new
      episode (reward 0, flags false).
    - Seeding: ``reset(seed=s)`` resets sub-env ``i`` with ``s + i``
      (Gymnasium's convention), so the batch equals ``N`` single envs reset
      with those seeds and stepped in turn; autoresets continue each
      sub-env's stream, as ``env.reset()`` does.
    - Outputs: one fresh contiguous array per output and step (observations
      ``(N, 80, 80, 3)`` uint8, or a dict of two in navigation; rewards
      float64; flags bool); infos in Gymnasium's batched form (``key`` ->
      array, ``_key`` -> mask), the same as ``SyncVectorEnv`` builds from the
      single-env infos. The GIL is released while the batch steps.
    - ``reset`` takes no ``options`` (all sub-envs sample their poses).
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        world: WorldArg | None = "squares",
        task: str = "localization",
        action_mode: str = "delta",
        max_step: float = 0.5,
        max_turn: float = math.pi / 4,
        turn: bool = False,
        success_radius: float = 0.25,
        heading_tolerance: float = math.radians(10.0),
        max_episode_steps: int | None = None,
        quality: str = "default",
        render_mode: str | None = None,
        render_scale: int = 4,
        observation_layout: str = "dict",
    ) -> None:
        """Builds the Rust vector env; arguments as in :class:`AifnavEnv`."""
        n = _int_or_none("num_envs", num_envs, 1)
        if n is None or n > _core.MAX_NUM_ENVS:
            raise ValueError(f"num_envs = {num_envs} must be within 1..={_core.MAX_NUM_ENVS}")
        kwargs = _core_kwargs(
            world, task, action_mode, max_step, max_turn, turn, success_radius, heading_tolerance,
            max_episode_steps, quality,
        )
        self._side_by_side = _layout(observation_layout, kwargs["task"] == "navigation")
        self.render_mode, self.render_scale = _render_args(render_mode, render_scale, vector=True)
        self._core = _core.CoreVectorEnv(n, **kwargs)
        self.config: dict[str, Any] = kwargs
        self.observation_layout: str = observation_layout
        self.num_envs = n
        self.navigation: bool = self._core.navigation
        self.single_observation_space, self.single_action_space = _spaces(
            self._core.frame_shape, self.navigation, self._core.action_dim, self._side_by_side
        )
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._rust_seeded = False

    def reset(
        self,
        *,
        seed: int | list[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Obs, dict[str, Any]]:
        """Resets every sub-env: ``(observations, infos)``.

        ``seed`` is an int (sub-env ``i`` gets ``seed + i``), a list of
        consecutive ints ``[s, s + 1, ...]`` (the same), or ``None``.
        """
        if isinstance(seed, (list, tuple)):
            seeds = list(seed)
            if len(seeds) != self.num_envs or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
                raise ValueError(f"seed list must hold num_envs = {self.num_envs} ints, got {seed!r}")
            if any(b - a != 1 for a, b in zip(seeds, seeds[1:])):
                raise ValueError(
                    "the native vector env seeds sub-env i with seed + i: a seed list must be "
                    f"consecutive [s, s + 1, ...], got {seed!r}"
                )
            seed = seeds[0]
        if options:
            raise ValueError(
                f"the native vector env takes no reset options, got {sorted(options)}; "
                "use single envs (vectorization_mode='sync') to fix poses"
            )
        super().reset(seed=seed)
        if seed is not None:
            rust_seed: int | None = seed & _U64
        elif not self._rust_seeded:
            rust_seed = int(self.np_random.integers(0, 1 << 63))
        else:
            rust_seed = None
        try:
            obs, infos = self._core.reset(rust_seed)
        finally:
            self._rust_seeded = self._rust_seeded or rust_seed is not None
        return (_beside(obs, 2) if self._side_by_side else obs), infos

    def step(
        self, actions: Any
    ) -> tuple[Obs, NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Steps every sub-env with its row of ``actions`` (``(num_envs,
        action_dim)``): ``(observations, rewards, terminated, truncated,
        infos)``. A bad batch raises before any sub-env moves."""
        obs, rewards, terminated, truncated, infos = self._core.step(actions)
        return (_beside(obs, 2) if self._side_by_side else obs), rewards, terminated, truncated, infos

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """The ``rgb_array`` frame of every sub-env, or ``None``."""
        if self.render_mode is None:
            return None
        return tuple(self._core.render(self.render_scale))

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (the Rust envs are freed with the object)."""

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickles the configuration, as :class:`AifnavEnv` does."""
        kwargs = dict(
            self.config,
            num_envs=self.num_envs,
            render_mode=self.render_mode,
            render_scale=self.render_scale,
            observation_layout=self.observation_layout,
        )
        return (_rebuild, (type(self), kwargs, {"spec": self.spec}))
