"""Type stubs of ``aifnav._core``, the compiled (pyo3) half of aifnav.

Use :class:`aifnav.AifnavEnv` / :class:`aifnav.AifnavVectorEnv` (or
``gymnasium.make``); these classes are their Rust engines. Every array
returned is freshly allocated; the GIL is released while Rust steps or
renders.
"""

import os
from collections.abc import Sequence
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

__version__: str
#: Largest ``num_envs`` of :class:`CoreVectorEnv`.
MAX_NUM_ENVS: int
#: Largest ``scale`` of ``render``.
MAX_RENDER_SCALE: int

_Frame = NDArray[np.uint8]
_Obs = Union[_Frame, dict[str, _Frame]]
_PoseLike = Union[Sequence[float], NDArray[Any]]
_ActionLike = Union[Sequence[float], NDArray[Any]]

class InternalError(RuntimeError):
    """A bug in aifnav's Rust code (a panic) surfaced as an exception instead
    of aborting: the env or agent that raised it needs a successful ``reset``
    before its next use."""

def _debug_panic(message: str = ..., guarded: bool = True) -> None:
    """Test hook (not API): panics on purpose. ``guarded=True`` raises
    :class:`InternalError` (the guard every env and agent call runs behind),
    ``guarded=False`` pyo3's ``PanicException`` (a ``BaseException``)."""

def builtin_worlds() -> list[str]:
    """The names of the built-in worlds (``squares``, ``circles``, ``two_walls``,
    ``busy_room``, ``sparse_room``)."""

def bench_rust_steps(
    steps: int,
    world: str = "squares",
    task: str = "localization",
    action_mode: str = "delta",
    quality: str = "default",
    max_episode_steps: int = 100,
    seed: int = 0,
) -> float:
    """Runs ``steps`` steps of a Rust env in a tight Rust loop (GIL released),
    resetting whenever an episode ends, and returns the elapsed seconds."""

class CoreEnv:
    """One Rust environment (the engine of :class:`aifnav.AifnavEnv`).

    ``max_episode_steps=None`` never truncates (Gymnasium's ``TimeLimit`` does
    it); an int truncates after that many steps and, like ``TimeLimit``, also
    flags ``truncated`` when the last step terminates.

    Raises ``ValueError`` (bad value), ``FileNotFoundError`` (missing world
    file), ``OSError`` (unreadable world file).
    """

    def __init__(
        self,
        world: str = "squares",
        task: str = "localization",
        action_mode: str = "delta",
        max_step: float = 0.5,
        max_turn: float = ...,
        turn: bool = False,
        success_radius: float = 0.25,
        heading_tolerance: float = ...,
        max_episode_steps: int | None = None,
        quality: str = "default",
    ) -> None: ...
    @property
    def action_dim(self) -> int:
        """Number of components of an action."""
    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """``(height, width, 3)`` of the camera frames."""
    @property
    def navigation(self) -> bool:
        """Whether this is a navigation env (dict observation with a goal image)."""
    @property
    def world_name(self) -> str:
        """The world's name."""
    @property
    def world_class(self) -> int | None:
        """The world's context class, or ``None``."""
    @property
    def area(self) -> tuple[float, float, float, float]:
        """The robot area ``(x_min, x_max, y_min, y_max)`` in metres."""
    @property
    def start_yaw(self) -> float:
        """Heading of every reset (radians), used when a pose gives no yaw."""
    @property
    def success_radius(self) -> float:
        """The navigation success radius in metres."""
    @property
    def max_episode_steps(self) -> int | None:
        """The env's own truncation length (``None``: never)."""
    def reset(
        self,
        seed: int | None = None,
        pose: _PoseLike | None = None,
        goal: _PoseLike | None = None,
    ) -> tuple[_Obs, dict[str, Any]]:
        """Starts an episode: ``(observation, info)``. ``seed`` reseeds the Rust
        generator, ``None`` continues its stream; ``pose`` / ``goal`` fix the
        start / goal pose (``[x, y]`` or ``[x, y, yaw]``)."""
    def step(self, action: _ActionLike) -> tuple[_Obs, float, bool, bool, dict[str, Any]]:
        """Applies an action (``action_dim`` numbers in ``[-1, 1]``):
        ``(observation, reward, terminated, truncated, info)``. Raises
        ``ValueError``/``TypeError`` on a bad action and ``RuntimeError``
        before a reset or after the episode ended."""
    def render(self, scale: int = 1) -> _Frame:
        """The camera frame (and, in navigation, the goal frame to its right),
        upscaled ``scale`` times (nearest neighbour)."""
    def render_at(self, pose: _PoseLike) -> _Frame:
        """What the camera would see at ``pose`` without moving the robot."""
    def _debug_panic(self) -> None:
        """Test hook (not API): panics inside the guarded env, which raises
        :class:`InternalError` now and on every call until a ``reset``."""

