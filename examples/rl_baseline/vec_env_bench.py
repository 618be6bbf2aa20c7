"""``--bench-vec-env``: env steps per second of the two training VecEnvs
(:class:`NativeVecEnv` over the Rust vector env, SB3's ``DummyVecEnv`` over
``gymnasium.make`` envs) with random actions, interleaved best-of-N."""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from .ppo_training import make_vec_env

__all__ = ["bench_vec_envs"]


def bench_vec_envs(num_envs: int, env_kwargs: dict[str, Any], steps: int = 4000, repeats: int = 3) -> dict[str, float]:
    """Best env steps/s (wall) of each VecEnv kind over ``repeats``
    interleaved runs of ``steps`` env steps; prints every run."""
    rng = np.random.default_rng(0)
    batches = max(steps // num_envs, 1)
    best: dict[str, float] = {}
    for rep in range(repeats):
        for kind in ("native", "dummy"):
            venv = make_vec_env(kind, num_envs, env_kwargs)
            venv.seed(rep)
            venv.reset()
            actions = rng.uniform(-1, 1, (batches, num_envs, 2)).astype(np.float32)
            t0, c0 = time.perf_counter(), time.process_time()
            for a in actions:
                venv.step(a)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            venv.close()
            rate = batches * num_envs / wall
            best[kind] = max(best.get(kind, 0.0), rate)
            print(f"{kind:6s} run {rep + 1}: {rate:7.0f} env steps/s wall, {batches * num_envs / cpu:7.0f} per process "
                  f"CPU-s (load {os.getloadavg()[0]:.2f})", flush=True)
    return best
