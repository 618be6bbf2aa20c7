"""PPO (stable-baselines3, ``MultiInputPolicy``) on the native vector env,
with checkpoints, a progress bar and an evaluation learning curve."""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from .evaluation import Evaluation, evaluate
from .pairs import ENV_ID, Pair
from .policies import SB3Policy
from .privileged import PrivilegedPose, PrivilegedPosePolicy
from .sb3_vec_env import NativeVecEnv

__all__ = ["PPOSettings", "PPOTraining", "make_vec_env", "train_ppo"]


@dataclass(frozen=True)
class PPOSettings:
    """PPO's budget and hyperparameters (SB3 defaults except where a
    2-core CPU budget needs smaller rollouts and fewer epochs)."""

    steps: int
    num_envs: int = 8
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 4
    learning_rate: float = 3e-4
    gamma: float = 0.99
    seed: int = 0
    #: Env steps between learning-curve evaluations (on the fixed pairs).
    eval_every: int = 10_000
    #: Env steps between checkpoints.
    checkpoint_every: int = 25_000
    #: ``native`` (:class:`NativeVecEnv`) or ``dummy`` (SB3's DummyVecEnv
    #: over ``gymnasium.make`` envs, exact same-step autoreset).
    vec_env: str = "native"
    #: ``image`` (the camera and goal frames, ``MultiInputPolicy``) or
    #: ``pose`` (the privileged true and goal poses, ``MlpPolicy``, over
    #: SB3's DummyVecEnv of :class:`PrivilegedPose` envs).
    observation: str = "image"
    #: torch threads of the training.
    torch_threads: int = 1


@dataclass
class PPOTraining:
    """What training measured."""

    model: Any
    #: Wall time of ``learn`` minus the learning-curve evaluations, seconds.
    seconds: float
    #: Env steps of training (SB3's ``num_timesteps``).
    env_steps: int
    #: Of these, native autoreset steps whose action was ignored.
    autoreset_steps: int
    #: ``(env_steps, training wall seconds, training CPU seconds,
    #: Evaluation)`` per learning-curve point (the last one is the final
    #: model); the seconds exclude the evaluations. The CPU seconds are this
    #: process's, all its threads (torch's and the env's) summed.
    curve: list[tuple[int, float, float, Evaluation]] = field(default_factory=list)
    #: Wall time of the learning-curve evaluations, seconds.
    curve_seconds: float = 0.0
    #: CPU time of the learning-curve evaluations, seconds.
    curve_cpu_seconds: float = 0.0


def make_vec_env(kind: str, num_envs: int, env_kwargs: dict[str, Any], observation: str = "image") -> VecEnv:
    """The training VecEnv (see :class:`PPOSettings.vec_env` and ``observation``)."""
    import gymnasium as gym

    if observation == "pose":
        return DummyVecEnv([lambda: PrivilegedPose(gym.make(ENV_ID, **env_kwargs)) for _ in range(num_envs)])
    if observation != "image":
        raise ValueError(f"observation = {observation!r}: expected 'image' or 'pose'")
    if kind == "native":
        return NativeVecEnv(num_envs, world="squares", **env_kwargs)
    if kind == "dummy":
        return DummyVecEnv([lambda: gym.make(ENV_ID, **env_kwargs) for _ in range(num_envs)])
    raise ValueError(f"vec_env = {kind!r}: expected 'native' or 'dummy'")


class _LearningCurve(BaseCallback):
    """Evaluates the deterministic policy on the pairs at the start, at the
    first rollout start after every ``every`` env steps (the policy has then
    been updated on all the steps so far) and at the end."""

    def __init__(self, pairs: list[Pair], env_kwargs: dict[str, Any], every: int, out: PPOTraining,
                 observation: str, name: str, on_point: Callable[[Any, PPOTraining], None] | None) -> None:
        super().__init__()
        self.pairs, self.env_kwargs, self.every, self.out = pairs, env_kwargs, every, out
        self.observation, self.name, self.on_point = observation, name, on_point
        self._next = 0
        self._t0, self._c0 = time.perf_counter(), time.process_time()

    def _evaluate(self) -> None:
        t0, c0 = time.perf_counter(), time.process_time()
        ev = evaluate(self.name, policy_of(self.model, self.observation), self.pairs, self.env_kwargs)
        point = (self.num_timesteps, t0 - self._t0 - self.out.curve_seconds,
                 c0 - self._c0 - self.out.curve_cpu_seconds, ev)
        self.out.curve_seconds += time.perf_counter() - t0
        self.out.curve_cpu_seconds += time.process_time() - c0
        if self.out.curve and self.out.curve[-1][0] == self.num_timesteps:
            self.out.curve[-1] = point
        else:
            self.out.curve.append(point)
        if self.on_point is not None:
            t1, c1 = time.perf_counter(), time.process_time()
            self.on_point(self.model, self.out)
            self.out.curve_seconds += time.perf_counter() - t1
            self.out.curve_cpu_seconds += time.process_time() - c1
        self._next = self.num_timesteps + self.every

    def _on_training_start(self) -> None:
        self._t0, self._c0 = time.perf_counter(), time.process_time()
        self._evaluate()

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self._next:
            self._evaluate()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._evaluate()


