"""The comparison's outputs: ``rl_comparison.md`` (table),
``rl_comparison.png`` (learning curve, final distances),
``learning_curve.csv`` and ``results.json``."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .evaluation import NEAR_M, Evaluation

__all__ = ["CurvePoint", "Row", "curve_points", "read_curve_csv", "write_curve_csv", "write_markdown", "write_plot",
           "write_json"]

_CURVE_COLUMNS = ["env_steps", "success_025", "success_1m", "final_mean_m", "final_median_m", "train_s",
                  "train_cpu_s"]


@dataclass(frozen=True)
class CurvePoint:
    """One learning-curve point: PPO's evaluation after ``env_steps``."""

    env_steps: int
    success_025: float
    success_1m: float
    final_mean_m: float
    final_median_m: float
    #: Training wall seconds up to this point, evaluations excluded (NaN
    #: where the run did not record it).
    train_s: float = float("nan")
    #: Training CPU seconds of the training process up to this point
    #: (NaN where not recorded).
    train_cpu_s: float = float("nan")


def curve_points(
    curve: list[tuple[int, float, float, Evaluation]], prior_seconds: float = 0.0, prior_cpu_seconds: float = 0.0
) -> list[CurvePoint]:
    """The points of ``(env_steps, wall seconds, CPU seconds, Evaluation)``;
    a resumed run's earlier training (``prior_*``) is added to the seconds."""
    out = []
    for steps, seconds, cpu, ev in curve:
        s = ev.summary()
        out.append(CurvePoint(steps, s["success_025"], s["success_1m"], s["final_mean_m"], s["final_median_m"],
                              prior_seconds + seconds, prior_cpu_seconds + cpu))
    return out


def read_curve_csv(path: Path) -> list[CurvePoint]:
    """The points of a :func:`write_curve_csv` file (files without the
    ``train_s`` or ``train_cpu_s`` column read them as NaN)."""
    with path.open(newline="") as f:
        return [
            CurvePoint(int(r["env_steps"]), *(float(r.get(c) or "nan") for c in _CURVE_COLUMNS[1:]))
            for r in csv.DictReader(f)
        ]


@dataclass(frozen=True)
class Row:
    """One policy of the table: its evaluation and its training cost."""

    evaluation: Evaluation
    #: Training wall time, seconds (0 for none).
    train_seconds: float
    #: Training cost in env steps (PPO) or rendered training frames (agent).
    train_steps: int
    #: What ``train_steps`` counts and where the training came from.
    train_note: str


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def _steps(ev: Evaluation) -> str:
    s = ev.summary()
    if s["steps_to_success_median"] is None:
        return "-"
    return f"{s['steps_to_success_median']:g} ({s['steps_to_success_mean']:.1f})"


def write_curve_csv(path: Path, points: list[CurvePoint]) -> None:
    """One row per learning-curve point."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(_CURVE_COLUMNS)
        for p in points:
            w.writerow([p.env_steps, f"{p.success_025:.4f}", f"{p.success_1m:.4f}",
                        f"{p.final_mean_m:.4f}", f"{p.final_median_m:.4f}", f"{p.train_s:.3f}",
                        f"{p.train_cpu_s:.3f}"])


def write_json(path: Path, rows: list[Row], meta: dict[str, Any]) -> None:
    """The measures of every row and the run's settings."""
    doc = {
        "meta": meta,
        "rows": [
            {**r.evaluation.summary(), "train_seconds": r.train_seconds, "train_steps": r.train_steps,
             "train_note": r.train_note, "final_distances_m": r.evaluation.final_distances()}
            for r in rows
        ],
    }
    path.write_text(json.dumps(doc, indent=1) + "\n")


def table(rows: list[Row]) -> str:
    """The markdown table of the comparison."""
    head = (
        f"| policy | success <= 0.25 m | final <= {NEAR_M:g} m | final distance mean (SD) m | median m "
        "| steps to success median (mean) | training s | training cost | eval s | eval env steps | eval ms/step |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        ev = r.evaluation
        s = ev.summary()
        lines.append(
            f"| {ev.name} | {_pct(s['success_025'])} | {_pct(s['success_1m'])} "
            f"| {s['final_mean_m']:.2f} ({s['final_sd_m']:.2f}) | {s['final_median_m']:.2f} | {_steps(ev)} "
            f"| {r.train_seconds:.0f} | {r.train_note} | {ev.seconds:.1f} | {ev.env_steps} "
            f"| {1000 * ev.seconds / max(ev.env_steps, 1):.2f} |"
        )
    return head + "\n".join(lines) + "\n"


def write_markdown(path: Path, rows: list[Row], intro: str, notes: list[str]) -> None:
    """``intro``, the table, the figure and ``notes`` (one bullet each)."""
    text = "# RL baseline: PPO vs the active-inference agent vs random\n\n" + intro + "\n\n" + table(rows)
    text += "\n![learning curve and final distances](rl_comparison.png)\n\n"
    text += "".join(f"- {n}\n" for n in notes)
    path.write_text(text)


def write_plot(path: Path, rows: list[Row], points: list[CurvePoint]) -> None:
    """Left: PPO's evaluation success vs env steps, the other policies as
    horizontal lines. Right: the final-distance distribution of every
    policy (empirical CDF)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5.5))
    xs = [p.env_steps for p in points]
    left.plot(xs, [100 * p.success_025 for p in points], "o-", color="C0", label="PPO, <= 0.25 m")
    left.plot(xs, [100 * p.success_1m for p in points], "s--", color="C0", alpha=0.6,
              label=f"PPO, final <= {NEAR_M:g} m")
    for k, r in enumerate(rows):
        if r.evaluation.name.startswith("PPO"):
            continue
        color = f"C{k + 1}"
        left.axhline(100 * r.evaluation.success_rate(), color=color, label=f"{r.evaluation.name}, <= 0.25 m")
        left.axhline(100 * r.evaluation.near_rate(), color=color, ls=":", label=f"{r.evaluation.name}, final <= {NEAR_M:g} m")
    left.set_xlabel("PPO training env steps")
    left.set_ylabel(f"success on the {len(rows[0].evaluation.episodes)} pairs (%)")
    left.set_ylim(-3, 103)
    left.set_title("Learning curve (deterministic PPO policy)")
    left.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.15), ncol=2)
    left.grid(alpha=0.3)
    for k, r in enumerate(rows):
        d = sorted(r.evaluation.final_distances())
        color = "C0" if r.evaluation.name.startswith("PPO") else f"C{k + 1}"
        right.step([0.0] + d, [0.0] + [100 * (i + 1) / len(d) for i in range(len(d))], where="post",
                   color=color, label=r.evaluation.name)
    for x in (0.25, NEAR_M):
        right.axvline(x, color="grey", ls=":", lw=1)
    right.set_xscale("symlog", linthresh=0.1)
    right.set_xlim(0.0, 20.0)
    right.set_xlabel("final distance to the goal (m)")
    right.set_ylabel("episodes with at most that distance (%)")
    right.set_title("Final distances (empirical CDF)")
    right.legend(fontsize=8)
    right.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
