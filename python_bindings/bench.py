"""Steps per second of the aifnav environments from Python.

Measures, on one world (default ``aifnav/Squares-v0``):

1. the Rust-native step loop (``aifnav._core.bench_rust_steps``: the same
   env, actions and frame copy, no Python at all);
2. the raw binding (``aifnav._core.CoreEnv.step`` in a Python loop);
3. a single env through ``gymnasium.make`` (with its ``TimeLimit``,
   ``OrderEnforcing`` and ``PassiveEnvChecker`` wrappers; target >= 10,000
   steps/s);
4. the native vector env (``gymnasium.make_vec(...,
   vectorization_mode="vector_entry_point")``) for N = 1, 2, 8, 16, in env
   steps per second (N per batch step);

and the per-step overhead of 2. and 3. over 1. Usage::

    python python_bindings/bench.py [--seconds 2] [--env-id aifnav/Squares-v0] [--quality default]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any, Callable

import gymnasium as gym
import numpy as np

import aifnav
from aifnav import _core


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def action_table(n: int = 1000) -> np.ndarray:
    """The action sequence of ``bench_rust_steps``: ``(sin 0.37 t, cos 0.23 t)``."""
    t = np.arange(n, dtype=np.float64)
    return np.stack([np.sin(t * 0.37), np.cos(t * 0.23)], axis=1).astype(np.float32)


def timed(loop: Callable[[int], None], seconds: float) -> float:
    """Runs ``loop(k)`` with growing ``k`` until it takes ``seconds``; returns calls/s."""
    loop(10)  # warm up
    k = 100
    while True:
        t0 = time.perf_counter()
        loop(k)
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return k / dt
        k = int(k * max(2.0, 1.2 * seconds / max(dt, 1e-6)))


def single_loop(env: Any, actions: np.ndarray) -> Callable[[int], None]:
    env.reset(seed=0)

    def loop(k: int) -> None:
        for i in range(k):
            out = env.step(actions[i % len(actions)])
            if out[2] or out[3]:
                env.reset()

    return loop


def core_loop(core: Any, actions: np.ndarray) -> Callable[[int], None]:
    core.reset(0)
    steps = 0

    def loop(k: int) -> None:
        nonlocal steps
        for i in range(k):
            out = core.step(actions[i % len(actions)])
            steps += 1
            if out[2] or out[3] or steps >= 100:
                core.reset()
                steps = 0

    return loop


def vector_loop(envs: Any, actions: np.ndarray) -> Callable[[int], None]:
    n = envs.num_envs
    batches = [np.roll(actions, -j, axis=0)[:n] for j in range(len(actions))]
    envs.reset(seed=0)

    def loop(k: int) -> None:
        for i in range(k):
            envs.step(batches[i % len(batches)])

    return loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    parser.add_argument("--env-id", default="aifnav/Squares-v0")
    parser.add_argument("--quality", default="default", choices=["fast", "default", "reference"])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 2, 8, 16])
    args = parser.parse_args()

    spec = gym.spec(args.env_id)
    world = str(spec.kwargs["world"])
    task = str(spec.kwargs["task"])
    actions = action_table()

    print(f"machine: {os.cpu_count()} CPUs (nproc), {cpu_model()}")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}, "
        f"aifnav {aifnav.__version__}, RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'unset')}"
    )
    print(f"env: {args.env_id} (world {world}, task {task}, quality {args.quality}), {args.seconds:g} s per row")
    print()

    steps = 1000
    while True:
        elapsed = _core.bench_rust_steps(steps, world=world, task=task, quality=args.quality)
        if elapsed >= args.seconds:
            break
        steps = int(steps * max(2.0, 1.2 * args.seconds / max(elapsed, 1e-6)))
    rust = steps / elapsed

    core = _core.CoreEnv(world=world, task=task, quality=args.quality)
    raw = timed(core_loop(core, actions), args.seconds)
    env = gym.make(args.env_id, quality=args.quality)
    made = timed(single_loop(env, actions), args.seconds)

    rows: list[tuple[str, float, str]] = [
        ("Rust-native step loop", rust, ""),
        ("_core.CoreEnv.step (raw binding)", raw, f"+{(1 / raw - 1 / rust) * 1e6:.1f} us/step ({rust / raw - 1:+.0%})"),
        ("gymnasium.make single env", made, f"+{(1 / made - 1 / rust) * 1e6:.1f} us/step ({rust / made - 1:+.0%})"),
    ]
    for n in args.num_envs:
        envs = gym.make_vec(args.env_id, num_envs=n, vectorization_mode="vector_entry_point", quality=args.quality)
        rate = timed(vector_loop(envs, actions), args.seconds) * n
        rows.append((f"native vector env N={n}", rate, f"x{rate / rust:.2f} of Rust-native single"))
        envs.close()

    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  {'steps/s':>10}  overhead / speed-up")
    for name, rate, note in rows:
        print(f"{name:<{width}}  {rate:>10,.0f}  {note}")
    target = "meets" if made >= 10_000 else "misses"
    print(f"\nsingle env through gymnasium.make: {made:,.0f} steps/s ({target} the 10,000 steps/s target)")


if __name__ == "__main__":
    main()
