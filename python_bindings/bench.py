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

    python python_bindings/bench.py [--seconds 2] [--repeats 3] [--env-id aifnav/Squares-v0] [--quality default]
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
    """The action sequence of ``bench_rust_steps``: ``(sin 0.37 t, cos 0.23 t)``, t < n."""
    t = np.arange(n, dtype=np.float64)
    return np.stack([np.sin(t * 0.37), np.cos(t * 0.23)], axis=1).astype(np.float32)


Rate = tuple[float, float]


def timed(loop: Callable[[int], None], seconds: float) -> Rate:
    """Runs ``loop(k)`` with growing ``k`` until it takes ``seconds``; returns
    calls per second of wall time and of this process's CPU time."""
    loop(10)  # warm up
    k = 100
    while True:
        t0, c0 = time.perf_counter(), time.process_time()
        loop(k)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        if dt >= seconds:
            return k / dt, k / max(dc, 1e-9)
        k = int(k * max(2.0, 1.2 * seconds / max(dt, 1e-6)))


def best(a: Rate, b: Rate) -> Rate:
    return max(a[0], b[0]), max(a[1], b[1])


def single_loop(env: Any, actions: np.ndarray) -> Callable[[int], None]:
    """Steps with ``actions[t % len]`` (t counted across calls, as in the Rust loop)."""
    env.reset(seed=0)
    t = 0

    def loop(k: int) -> None:
        nonlocal t
        for _ in range(k):
            out = env.step(actions[t % len(actions)])
            t += 1
            if out[2] or out[3]:
                env.reset()

    return loop


def core_loop(core: Any, actions: np.ndarray) -> Callable[[int], None]:
    """:func:`single_loop` on the raw binding (episodes of 100 steps)."""
    core.reset(0)
    t = 0

    def loop(k: int) -> None:
        nonlocal t
        for _ in range(k):
            out = core.step(actions[t % len(actions)])
            t += 1
            if out[2] or out[3]:
                core.reset()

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
    parser.add_argument(
        "--repeats", type=int, default=3, help="interleaved repetitions; the best of each is reported"
    )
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
    print(
        f"env: {args.env_id} (world {world}, task {task}, quality {args.quality}), "
        f"best of {args.repeats} x {args.seconds:g} s per row; load average {os.getloadavg()[0]:.2f} at start"
    )
    print()

    def rust_rate() -> Rate:
        steps = 1000
        while True:
            c0 = time.process_time()
            elapsed = _core.bench_rust_steps(steps, world=world, task=task, quality=args.quality)
            cpu = time.process_time() - c0
            if elapsed >= args.seconds:
                return steps / elapsed, steps / max(cpu, 1e-9)
            steps = int(steps * max(2.0, 1.2 * args.seconds / max(elapsed, 1e-6)))

    core = _core.CoreEnv(world=world, task=task, quality=args.quality, max_episode_steps=100)
    env = gym.make(args.env_id, quality=args.quality)
    # Interleaved and best-of-N: the machine is shared, so the best run is the
    # one least disturbed by other processes.
    rust = raw = made = (0.0, 0.0)
    raw_loop, made_loop = core_loop(core, actions), single_loop(env, actions)
    for _ in range(args.repeats):
        rust = best(rust, rust_rate())
        raw = best(raw, timed(raw_loop, args.seconds))
        made = best(made, timed(made_loop, args.seconds))

    def overhead(r: Rate) -> str:
        return (
            f"+{(1 / r[0] - 1 / rust[0]) * 1e6:.1f} us/step wall, "
            f"+{(1 / r[1] - 1 / rust[1]) * 1e6:.1f} us/step CPU ({rust[1] / r[1] - 1:+.0%})"
        )

    rows: list[tuple[str, Rate, str]] = [
        ("Rust-native step loop", rust, ""),
        ("_core.CoreEnv.step (raw binding)", raw, overhead(raw)),
        ("gymnasium.make single env", made, overhead(made)),
    ]
    for n in args.num_envs:
        envs = gym.make_vec(args.env_id, num_envs=n, vectorization_mode="vector_entry_point", quality=args.quality)
        loop = vector_loop(envs, actions)
        rate: Rate = (0.0, 0.0)
        for _ in range(args.repeats):
            rate = best(rate, timed(loop, args.seconds))
        rate = (rate[0] * n, rate[1] * n)
        rows.append((f"native vector env N={n}", rate, f"x{rate[0] / rust[0]:.2f} of Rust-native single (wall)"))
        envs.close()

    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  {'steps/s wall':>12}  {'steps/CPU-s':>11}  overhead vs Rust-native / speed-up")
    for name, (wall, cpu), note in rows:
        print(f"{name:<{width}}  {wall:>12,.0f}  {cpu:>11,.0f}  {note}")
    target = "meets" if made[0] >= 10_000 else "misses"
    print(f"\nsingle env through gymnasium.make: {made[0]:,.0f} steps/s wall ({target} the 10,000 steps/s target)")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (2 cores shared with other work: wall rates vary)")


if __name__ == "__main__":
    main()
