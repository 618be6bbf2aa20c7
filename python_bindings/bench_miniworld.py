"""Env steps per second of aifnav's envs against MiniWorld's OneRoom at 80 x 80,
through ``gymnasium.make`` in one process, side by side, best of the rounds;
and of aifnav's native vector env of 8 (``gymnasium.make_vec``), the way RL
trainers step it.

    pip install miniworld            # in a venv of its own, beside aifnav
    xvfb-run -a env LP_NUM_THREADS=1 RAYON_NUM_THREADS=1 taskset -c 1 python python_bindings/bench_miniworld.py

MiniWorld renders with OpenGL (pyglet): without a GPU, Mesa's llvmpipe under
Xvfb, held to one thread by ``LP_NUM_THREADS=1`` so that both sides get one
core. Random actions, drawn from each env's action space before the clock
starts (a policy's work, not the env's: gymnasium's ``Box.sample`` of
aifnav's actions costs about as much as an aifnav step, ``Discrete.sample``
of MiniWorld's a tenth of that); an episode that ends is reset (the
reset counts in the time, not as a step). Prints a markdown table and the
ratio of each aifnav row to MiniWorld's.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym


def rate(make: Callable[[], gym.Env[Any, Any]], steps: int, seed: int) -> float:
    """Env steps per second of ``steps`` random steps."""
    env = make()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - t0
    env.close()
    return steps / elapsed


def vector_rate(env_id: str, num_envs: int, steps: int, seed: int) -> float:
    """Env steps per second of aifnav's native vector env (``num_envs`` envs
    stepped in Rust, one batch per call; episodes reset themselves)."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    batches = max(1, steps // num_envs)
    actions = [env.action_space.sample() for _ in range(batches)]
    t0 = time.perf_counter()
    for action in actions:
        env.step(action)
    elapsed = time.perf_counter() - t0
    env.close()
    return batches * num_envs / elapsed


def main() -> None:
    """Runs the bench and prints the table."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--rounds", type=int, default=3)
    a = p.parse_args()
    import aifnav  # noqa: F401  (registers the ids)
    import miniworld  # noqa: F401  (registers MiniWorld's ids)

    makers: dict[str, Callable[[], gym.Env[Any, Any]]] = {
        "aifnav/Squares-v0 (80 x 80, default quality)": lambda: gym.make("aifnav/Squares-v0"),
        "aifnav/BusyRoom-v0 (80 x 80, driving)": lambda: gym.make("aifnav/BusyRoom-v0"),
        "MiniWorld-OneRoom-v0 (80 x 80)": lambda: gym.make("MiniWorld-OneRoom-v0", obs_width=80, obs_height=80),
    }
    best = {name: max(rate(make, a.steps, seed) for seed in range(a.rounds)) for name, make in makers.items()}
    best["aifnav/Squares-v0, native vector env of 8 (80 x 80, default quality)"] = max(
        vector_rate("aifnav/Squares-v0", 8, a.steps, seed) for seed in range(a.rounds)
    )
    anchor = best["MiniWorld-OneRoom-v0 (80 x 80)"]
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               platform.processor())
    print(f"CPU: {cpu}; affinity {sorted(os.sched_getaffinity(0))}; LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}")
    print(f"{a.steps} random steps per round, best of {a.rounds}\n")
    print("| env | env steps/s | vs MiniWorld OneRoom |\n| --- | --- | --- |")
    for name, r in best.items():
        print(f"| {name} | {r:,.0f} | {r / anchor:.1f}x |")


if __name__ == "__main__":
    main()
