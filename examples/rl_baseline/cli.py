"""Command line of the RL baseline comparison (``python examples/rl_baseline``)."""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .agent_runs import evaluate_agents, start_agent_worker
from .evaluation import NEAR_M, Evaluation, evaluate
from .model_bank import REPO, ensure_bank
from .pairs import ENV_ID, ENV_KWARGS, Pair, make_pairs, read_pairs, write_pairs
from .policies import RandomPolicy
from .ppo_training import PPOSettings, train_ppo
from .report import CurvePoint, Row, curve_points, read_curve_csv, table, write_curve_csv, write_json, write_markdown, write_plot
from .vec_env_bench import bench_vec_envs

__all__ = ["main", "DEFAULT_STEPS"]

#: The default PPO budget: with the agents' evaluations the whole run stays
#: within 30 minutes on the project's 2-core machine (see the README).
DEFAULT_STEPS = 60_000



def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The arguments (see ``--help``)."""
    p = argparse.ArgumentParser(
        prog="python examples/rl_baseline",
        description=f"PPO (stable-baselines3) vs the active-inference agent vs a random policy on {ENV_ID}, "
        "on the same fixed (start, goal) pairs.",
    )
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="PPO training env steps (default %(default)s)")
    p.add_argument("--out", type=Path, default=REPO / "runs" / "rl", help="output directory (default runs/rl)")
    p.add_argument("--models", type=Path, default=REPO / "runs" / "quick" / "models",
                   help="the agent's model bank (default runs/quick/models); without a bank.json there, "
                   "the squares decoder is trained into OUT/agent-models and its wall time counted")
    p.add_argument("--train-profile", default="quick", help="aifnav train profile when training the bank")
    p.add_argument("--pairs", type=Path, help="read the (start, goal) pairs from this file instead of drawing them")
    p.add_argument("--pairs-count", type=int, default=50)
    p.add_argument("--pairs-seed", type=int, default=10_000, help="pair k is the env's reset(seed=SEED + k)")
    p.add_argument("--seed", type=int, default=0, help="PPO and random-policy seed")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--n-steps", type=int, default=256, help="PPO rollout length per env")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--n-epochs", type=int, default=4)
    p.add_argument("--eval-every", type=int, default=10_000, help="env steps between learning-curve points")
    p.add_argument("--checkpoint-every", type=int, default=25_000, help="env steps between checkpoints")
    p.add_argument("--vec-env", choices=("native", "dummy"), default="native",
                   help="native: aifnav's Rust vector env through an SB3 adapter; dummy: SB3's DummyVecEnv")
    p.add_argument("--observation", choices=("image", "pose"), default="image",
                   help="PPO's observation: image (camera and goal frames, the agent's) or pose (the privileged "
                   "true and goal poses: the RL upper bound)")
    p.add_argument("--no-agents", action="store_true", help="skip the agent's rows (no model bank needed)")
    p.add_argument("--pose-cnn", type=Path, metavar="DATASET",
                   help="add the pose-regression CNN baseline, trained on this decoder dataset file "
                   "(aifnav train --data-cache writes it)")
    p.add_argument("--pose-cnn-train", type=int, default=7_000, help="its first N frames train, the rest validate")
    p.add_argument("--pose-cnn-epochs", type=int, default=30)
    p.add_argument("--no-ppo", action="store_true",
                   help="no PPO: only the other rows (random, the agent, the pose CNN); --steps is ignored")
    p.add_argument("--merge", type=Path, nargs="+", metavar="RUN_DIR",
                   help="only merge the results of these earlier runs into one table and plot in --out")
    p.add_argument("--no-global", action="store_true", help="skip the agent's global mode row")
    p.add_argument("--hypotheses", type=int, default=32, help="global mode: hypotheses K")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--sequential", action="store_true",
                   help="evaluate the agent before PPO's training instead of in a second process alongside it")
    p.add_argument("--resume", type=Path, metavar="RUN_DIR",
                   help="continue the PPO of an earlier run's output directory (its ppo_final.zip, or, for a run "
                   "stopped before its end, its last learning-curve point, checkpoints/latest.zip; with its "
                   "hyperparameters) for --steps more env steps; its training time and learning curve are carried over")
    p.add_argument("--torch-threads", type=int, default=1, help="torch threads of PPO's training (default 1)")
    p.add_argument("--bench-vec-env", action="store_true",
                   help="only measure env steps/s of the native and dummy VecEnvs (random actions) and exit")
    a = p.parse_args(argv)
    for name in ("steps", "pairs_count", "num_envs", "n_steps", "batch_size", "n_epochs", "eval_every",
                 "checkpoint_every", "hypotheses", "pose_cnn_train", "pose_cnn_epochs", "torch_threads"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    return a


#: What a run saves at every learning-curve point, so that a run stopped
#: before its end resumes from there (``--resume RUN_DIR``).
LATEST = "checkpoints/latest"


def save_point(out: Path, prior_points: list[CurvePoint], prior_seconds: float,
               prior_cpu_seconds: float) -> Callable[[Any, Any], None]:
    """The ``on_point`` of :func:`train_ppo`: the curve so far to
    ``learning_curve.csv`` and the model with its env steps and training
    seconds to ``checkpoints/latest.{zip,json}``, each written atomically."""

    def save(model: Any, training: Any) -> None:
        points = curve_points(training.curve, prior_seconds, prior_cpu_seconds)
        points = [p for p in prior_points if p.env_steps < points[0].env_steps] + points
        tmp = out / "learning_curve.csv.tmp"
        write_curve_csv(tmp, points)
        tmp.replace(out / "learning_curve.csv")
        (out / "checkpoints").mkdir(exist_ok=True)
        model.save(out / "checkpoints" / "latest-tmp.zip")
        (out / "checkpoints" / "latest-tmp.zip").replace(out / f"{LATEST}.zip")
        state = {"env_steps": points[-1].env_steps, "train_seconds": points[-1].train_s,
                 "train_cpu_seconds": points[-1].train_cpu_s}
        (out / f"{LATEST}.json.tmp").write_text(json.dumps(state) + "\n")
        (out / f"{LATEST}.json.tmp").replace(out / f"{LATEST}.json")

    return save


def resume_point(run: Path) -> tuple[int, float, float, list[CurvePoint], Path]:
    """(env steps, training wall and CPU seconds, learning curve, model) to resume
    ``run`` from: its final model when it finished, else its latest
    learning-curve point. Raises ``ValueError`` when it has neither."""
    if (run / "ppo_final.zip").is_file() and (run / "results.json").is_file():
        prior = json.loads((run / "results.json").read_text())["rows"][0]
        points = read_curve_csv(run / "learning_curve.csv")
        return (int(prior["train_steps"]), float(prior["train_seconds"]), points[-1].train_cpu_s, points,
                run / "ppo_final.zip")
    if (run / f"{LATEST}.zip").is_file() and (run / f"{LATEST}.json").is_file():
        state = json.loads((run / f"{LATEST}.json").read_text())
        points = [p for p in read_curve_csv(run / "learning_curve.csv") if p.env_steps <= state["env_steps"]]
        return (int(state["env_steps"]), float(state["train_seconds"]), float(state["train_cpu_seconds"]), points,
                run / f"{LATEST}.zip")
    raise ValueError(f"--resume {run}: neither a finished run (ppo_final.zip, results.json) nor a saved "
                     f"learning-curve point ({LATEST}.zip, {LATEST}.json)")


def pose_cnn_row(dataset: Path, train: int, epochs: int, seed: int, pairs: list[Pair]) -> Row:
    """Trains the pose-regression CNN on ``dataset`` and evaluates it."""
    from .pose_regression import PoseRegressionPolicy, load_frames, train_pose_cnn

    frames = load_frames(dataset, train)
    print(f"training the pose-regression CNN on {frames.count} frames of {dataset.name}", flush=True)
    reg = train_pose_cnn(frames, epochs, seed)
    print("evaluating: pose-regression CNN", flush=True)
    ev = evaluate("pose-regression CNN", PoseRegressionPolicy(reg), pairs, ENV_KWARGS)
    note = (f"{frames.count} labelled frames (the decoder's: {train} train, {frames.count - train} validation), "
            f"{epochs} epochs; validation mean error {reg.best_error_m:.3f} m")
    return Row(ev, reg.seconds, frames.count, note)


def _load() -> str:
    try:
        return " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def _command_line(argv: list[str] | None) -> str:
    """The command this run was started with, as a shell line."""
    return "python examples/rl_baseline " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))


def main(argv: list[str] | None = None) -> int:
    """Runs the comparison and writes the outputs; returns the exit code."""
    a = parse_args(argv)
    if a.bench_vec_env:
        best = bench_vec_envs(a.num_envs, ENV_KWARGS)
        print(f"best of 3, {a.num_envs} envs, {platform.machine()} x {os.cpu_count()} cores, "
              + ", ".join(f"{k} {v:.0f} env steps/s" for k, v in best.items()))
        return 0
    if a.merge:
        from .merge import merge_runs

        merge_runs(a.merge, a.out)
        return 0
    t_start = time.perf_counter()
    started = datetime.now(timezone.utc)
    load_start = _load()
    a.out.mkdir(parents=True, exist_ok=True)

    pairs = read_pairs(a.pairs) if a.pairs else make_pairs(a.pairs_count, a.pairs_seed)
    write_pairs(a.out / "pairs.json", pairs)

    rows: list[Row] = []
    print("evaluating: random", flush=True)
    rows.append(Row(evaluate("random", RandomPolicy(a.seed), pairs, ENV_KWARGS), 0.0, 0, "-"))
    if a.pose_cnn is not None:
        rows.append(pose_cnn_row(a.pose_cnn, a.pose_cnn_train, a.pose_cnn_epochs, a.seed, pairs))
    agents: list[Evaluation] = []
    bank_models = ""
    if not a.no_agents:
        models = a.models if (a.models / "bank.json").is_file() else a.out / "agent-models"
        bank = ensure_bank(models, a.train_profile)
        bank_note = (f"{bank.frames} rendered frames; trained now ({a.train_profile}, incl. cargo build)"
                     if bank.trained_now else f"{bank.frames} rendered frames; {', '.join(bank.models)} (reused)")
        bank_models = ", ".join(bank.models)
        hypotheses = None if a.no_global else a.hypotheses
        if a.sequential:
            agents = evaluate_agents(bank.path, pairs, hypotheses)
        else:
            pool, pending = start_agent_worker(bank.path, pairs, hypotheses)

    if a.no_ppo:
        if not a.no_agents and not a.sequential:
            agents = pending.result()
            pool.shutdown()
        rows.extend(Row(ev, bank.seconds, bank.frames, bank_note) for ev in agents)
        total = time.perf_counter() - t_start
        write_json(a.out / "results.json", rows, {"command": _command_line(argv), "started": started.isoformat(),
                                                  "total_seconds": total, "load_start": load_start,
                                                  "load_end": _load()})
        print(table(rows))
        return 0

    settings = PPOSettings(
        steps=a.steps, num_envs=a.num_envs, n_steps=a.n_steps, batch_size=a.batch_size, n_epochs=a.n_epochs,
        seed=a.seed, eval_every=a.eval_every, checkpoint_every=a.checkpoint_every, vec_env=a.vec_env,
        observation=a.observation, torch_threads=a.torch_threads,
    )
    ppo_name = "PPO (privileged pose)" if a.observation == "pose" else "PPO"
    prior_seconds, prior_cpu_seconds, prior_steps, prior_points = 0.0, 0.0, 0, []
    resume_model = None
    if a.resume is not None:
        prior_steps, prior_seconds, prior_cpu_seconds, prior_points, resume_model = resume_point(a.resume)
        print(f"resuming PPO from {resume_model} ({prior_steps} env steps, {prior_seconds:.0f} s)", flush=True)
    print(f"training {ppo_name} for {a.steps} env steps ({a.num_envs} envs)", flush=True)
    ppo = train_ppo(settings, pairs, ENV_KWARGS, a.out, progress=not a.no_progress, resume=resume_model,
                    name=ppo_name, on_point=save_point(a.out, prior_points, prior_seconds, prior_cpu_seconds))
    points = curve_points(ppo.curve, prior_seconds, prior_cpu_seconds)
    # The resumed model's first evaluation repeats the earlier run's last point.
    points = [p for p in prior_points if p.env_steps < points[0].env_steps] + points
    if not a.no_agents and not a.sequential:
        print("waiting for the agent's evaluations", flush=True)
        agents = pending.result()
        pool.shutdown()
    if agents:
        rows.extend(Row(ev, bank.seconds, bank.frames, bank_note) for ev in agents)
    final = ppo.curve[-1][3]
    rows.insert(0, Row(final, prior_seconds + ppo.seconds, ppo.env_steps, f"{ppo.env_steps} env steps"))

    total = time.perf_counter() - t_start
    load_end = _load()
    rate = (ppo.env_steps - prior_steps) / max(ppo.seconds, 1e-9)
    command = _command_line(argv)
    intro = (
        f"`{command}` on {started:%Y-%m-%d %H:%M} UTC, {platform.machine()} with {os.cpu_count()} cores "
        f"(shared: load average 1/5/15 min {load_start} at the start, {load_end} at the end), "
        f"total wall time {total:.0f} s ({total / 60:.1f} min). "
        f"{len(pairs)} fixed (start, goal) pairs of `{ENV_ID}` (`action_mode=\"absolute\"`, the thesis' "
        f"action; seeds {pairs[0].seed}..{pairs[-1].seed}, in `pairs.json`), at most 100 steps each; an episode ends "
        "when the robot is within 0.25 m of the goal (the env's success)."
    )
    notes = [
        f"success <= 0.25 m: the episode ended within the env's success radius; final <= {NEAR_M:g} m: the distance "
        "when the episode ended; steps to success: steps of the successful episodes.",
        f"{ppo_name}: stable-baselines3 "
        + ("`MlpPolicy` on the privileged observation (true position and goal position, scaled to [-1, 1]; "
           "SB3's DummyVecEnv)" if a.observation == "pose" else
           "`MultiInputPolicy` (NatureCNN on `image` and on `goal`)")
        + f", {a.num_envs} envs x "
        f"{a.n_steps} steps per rollout, batch {a.batch_size}, {a.n_epochs} epochs, lr 3e-4, gamma 0.99, seed {a.seed}, "
        f"torch {__import__('torch').__version__} on {a.torch_threads} thread{'s' if a.torch_threads > 1 else ''}; "
        f"{'SB3 DummyVecEnv' if a.observation == 'pose' else a.vec_env + ' vec env'}; the row is the final model "
        f"(deterministic actions), no model selection. "
        + (f"Resumed from `{a.resume}` ({prior_steps} env steps, {prior_seconds:.0f} s of training; its learning curve "
           f"up to there), then trained {ppo.env_steps - prior_steps} more env steps on other training seeds. "
           if a.resume is not None else "")
        + f"Training{' (this run)' if a.resume is not None else ''}: {ppo.seconds:.0f} s wall for "
        f"{ppo.env_steps - prior_steps} env steps "
        f"({rate:.0f} env steps/s incl. the updates), not counting the {len(ppo.curve)} learning-curve evaluations "
        f"({ppo.curve_seconds:.0f} s). "
        + ("" if a.no_agents else
           "The agent's evaluations ran before it, in the same process."
           if a.sequential else
           "The agent's evaluations ran at the same time in a second process, on one thread (RAYON_NUM_THREADS=1)."),
        f"native vec env: {ppo.autoreset_steps} of the {ppo.env_steps - prior_steps} training env steps{' of this run' if a.resume is not None else ''} were next-step autoreset "
        "steps whose action the env ignored (see `sb3_vec_env.py`).",
        "agent (thesis): `aifnav.Agent` with the thesis parameters (Sigma_o = 5000, absolute action), belief and "
        "action started at the true start pose (the thesis' protocol: privileged information PPO does not get).",
        "agent (global): `mode=\"global\"` (the project's beyond-the-thesis mode): beliefs from a cover of the whole "
        "area, not from the true start; perception-only steps hold the robot in place.",
        f"agent training cost: the bank's models ({bank_models}): wall time as recorded in their files "
        "(or measured now), and their rendered training frames (train + validation) in place of env steps.",
        "random: uniform actions in [-1, 1]^2 (teleports to uniform targets).",
    ]
    if a.no_agents:
        notes = [n for n in notes if not n.startswith("agent")]
    if a.observation == "pose" or a.vec_env != "native":
        notes = [n for n in notes if not n.startswith("native vec env")]
    if a.pose_cnn is not None:
        notes.append("pose-regression CNN: a torch CNN (4 stride-2 convolutions, 2 dense layers; "
                     "`pose_regression.py`) regressing the position from the camera image, trained with Adam "
                     "(lr 1e-3 annealed to 0 by a cosine, batch 64, 1 thread) on the decoder's own labelled frames; "
                     "the epoch of lowest validation error is kept. Each step it moves (absolute action) to the "
                     "position it regresses from the goal image.")
    write_curve_csv(a.out / "learning_curve.csv", points)
    write_json(a.out / "results.json", rows, {"command": command, "started": started.isoformat(), "total_seconds": total,
                                              "load_start": load_start, "load_end": load_end, "ppo_env_steps_per_s": rate})
    write_plot(a.out / "rl_comparison.png", rows, points)
    write_markdown(a.out / "rl_comparison.md", rows, intro, notes)
    print(table(rows))
    print(f"wrote {a.out}/rl_comparison.md, rl_comparison.png, learning_curve.csv, results.json, pairs.json "
          f"({total:.0f} s)")
    return 0