class CoreVectorEnv:
    """``num_envs`` Rust environments stepped in parallel (rayon) with
    next-step autoreset (the engine of :class:`aifnav.AifnavVectorEnv`).
    Sub-env ``i`` is reset with ``seed + i``."""

    def __init__(
        self,
        num_envs: int,
        world: str = "squares",
        task: str = "localization",
        action_mode: str = "delta",
        max_step: float = 0.5,
        max_turn: float = ...,
        turn: bool = False,
        success_radius: float = 0.25,
        heading_tolerance: float = ...,
        max_episode_steps: int | None = None,
        quality: str = "default",
    ) -> None: ...
    @property
    def num_envs(self) -> int:
        """Number of sub-envs."""
    @property
    def action_dim(self) -> int:
        """Number of components of one action."""
    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """``(height, width, 3)`` of one camera frame."""
    @property
    def navigation(self) -> bool:
        """Whether the sub-envs are navigation envs."""
    @property
    def max_episode_steps(self) -> int | None:
        """The sub-envs' own truncation length (``None``: never)."""
    def reset(self, seed: int | None = None) -> tuple[_Obs, dict[str, Any]]:
        """Resets every sub-env: ``(observations, infos)``."""
    def step(
        self, actions: NDArray[Any] | Sequence[Sequence[float]]
    ) -> tuple[_Obs, NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Steps every sub-env with its row of ``actions`` (``(num_envs,
        action_dim)``); the batch is validated before any env moves."""
    def render(self, scale: int = 1) -> list[_Frame]:
        """The frames of every sub-env as :meth:`CoreEnv.render` composes them."""

class Agent:
    """The thesis' free-energy agent (perceptual and active inference, eqs.
    3-7, with context switching by a classifier, eqs. 8-9) on a model bank
    directory written by ``aifnav train`` (``bank.json``, one decoder per
    world, optionally the classifier)."""

    @staticmethod
    def load(path: str | os.PathLike[str], **config: Any) -> Agent:
        """Loads the model bank in ``path`` (a directory such as
        ``runs/quick/models``, which ``./scripts/reproduce.sh`` writes, or its
        ``bank.json``) with the thesis' parameters, overridden by keyword
        arguments: ``sigma_o``, ``sigma_mu``, ``beta``, ``dt``, ``memory``,
        ``action_mode`` = ``"absolute"`` (alias ``"pose"``) | ``"delta"``,
        ``action_bounds``, ``max_delta``, ``initial_context``,
        ``uncertainty``, ``mode`` = ``"thesis"`` | ``"global"``, and the
        global mode's settings as keywords too (``hypotheses``, ``seed``,
        ``goal_steps``, ``max_move_m``, ``settle_steps``, ``arrive_m``,
        ``lm_steps_per_frame``, ``jacobian`` = ``"auto"`` | ``"f32"``,
        ``lm``, ``resample``) or as a ``global`` dict:
        ``Agent.load("runs/quick/models", mode="global", hypotheses=16)``;
        ``hypothesis_temperature`` and ``hypothesis_filter`` (a dict
        ``{"memory": 0.5, "motion_sd_m": 0.15, "motion_sd_rad": 0.1,
        "uniform_share": 0.01}``: the weights as a filter over steps); ``context`` = ``"auto"`` (the vote in the thesis
        mode, the evidence filter in the global mode when the bank's
        calibrations have their fit statistics) | ``"vote"`` |
        ``"evidence"`` or a dict (``{"rule": "evidence", "hazard": 0.01,
        "unknown": True, "evidence": True, "classifier": True,
        "unknown_z": 6.0}``), ``classifier_temperature``; ``policy`` =
        ``"auto"`` (the mode's own) | ``"expected_free_energy"`` (global mode,
        ``action_mode="delta"``: the move of least expected free energy, risk
        plus ambiguity, over the hypotheses' weights) or a dict
        (``{"rule": "expected_free_energy", "horizon": 2, "beam": 3,
        "candidates": [[dx, dy], ...], "step_m": 0.5, "min_weight": 1e-3,
        "merge_m": 0.05, "preference_precision": 1.0}``; ``horizon`` 1-3, an
        empty or non-finite candidate set is a ``ValueError``), or
        ``{"rule": "scripted_moves", "moves": [[dx, dy], ...]}`` (cycled,
        blind to the frames). The calibrations
        the reproduction writes beside the bank (``calibration-<world>.json``,
        ``calibration-classifier.json``) are used when fitted on these
        models. Under the evidence filter the step dict's ``context`` has
        ``evidence``: ``posterior`` (contexts, then ``unknown``),
        ``log_evidence``, ``mse``, ``unknown``, ``best_known``. Raises ``FileNotFoundError`` (no directory, no
        ``bank.json``, a missing model file), ``ValueError`` (corrupt files, a
        file other than ``bank.json``, unknown or out-of-range parameters) or
        ``TypeError`` (a parameter of the wrong type)."""
    @property
    def worlds(self) -> list[str]:
        """The worlds of the decoders, index = context class."""
    @property
    def has_classifier(self) -> bool:
        """Whether the bank has a context classifier."""
    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """``(height, width, 3)`` of the observations the decoders predict."""
    @property
    def area(self) -> tuple[float, float, float, float]:
        """The area beliefs are normalised over, ``(x_min, x_max, y_min, y_max)``."""
    @property
    def pose_dim(self) -> int:
        """2 (``x, y``) or, on a bank of a world that samples the heading (the
        rooms), 3 (``x, y, heading``): the length of every pose the agent
        takes and gives."""
    @property
    def belief(self) -> tuple[float, ...]:
        """The reported belief ``(x, y)`` in metres, or ``(x, y, heading)``."""
    def reset(self, belief: _PoseLike | Sequence[_PoseLike], action: _PoseLike | None = None) -> None:
        """Starts a run with the belief (and action) at ``[x, y]`` metres
        (``[x, y, heading]`` for a heading agent), or with several hypotheses
        ``[[x, y], ...]``; empties the context memory.
        In the global mode a single ``[x, y]`` without ``action`` starts the K
        hypotheses from the seeded cover of the area (the action at ``[x, y]``)."""
    def step(
        self,
        obs: _Frame | dict[str, _Frame],
        goal: _Frame | None = None,
        truth: _PoseLike | None = None,
    ) -> dict[str, Any]:
        """One step on a camera frame (or a navigation observation dict, whose
        ``"goal"`` is used when ``goal`` is not given): a dict with ``step``,
        ``belief``, ``belief_m``, ``free_energy``, ``mse``, ``goal_mse``,
        ``pose_error_m``, ``action``, ``env_action`` (absolute actions as an
        env's ``[-1, 1]`` action in ``action_mode="absolute"``, the heading as
        ``h / pi``; else ``None``), ``context``,
        ``hypotheses`` (each with ``prior``/``prior_m``, the belief its
        prediction was made at, ``belief``/``belief_m``, ``free_energy``,
        ``mse``, ``finite``, ``resampled`` and, in the global mode,
        ``weight``: its likelihood under the calibrated noise model,
        normalised over the hypotheses), ``hypothesis_entropy`` (global mode:
        the entropy of those weights, nats), ``health``; under the
        expected-free-energy policy ``efe``: ``candidates`` (each ``move_m``,
        ``risk``, ``ambiguity`` (minus the expected information gain, nats),
        ``g`` = risk + ambiguity, ``plan_g`` (the best summed G of the
        searched sequences starting with it, horizon > 1)), ``chosen``,
        ``horizon``, ``modes``."""
    def predict(self, pose: _PoseLike, context: int | None = None) -> _Frame:
        """What a decoder expects to see at ``pose`` (``[x, y]`` metres, or
        ``[x, y, heading]``): an ``(h, w, 3)`` uint8 frame like an
        observation. ``context`` is the decoder's class (default: the last
        step's context). Raises ``ValueError`` on a pose of the wrong length
        or non-finite, or a context the bank lacks."""

def rollout(agent: Agent, env: CoreEnv, steps: int) -> list[dict[str, Any]]:
    """The Rust rollout of ``agent`` in the core env ``env`` for at most
    ``steps`` steps; see :func:`aifnav.rollout`."""

def write_untrained_bank(
    path: str | os.PathLike[str], worlds: Sequence[str], classifier: bool = True, seed: int = 0
) -> None:
    """Writes a model bank of untrained (random, seeded) models for ``worlds``
    into ``path``; for tests and demos of the loading path only."""

def train_decoder(
    world: str,
    out: str | os.PathLike[str],
    profile: str = "accurate",
    seed: int = 0,
    class_index: int | None = None,
    epochs: int | None = None,
    quality: str = "default",
) -> dict[str, Any]:
    """Trains one world's decoder with a training profile (``"thesis"``,
    ``"quick"``, ``"accurate"``, ``"tiny"``; ``epochs`` overrides its decoder
    epochs), the
    loop of ``aifnav train``, GIL released, and writes its checkpoint
    (``decoder-<world>.safetensors``/``.json``) and per-epoch log into the
    directory ``out``. Its class (bank slot) is ``class_index``, else the
    world file's, else 0. Returns the summary: ``world``, ``class``,
    ``stem``, ``epochs``, ``train_samples``, ``val_samples``,
    ``final_train_loss``, ``final_val_loss``, ``seconds`` and
    ``views_warning`` (the warning, also issued as a ``UserWarning``, of a
    world some of whose sampled views show nothing of it; else ``None``).
    Raises ``ValueError`` (unknown profile, ``epochs`` 0, bad quality, a
    world most of whose sampled views show nothing of it: refused before
    training, as by ``aifnav train``) or ``FileNotFoundError`` (no such
    world file)."""

def train_classifier(
    worlds: Sequence[str],
    classes: Sequence[int],
    out: str | os.PathLike[str],
    profile: str = "accurate",
    seed: int = 0,
    quality: str = "default",
) -> dict[str, Any]:
    """Trains the context classifier of ``worlds`` (world ``i`` as class
    ``classes[i]``: together ``0..N-1``, the bank slots of their decoders)
    with a profile's classifier recipe on the frames its decoders train on
    (each world's dataset by ``seed``), the loop of ``aifnav train
    --classifier yes``, GIL released; writes ``classifier.safetensors`` /
    ``.json`` and ``classifier.csv`` into ``out``. Returns the summary of
    :func:`train_decoder` with ``worlds`` (class order), ``stem`` and
    ``val_accuracy``. Raises ``ValueError`` (fewer than 2 worlds, classes not
    one of ``0..N-1`` per world, unknown profile, bad quality, a world most of
    whose views show nothing of it) or ``FileNotFoundError``."""

def assemble_bank(
    out: str | os.PathLike[str],
    decoders: Sequence[str | os.PathLike[str]],
    classifier: str | os.PathLike[str] | None = None,
) -> None:
    """Writes the model bank ``out`` (``bank.json`` and the models) from
    checkpoints trained apart: the decoders (their stems), each in its
    world's class slot, and optionally the classifier of
    :func:`train_classifier` (its stem), whose classes must be the decoders'
    worlds in class order. Raises ``FileNotFoundError`` (missing checkpoint)
    or ``ValueError`` (corrupt checkpoint, two decoders of one class, an
    empty slot below the highest, mixed pose dimensions, a classifier of
    other worlds)."""
