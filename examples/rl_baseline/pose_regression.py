"""The supervised baseline: a pose-regression CNN (camera image -> position)
trained on the decoder's own labelled frames, then one absolute move to the
position it regresses from the goal image.

The frames are the decoder's dataset file (``aifnav train --data-cache DIR``
writes it: ``images`` CHW u8, ``poses`` the position normalised to
``[0, 1]^2`` over the area, ``poses_m`` in metres), split as the decoder's
training splits it: the first ``train`` frames train, the rest validate.
The network regresses the normalised position; the model kept is the epoch
of lowest validation error. The thesis' own repository had such a network
(its mean error: 1.26 m).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.numpy import load_file
from torch import nn

from .pairs import Pair

__all__ = ["Frames", "PoseCNN", "PoseRegression", "PoseRegressionPolicy", "load_frames", "train_pose_cnn"]


@dataclass(frozen=True)
class Frames:
    """Labelled frames split into training and validation."""

    train_images: np.ndarray
    train_poses: np.ndarray
    val_images: np.ndarray
    val_poses: np.ndarray
    #: Metres per normalised unit along x and y (the area's extent).
    extent_m: tuple[float, float]

    @property
    def count(self) -> int:
        """All frames, training and validation."""
        return len(self.train_images) + len(self.val_images)


def load_frames(path: Path, train: int) -> Frames:
    """The dataset file at ``path``, its first ``train`` frames for training.
    Raises ``ValueError`` for a file of another format or a bad split."""
    tensors = load_file(str(path))
    missing = {"images", "poses", "poses_m"} - tensors.keys()
    if missing:
        raise ValueError(f"{path}: not an aifnav dataset file (no {', '.join(sorted(missing))})")
    images, poses, metres = tensors["images"], tensors["poses"], tensors["poses_m"]
    if not 0 < train < len(images):
        raise ValueError(f"train = {train} must be within 1..{len(images) - 1} for the {len(images)} frames of {path}")
    # Metres per normalised unit, from two frames far apart on each axis.
    extent = tuple(
        float((metres[:, k].max() - metres[:, k].min()) / (poses[:, k].max() - poses[:, k].min())) for k in (0, 1)
    )
    return Frames(images[:train], poses[:train], images[train:], poses[train:], extent)  # type: ignore[arg-type]


class PoseCNN(nn.Module):
    """Four stride-2 convolutions and two dense layers: 80 x 80 RGB -> the
    normalised position."""

    def __init__(self) -> None:
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv2d(3, 32, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, 128, 3, stride=2, padding=1), nn.ReLU(),
        )
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(128 * 5 * 5, 256), nn.ReLU(), nn.Linear(256, 2))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``images``: ``(n, 3, 80, 80)`` floats in ``[0, 1]``."""
        return self.head(self.features(images))


def _float(images: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(images).float().div_(255.0)


@dataclass
class PoseRegression:
    """A trained network and what training measured."""

    model: PoseCNN
    seconds: float
    frames: int
    #: Mean validation position error (metres) after every epoch.
    val_error_m: list[float] = field(default_factory=list)

    @property
    def best_error_m(self) -> float:
        """The kept epoch's mean validation error (metres)."""
        return min(self.val_error_m)

    def regress(self, images_hwc: np.ndarray) -> np.ndarray:
        """Normalised positions of ``(n, 80, 80, 3)`` u8 frames."""
        with torch.no_grad():
            return self.model(_float(np.ascontiguousarray(images_hwc.transpose(0, 3, 1, 2)))).numpy()


def _val_error_m(model: PoseCNN, frames: Frames, batch: int = 500) -> float:
    scale = torch.tensor(frames.extent_m)
    errors = []
    with torch.no_grad():
        for lo in range(0, len(frames.val_images), batch):
            pred = model(_float(frames.val_images[lo : lo + batch]))
            truth = torch.from_numpy(frames.val_poses[lo : lo + batch])
            errors.append(((pred - truth) * scale).norm(dim=1))
    return float(torch.cat(errors).mean())


def train_pose_cnn(frames: Frames, epochs: int, seed: int, batch: int = 64, lr: float = 1e-3) -> PoseRegression:
    """Adam on the MSE of the normalised position, the learning rate annealed
    to 0 by a cosine over the epochs (the decoder's lesson: annealing cuts
    the bias); keeps the epoch of lowest validation error. One torch thread."""
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    model = PoseCNN()
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    steps_per_epoch = -(-len(frames.train_images) // batch)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs * steps_per_epoch)
    rng = np.random.default_rng(seed)
    result = PoseRegression(model, 0.0, frames.count)
    best: dict[str, Any] | None = None
    t0 = time.perf_counter()
    for _ in range(epochs):
        model.train()
        order = rng.permutation(len(frames.train_images))
        for lo in range(0, len(order), batch):
            idx = np.sort(order[lo : lo + batch])
            loss = nn.functional.mse_loss(model(_float(frames.train_images[idx])),
                                          torch.from_numpy(frames.train_poses[idx]))
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
        model.eval()
        result.val_error_m.append(_val_error_m(model, frames))
        if result.val_error_m[-1] == result.best_error_m:
            best = {k: v.clone() for k, v in model.state_dict().items()}
        print(f"pose CNN epoch {len(result.val_error_m)}/{epochs}: validation mean error "
              f"{result.val_error_m[-1]:.3f} m", flush=True)
    assert best is not None
    model.load_state_dict(best)
    result.seconds = time.perf_counter() - t0
    return result


class PoseRegressionPolicy:
    """Moves (absolute action) to the position regressed from the goal image,
    every step: one teleport, then it stays."""

    def __init__(self, regression: PoseRegression, batch: int = 50) -> None:
        """``regression``: a trained network."""
        self.batch = batch
        self.regression = regression

    def begin(self, slot: int, pair: Pair, info: dict[str, Any]) -> None:
        """Nothing to reset."""

    def act(self, slots: list[int], obs: dict[str, np.ndarray], infos: list[dict[str, Any]]) -> np.ndarray:
        """The absolute action ``2 u - 1`` of the goal's regressed position ``u``."""
        u = self.regression.regress(obs["goal"])
        return np.clip(2.0 * u - 1.0, -1.0, 1.0).astype(np.float32)
