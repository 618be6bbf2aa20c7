"""The agent's model bank: reused when it exists, else trained by
``aifnav train``, and what its training cost."""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["AgentTraining", "ensure_bank"]

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class AgentTraining:
    """The training cost of the agent's models."""

    #: The bank directory.
    path: Path
    #: The models in it (decoders, classifier).
    models: list[str]
    #: Training wall time, seconds: measured now when ``trained_now``, else
    #: the sum of the ``training.seconds`` the model files recorded.
    seconds: float
    #: Rendered training frames (train + validation samples of every model).
    frames: int
    #: Whether this run trained the bank (else it was reused).
    trained_now: bool


def _recorded(path: Path) -> tuple[list[str], float, int]:
    bank = json.loads((path / "bank.json").read_text())
    names = list(bank.get("decoders", [])) + ([bank["classifier"]] if bank.get("classifier") else [])
    seconds, frames = 0.0, 0
    for name in names:
        training = json.loads((path / f"{name}.json").read_text()).get("training", {})
        seconds += float(training.get("seconds", 0.0))
        frames += int(training.get("train_samples", 0)) + int(training.get("val_samples", 0))
    return names, seconds, frames


def ensure_bank(path: Path, profile: str = "quick") -> AgentTraining:
    """Reuses the bank in ``path`` (``bank.json`` present), or trains the
    squares decoder there (``cargo run --release --bin aifnav -- train
    --world squares --profile PROFILE --classifier no``), timing it."""
    trained_now = False
    seconds = 0.0
    if not (path / "bank.json").is_file():
        cmd = [
            "cargo", "run", "--release", "--bin", "aifnav", "--",
            "train", "--world", "squares", "--profile", profile, "--classifier", "no", "--out", str(path),
        ]
        print(f"no model bank in {path}: training one ({' '.join(cmd)})", flush=True)
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=REPO, check=True)
        seconds = time.perf_counter() - t0
        trained_now = True
    names, recorded, frames = _recorded(path)
    return AgentTraining(path, names, seconds if trained_now else recorded, frames, trained_now)
