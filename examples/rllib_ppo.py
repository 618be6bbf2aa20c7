"""PPO on RLlib (current API stack) for an aifnav env: train with a learning
curve and checkpoints, resume, or measure the env runners' sampling rate.

    python examples/rllib_ppo.py --steps 200000 --out runs/rllib-ppo
    python examples/rllib_ppo.py --steps 200000 --out runs/rllib-ppo --resume   # continue from its checkpoint
    python examples/rllib_ppo.py --bench-sampling --out runs/rllib-sampling      # env steps/s, 1 and 2 runners
    python examples/rllib_ppo.py --address auto ...                              # join a running cluster

Writes into ``--out``: ``learning_curve.csv`` (one row per training
iteration: env steps, wall seconds, RLlib's mean episode return and length
over the iteration's finished episodes), ``checkpoint/`` (the algorithm,
saved every ``--checkpoint-every`` iterations and at the end) and
``run.json`` (the command, the machine and the settings); with
``--bench-sampling``, ``sampling.csv``. Needs the ``rl`` extra.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shlex
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

CURVE_FIELDS = ["iteration", "env_steps", "wall_s", "episode_return_mean", "episode_len_mean", "episodes"]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The arguments (see ``--help``)."""
    p = argparse.ArgumentParser(prog="python examples/rllib_ppo.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="aifnav/SquaresNav-v0", help="aifnav env id (default %(default)s)")
    p.add_argument("--action-mode", default="absolute", choices=("absolute", "delta"))
    p.add_argument("--steps", type=int, default=100_000, help="env steps to train (in total, with --resume)")
    p.add_argument("--env-runners", type=int, default=1, help="RLlib env runners (1 CPU each)")
    p.add_argument("--envs-per-runner", type=int, default=8, help="envs each runner steps in Rust")
    p.add_argument("--rollout", type=int, default=256, help="steps per env per rollout")
    p.add_argument("--minibatch", type=int, default=256, help="PPO minibatch size")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--checkpoint-every", type=int, default=10, help="iterations between checkpoints")
    p.add_argument("--address", help="a running Ray cluster to join (e.g. auto); default: a local instance")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint and OUT/learning_curve.csv")
    p.add_argument("--bench-sampling", action="store_true",
                   help="only measure sampling env steps/s with 1 and 2 env runners and exit")
    p.add_argument("--bench-steps", type=int, default=4096, help="env steps per runner per timed sample")
    p.add_argument("--bench-rounds", type=int, default=3)
    a = p.parse_args(argv)
    for name in ("steps", "env_runners", "envs_per_runner", "rollout", "minibatch", "checkpoint_every", "bench_steps",
                 "bench_rounds"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    return a


def _iteration_row(iteration: int, result: dict[str, Any], wall: float) -> dict[str, Any]:
    runners = result.get("env_runners", {})
    return {
        "iteration": iteration,
        "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
        "wall_s": round(wall, 3),
        "episode_return_mean": runners.get("episode_return_mean", float("nan")),
        "episode_len_mean": runners.get("episode_len_mean", float("nan")),
        "episodes": int(runners.get("num_episodes", 0)),
    }


def _read_curve(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def _write_curve(path: Path, rows: list[dict[str, Any]]) -> None:
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def train(a: argparse.Namespace) -> None:
    """Trains until ``--steps`` env steps, checkpointing and writing the curve."""
    from ray.rllib.algorithms.algorithm import Algorithm

    from aifnav.rllib import ppo_config

    config = ppo_config(a.env, action_mode=a.action_mode, num_env_runners=a.env_runners,
                        num_envs_per_env_runner=a.envs_per_runner, rollout_fragment_length=a.rollout, minibatch_size=a.minibatch,
                        seed=a.seed)
    checkpoint = (a.out / "checkpoint").resolve()
    curve_path = a.out / "learning_curve.csv"
    rows = _read_curve(curve_path) if a.resume else []
    if a.resume:
        if not checkpoint.is_dir():
            raise SystemExit(f"--resume: no checkpoint in {checkpoint}")
        algo = Algorithm.from_checkpoint(str(checkpoint))
        prior_wall = float(rows[-1]["wall_s"]) if rows else 0.0
        print(f"resumed from {checkpoint} at iteration {len(rows)} ({prior_wall:.0f} s)", flush=True)
    else:
        algo = config.build_algo()
        prior_wall = 0.0
    t0 = time.perf_counter()
    env_steps = int(rows[-1]["env_steps"]) if rows else 0
    iteration = len(rows)
    while env_steps < a.steps:
        result = algo.train()
        iteration += 1
        row = _iteration_row(iteration, result, prior_wall + time.perf_counter() - t0)
        env_steps = row["env_steps"]
        rows.append(row)
        _write_curve(curve_path, rows)
        print(f"iteration {iteration}: {env_steps} env steps, {row['wall_s']:.0f} s, "
              f"return {row['episode_return_mean']:.3f}, length {row['episode_len_mean']:.1f}", flush=True)
        if iteration % a.checkpoint_every == 0:
            algo.save_to_path(str(checkpoint))
    algo.save_to_path(str(checkpoint))
    algo.stop()


def bench_sampling(a: argparse.Namespace) -> list[dict[str, Any]]:
    """Env steps/s of 1 and 2 remote env runners sampling at once with the
    initial policy (exploration on, as in training); best of the rounds."""
    from aifnav.rllib import ppo_config

    rows = []
    for runners in (1, 2):
        algo = ppo_config(a.env, action_mode=a.action_mode, num_env_runners=runners,
                          num_envs_per_env_runner=a.envs_per_runner, rollout_fragment_length=a.rollout,
                          minibatch_size=min(a.minibatch, a.rollout * a.envs_per_runner), seed=a.seed).build_algo()
        group = algo.env_runner_group
        n = a.bench_steps
        group.foreach_env_runner(lambda w: len(w.sample(num_timesteps=256)), local_env_runner=False)  # warm-up
        best = 0.0
        for _ in range(a.bench_rounds):
            t0 = time.perf_counter()
            counts = group.foreach_env_runner(
                lambda w: sum(len(e) for e in w.sample(num_timesteps=n, force_reset=False)), local_env_runner=False
            )
            wall = time.perf_counter() - t0
            best = max(best, sum(counts) / wall)
        rows.append({"env_runners": runners, "envs_per_runner": a.envs_per_runner,
                     "steps_per_runner": n, "env_steps_per_s": round(best, 1)})
        print(f"{runners} env runner(s): {best:.0f} env steps/s (best of {a.bench_rounds})", flush=True)
        algo.stop()
    rows[1]["ratio_to_1"] = round(rows[1]["env_steps_per_s"] / rows[0]["env_steps_per_s"], 3)
    rows[0]["ratio_to_1"] = 1.0
    with (a.out / "sampling.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return rows


def main(argv: list[str] | None = None) -> int:
    """Runs what the arguments ask; returns the exit code."""
    a = parse_args(argv)
    import ray

    a.out.mkdir(parents=True, exist_ok=True)
    started = datetime.now(timezone.utc)
    if a.address is None:
        ray.init(num_cpus=max(a.env_runners, 2) if not a.bench_sampling else 2, include_dashboard=False)
    else:
        ray.init(address=a.address)
    t0 = time.perf_counter()
    try:
        result: Any = bench_sampling(a) if a.bench_sampling else train(a)
    finally:
        ray.shutdown()
    run = {
        "command": "python examples/rllib_ppo.py " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:])),
        "started": started.isoformat(),
        "wall_s": time.perf_counter() - t0,
        "machine": f"{platform.machine()} x {os.cpu_count()} cores, {platform.processor() or platform.platform()}",
        "load_average": os.getloadavg(),
        "args": {k: str(v) for k, v in vars(a).items()},
        "result": result,
    }
    name = "sampling.json" if a.bench_sampling else "run.json"
    (a.out / name).write_text(json.dumps(run, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
