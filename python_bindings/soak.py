"""Soak runs through Python: the env via ``gymnasium.make`` and the agent loop
via ``aifnav.Agent``, sampling the resident memory (``VmRSS`` of
``/proc/self/status``) and the throughput every interval.

Prints a table, optionally writes it as CSV, and ends with ``key: value``
lines (``rss_start_mib``, ``rss_end_mib``, ``steps_per_s_first``,
``steps_per_s_last``, ...), like ``aifnav soak``. ``--digest`` also prints a
hash of every observation, pose, reward (and belief) of the run; the
determinism tests compare it across processes and ``RAYON_NUM_THREADS``.
Usage::

    python python_bindings/soak.py env   [--steps 1000000] [--env-id aifnav/SquaresNav-v0] [--csv runs/soak/env_py.csv]
    python python_bindings/soak.py env   --vector 4   # gymnasium.make_vec(..., "vector_entry_point")
    python python_bindings/soak.py agent [--steps 100000] [--models runs/quick/models]
    python python_bindings/soak.py agent --mode global --hypotheses 32   # the global multi-hypothesis mode
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import math
import os
import platform
import time
from typing import Any, TextIO

import gymnasium as gym
import numpy as np

import aifnav


def rss_mib() -> float:
    """Resident set size of this process in MiB (NaN off Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


class Sampler:
    """Takes a sample every ``interval`` steps, prints it and appends it to the CSV."""

    def __init__(self, what: str, total: int, interval: int, csv_path: str | None) -> None:
        self.total, self.interval = total, interval
        #: (step, elapsed_s, steps_per_s, cpu_s, steps_per_cpu_s, rss_mib)
        self.samples: list[tuple[int, float, float, float, float, float]] = []
        self._file: TextIO | None = None
        self._csv: Any = None
        if csv_path:
            os.makedirs(os.path.dirname(csv_path) or ".", exist_ok=True)
            self._file = open(csv_path, "w", newline="")
            self._csv = csv.writer(self._file)
            self._csv.writerow(["step", "elapsed_s", "steps_per_s", "cpu_s", "steps_per_cpu_s", "rss_mib"])
        print(f"machine: {os.cpu_count()} cores (os.cpu_count), {cpu_model()}")
        print(f"soak {what}: {total} steps, RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'unset')}")
        print(f"{'step':>10} {'elapsed_s':>10} {'steps_per_s':>12} {'cpu_s':>9} {'steps_per_cpu_s':>16} {'rss_mib':>9}")
        self.t0 = self.last_t = time.perf_counter()
        self.last_cpu = time.process_time()
        self.last_step = 0
        self.record(0)

    def record(self, step: int) -> None:
        now, cpu = time.perf_counter(), time.process_time()

        def rate(dt: float) -> float:
            return (step - self.last_step) / dt if step > self.last_step and dt > 0 else math.nan

        row = (step, now - self.t0, rate(now - self.last_t), cpu, rate(cpu - self.last_cpu), rss_mib())
        print(f"{row[0]:>10} {row[1]:>10.1f} {row[2]:>12.1f} {row[3]:>9.1f} {row[4]:>16.1f} {row[5]:>9.1f}", flush=True)
        if self._csv is not None and self._file is not None:
            self._csv.writerow([row[0], *(f"{v:.3f}" for v in row[1:])])
            self._file.flush()
        self.samples.append(row)
        self.last_step, self.last_t, self.last_cpu = step, now, cpu

    def tick(self, step: int) -> None:
        """Call after every step (``step`` counts from 1)."""
        if step % self.interval == 0 or step == self.total:
            self.record(step)

    def finish(self, digest: Any | None) -> None:
        first, last = self.samples[0], self.samples[-1]
        print(f"steps: {last[0]}")
        print(f"seconds: {last[1]:.1f}")
        print(f"cpu_seconds: {last[3] - first[3]:.1f}")
        print(f"steps_per_s_mean: {last[0] / last[1]:.1f}")
        print(f"rss_start_mib: {first[5]:.1f}")
        print(f"rss_end_mib: {last[5]:.1f}")
        print(f"rss_max_mib: {max(s[5] for s in self.samples):.1f}")
        if len(self.samples) > 1:
            print(f"steps_per_s_first: {self.samples[1][2]:.1f}")
            print(f"steps_per_s_last: {last[2]:.1f}")
            print(f"steps_per_cpu_s_first: {self.samples[1][4]:.1f}")
            print(f"steps_per_cpu_s_last: {last[4]:.1f}")
        if digest is not None:
            print(f"digest: {digest.hexdigest()}")
        if self._file is not None:
            self._file.close()


def action_table(seed: int, dim: int, n: int = 4096) -> np.ndarray:
    """Seeded uniform ``[-1, 1]`` actions, cycled through by the env soak."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, dim)).astype(np.float32)


def feed(digest: Any, *arrays: Any) -> None:
    for a in arrays:
        digest.update(np.ascontiguousarray(a).tobytes())


def soak_env(args: argparse.Namespace) -> None:
    env = gym.make(args.env_id)
    digest = hashlib.blake2b(digest_size=16) if args.digest else None
    table = action_table(args.seed, gym.spaces.flatdim(env.action_space))
    obs, info = env.reset(seed=args.seed)
    sampler = Sampler(f"env (gymnasium.make({args.env_id!r}))", args.steps, args.interval, args.csv)
    for step in range(1, args.steps + 1):
        obs, reward, terminated, truncated, info = env.step(table[step % len(table)])
        if digest is not None:
            feed(digest, obs["image"] if isinstance(obs, dict) else obs, info["pose"], np.float64(reward))
            digest.update(bytes([terminated, truncated]))
        if terminated or truncated:
            obs, info = env.reset()
            if digest is not None:
                feed(digest, *(obs.values() if isinstance(obs, dict) else [obs]))
        sampler.tick(step)
    sampler.finish(digest)


def soak_vector(args: argparse.Namespace) -> None:
    n = args.vector
    envs = gym.make_vec(args.env_id, num_envs=n, vectorization_mode="vector_entry_point")
    digest = hashlib.blake2b(digest_size=16) if args.digest else None
    table = action_table(args.seed, n * gym.spaces.flatdim(envs.single_action_space))
    envs.reset(seed=args.seed)
    sampler = Sampler(f"env (gymnasium.make_vec({args.env_id!r}, {n}))", args.steps, args.interval, args.csv)
    done, batch = 0, 0
    while done < args.steps:
        obs, reward, terminated, truncated, info = envs.step(table[batch % len(table)].reshape(n, -1))
        batch += 1
        if digest is not None:
            feed(digest, *(obs.values() if isinstance(obs, dict) else [obs]), info["pose"], reward, terminated, truncated)
        nxt = min(done + n, args.steps)
        if nxt // args.interval > done // args.interval or nxt == args.steps:
            sampler.record(nxt)
        done = nxt
    sampler.finish(digest)


def soak_agent(args: argparse.Namespace) -> None:
    config: dict[str, Any] = {}
    if args.mode == "global":
        config = {"mode": "global", "global": {"hypotheses": args.hypotheses}}
    agent = aifnav.Agent.load(args.models, **config)
    env = gym.make(args.env_id, action_mode="absolute")
    digest = hashlib.blake2b(digest_size=16) if args.digest else None
    nonfinite = episodes = 0

    def start(seed: int | None) -> Any:
        obs, info = env.reset(seed=seed)
        agent.reset(info["pose"][:2])
        return obs

    obs = start(args.seed)
    sampler = Sampler(f"agent (aifnav.Agent on {args.models})", args.steps, args.interval, args.csv)
    for step in range(1, args.steps + 1):
        rec = agent.step(obs)
        health = rec["health"]
        if health["nonfinite_action"] or health["nonfinite_classifier"] or health["nonfinite_hypotheses"]:
            nonfinite += 1
        action = rec["env_action"]
        if action is None:
            raise RuntimeError("the agent returned no env action (needs action_mode='absolute')")
        obs, reward, terminated, truncated, info = env.step(action)
        if digest is not None:
            feed(digest, np.asarray(rec["belief_m"], np.float64), np.asarray([rec["mse"], rec["free_energy"]["total"]], np.float64), action, info["pose"], np.float64(reward), obs["image"])
            # global mode: every hypothesis and the Laplace covariance too
            for h in rec["hypotheses"]:
                feed(digest, np.asarray(h["belief_m"], np.float64))
            if rec["covariance_m"] is not None:
                feed(digest, np.asarray(rec["covariance_m"], np.float64))
        if terminated or truncated:
            episodes += 1
            obs = start(None)
        sampler.tick(step)
    print(f"episodes: {episodes}")
    print(f"nonfinite_steps: {nonfinite}")
    sampler.finish(digest)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["env", "agent"])
    p.add_argument("--steps", type=int, default=1_000_000, help="env steps in total (default 1,000,000)")
    p.add_argument("--interval", type=int, default=None, help="steps between samples (default steps / 20)")
    p.add_argument("--env-id", default="aifnav/SquaresNav-v0")
    p.add_argument("--vector", type=int, default=0, help="env: N >= 1 steps gymnasium.make_vec with N sub-envs")
    p.add_argument("--models", default="runs/quick/models", help="agent: model bank directory")
    p.add_argument("--mode", choices=["thesis", "global"], default="thesis", help="agent: inference mode")
    p.add_argument("--hypotheses", type=int, default=32, help="agent, global mode: hypotheses K")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--csv", default=None, help="also write the samples to this CSV")
    p.add_argument("--digest", action="store_true", help="print a hash of every observation, pose, reward, belief")
    args = p.parse_args()
    if args.steps < 1 or args.vector < 0 or (args.interval is not None and args.interval < 1):
        p.error("--steps and --interval must be >= 1, --vector >= 0")
    args.interval = args.interval or max(args.steps // 20, 1)
    if args.what == "agent":
        soak_agent(args)
    elif args.vector:
        soak_vector(args)
    else:
        soak_env(args)


if __name__ == "__main__":
    main()
