"""One table and one figure from several runs of the comparison (each its own
``results.json``, ``learning_curve.csv`` and ``pairs.json``): every method's
success against what its training cost.

    python examples/rl_baseline --merge runs/rl/ppo-1m runs/rl/privileged runs/rl/pose-cnn --out docs/results/rl-fair

The runs must share their pairs (the same 50 (start, goal) pairs); a row
that appears in several runs (random) is taken from the first.
"""

from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .evaluation import NEAR_M
from .report import CurvePoint, read_curve_csv

__all__ = ["merge_runs"]


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def _cpu(row: dict[str, Any]) -> str:
    cpu = row.get("train_cpu_seconds")
    return "-" if cpu is None or math.isnan(cpu) else f"{cpu:.0f}"


def _cost(row: dict[str, Any]) -> str:
    return row["train_note"] if row["train_steps"] else "-"


def _results(run: Path) -> dict[str, Any]:
    """``run``'s ``results.json``; for a run still training (or stopped
    before its end), its PPO row from the last learning-curve point saved
    with ``checkpoints/latest.json``."""
    if (run / "results.json").is_file():
        return json.loads((run / "results.json").read_text())
    latest = run / "checkpoints" / "latest.json"
    if not (latest.is_file() and (run / "learning_curve.csv").is_file()):
        raise ValueError(f"{run}: neither results.json nor a saved learning-curve point (not a run of the comparison)")
    state = json.loads(latest.read_text())
    point = [p for p in read_curve_csv(run / "learning_curve.csv") if p.env_steps == state["env_steps"]][-1]
    steps = point.env_steps
    row = {"policy": "PPO", "success_025": point.success_025, "success_1m": point.success_1m,
           "final_median_m": point.final_median_m, "train_seconds": point.train_s, "train_steps": steps,
           "train_note": f"{steps} env steps (the run's last saved point; it had not finished)"}
    started = datetime.fromtimestamp(latest.stat().st_mtime, timezone.utc).isoformat()
    meta = {"command": f"(unfinished: {run.name}, last saved point)", "started": started, "total_seconds": 0.0}
    return {"meta": meta, "rows": [row]}


def merge_runs(runs: list[Path], out: Path) -> None:
    """Writes ``out/fair_comparison.md`` and ``out/fair_comparison.png``.
    Raises ``ValueError`` when the runs' pairs differ or a run is incomplete."""
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    curves: dict[str, list[CurvePoint]] = {}
    sources: list[str] = []
    pairs_text = None
    for run in runs:
        if not (run / "pairs.json").is_file():
            raise ValueError(f"{run}: no pairs.json (not a run of the comparison)")
        text = (run / "pairs.json").read_text()
        if pairs_text is not None and text != pairs_text:
            raise ValueError(f"{run}: its pairs differ from {runs[0]}'s; the rows would not be comparable")
        pairs_text = text
        doc = _results(run)
        sources.append(f"- `{run.name}`: `{doc['meta']['command']}` ({doc['meta']['started'][:16]} UTC, "
                       f"{doc['meta']['total_seconds'] / 60:.1f} min)")
        for row in doc["rows"]:
            if any(r["policy"] == row["policy"] for r in rows):
                continue
            rows.append(dict(row, run=run.name))
            if row["policy"].startswith("PPO") and (run / "learning_curve.csv").is_file():
                points = read_curve_csv(run / "learning_curve.csv")
                curves[row["policy"]] = [p for p in points if p.env_steps <= row["train_steps"]]
                rows[-1]["train_cpu_seconds"] = curves[row["policy"]][-1].train_cpu_s
    head = (f"| policy | success <= 0.25 m | final <= {NEAR_M:g} m | final median m | training cost "
            "| training wall s | training CPU s | run |\n|---|---|---|---|---|---|---|---|\n")
    body = "".join(
        f"| {r['policy']} | {_pct(r['success_025'])} | {_pct(r['success_1m'])} | {r['final_median_m']:.2f} "
        f"| {_cost(r)} | {r['train_seconds']:.0f} | {_cpu(r)} | {r['run']} |\n"
        for r in rows
    )
    text = ("# Fair baselines: every method's success against its training cost\n\n"
            + "The same 50 (start, goal) pairs for every row (`pairs.json`).\n\n" + head + body
            + "\n![success against training cost](fair_comparison.png)\n\nRuns:\n\n" + "\n".join(sources) + "\n")
    (out / "fair_comparison.md").write_text(text)
    (out / "pairs.json").write_text(pairs_text or "")
    _plot(out / "fair_comparison.png", rows, curves)


def _plot(path: Path, rows: list[dict[str, Any]], curves: dict[str, list[CurvePoint]]) -> None:
    """Left: the PPO runs' success against env steps. Middle: against training
    time (CPU seconds where recorded, else wall). Right: every method's final success against its training
    wall time (methods without training at 1 s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (steps_ax, wall_ax, cost_ax) = plt.subplots(1, 3, figsize=(16, 5))
    for k, (name, points) in enumerate(curves.items()):
        xs = [p.env_steps for p in points]
        steps_ax.plot(xs, [100 * p.success_025 for p in points], "o-", color=f"C{k}", label=f"{name}, <= 0.25 m")
        steps_ax.plot(xs, [100 * p.success_1m for p in points], "s--", color=f"C{k}", alpha=0.6,
                      label=f"{name}, final <= {NEAR_M:g} m")
        # CPU seconds where the run recorded them (a run stopped for other
        # measurements keeps its wall clock running), else wall seconds.
        cpu = all(not math.isnan(p.train_cpu_s) for p in points)
        timed = [(p.train_cpu_s if cpu else p.train_s, p) for p in points]
        timed = [(t, p) for t, p in timed if not math.isnan(t)]
        if timed:
            wall_ax.plot([t for t, _ in timed], [100 * p.success_025 for _, p in timed], "o-", color=f"C{k}",
                         label=f"{name}, <= 0.25 m ({'CPU' if cpu else 'wall'} s)")
    steps_ax.set_xlabel("training env steps")
    wall_ax.set_xlabel("training time (s: CPU where recorded, else wall; evaluations excluded)")
    for ax in (steps_ax, wall_ax):
        ax.set_ylabel("success on the pairs (%)")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    steps_ax.set_title("PPO learning curves")
    wall_ax.set_title("PPO learning curves against training time")
    for k, r in enumerate(rows):
        x = max(float(r["train_seconds"]), 1.0)
        cost_ax.scatter([x], [100 * r["success_025"]], color=f"C{k}", marker="o", label=r["policy"])
        cost_ax.scatter([x], [100 * r["success_1m"]], color=f"C{k}", marker="^", alpha=0.6)
    cost_ax.set_xscale("log")
    cost_ax.set_xlabel("training wall time (s, log; none = 1)")
    cost_ax.set_ylabel("success (%): o <= 0.25 m, ^ final <= 1 m")
    cost_ax.set_ylim(-3, 103)
    cost_ax.set_title("Success against training cost")
    cost_ax.grid(alpha=0.3)
    cost_ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