class _TextProgress(BaseCallback):
    """A progress line every 5% (when tqdm or rich is missing)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total, self._next, self._t0 = total, 0, 0.0

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            rate = self.num_timesteps / max(time.perf_counter() - self._t0, 1e-9)
            print(f"PPO {self.num_timesteps}/{self.total} env steps ({rate:.0f}/s)", flush=True)
            self._next += max(self.total // 20, 1)
        return True


def _has_progress_bar() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))


def policy_of(model: Any, observation: str) -> Any:
    """The evaluation policy of a model trained on ``observation``."""
    if observation == "pose":
        import gymnasium as gym

        env = gym.make(ENV_ID)
        area = env.unwrapped._core.area  # type: ignore[attr-defined]
        env.close()
        return PrivilegedPosePolicy(model, area)
    return SB3Policy(model)


def train_ppo(
    settings: PPOSettings,
    pairs: list[Pair],
    env_kwargs: dict[str, Any],
    out_dir: Path,
    progress: bool = True,
    resume: Path | None = None,
    name: str = "PPO",
    on_point: Callable[[Any, PPOTraining], None] | None = None,
) -> PPOTraining:
    """Trains PPO for ``settings.steps`` env steps (with ``resume``, a saved
    model, that many more, with the model's own hyperparameters);
    checkpoints go to ``out_dir/checkpoints``, the final model to
    ``out_dir/ppo_final.zip``. ``on_point(model, training)`` runs after each
    learning-curve point (the caller saves what a resume needs there); its
    time counts with the evaluations', not as training."""
    torch.set_num_threads(settings.torch_threads)
    venv = make_vec_env(settings.vec_env, settings.num_envs, env_kwargs, settings.observation)
    # A resumed run draws other training episodes than the run it extends.
    venv.seed(settings.seed + (1_000 if resume is not None else 0))
    if resume is not None:
        model = PPO.load(resume, env=VecMonitor(venv), device="cpu")
    else:
        model = PPO(
            "MlpPolicy" if settings.observation == "pose" else "MultiInputPolicy",
            VecMonitor(venv),
            n_steps=settings.n_steps,
            batch_size=settings.batch_size,
            n_epochs=settings.n_epochs,
            learning_rate=settings.learning_rate,
            gamma=settings.gamma,
            seed=settings.seed,
            device="cpu",
            verbose=0,
        )
    result = PPOTraining(model=model, seconds=0.0, env_steps=0, autoreset_steps=0)
    callbacks: list[BaseCallback] = [
        CheckpointCallback(
            save_freq=max(settings.checkpoint_every // settings.num_envs, 1),
            save_path=str(out_dir / "checkpoints"),
            name_prefix="ppo",
        ),
        _LearningCurve(pairs, env_kwargs, settings.eval_every, result, settings.observation, name, on_point),
    ]
    bar = progress and _has_progress_bar()
    if progress and not bar:
        callbacks.append(_TextProgress(settings.steps))
    t0 = time.perf_counter()
    model.learn(total_timesteps=settings.steps, callback=CallbackList(callbacks), progress_bar=bar,
                reset_num_timesteps=resume is None)
    result.seconds = time.perf_counter() - t0 - result.curve_seconds
    result.env_steps = int(model.num_timesteps)
    result.autoreset_steps = getattr(venv, "autoreset_steps", 0)
    model.save(out_dir / "ppo_final.zip")
    venv.close()
    return result
