"""Rerun recordings: the files open with Rerun's own reader and hold what
the module docs promise."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import aifnav

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from aifnav.recording import RecordRerun, check_version, log_rollout, open_recording  # noqa: E402


def _rows(path: Path) -> dict[str, int]:
    """Rows per entity of the recording in ``path``, read back by Rerun."""
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    rows: dict[str, int] = {}
    for chunk in reader.stream():
        rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    return rows


def _image_bytes(batch: Any) -> list[bytes]:
    """The image buffers of a record batch of ``/camera`` rows."""
    (name,) = [n for n in batch.schema.names if n.endswith("Image:buffer")]
    return [bytes(np.asarray(row[0], np.uint8).tobytes()) for row in batch.column(name).to_pylist()]


def test_a_rollout_records_frames_beliefs_and_metrics(bank: Path, tmp_path: Path) -> None:
    agent = aifnav.Agent.load(bank, mode="global", hypotheses=4, action_mode="absolute", settle_steps=0)
    env = gym.make("aifnav/SquaresNav-v0", action_mode="absolute")
    env.reset(seed=0)
    agent.reset([0.0, 0.0])
    steps = aifnav.rollout(agent, env, 5)
    path = tmp_path / "run.rrd"
    log_rollout(steps, env, path)
    rows = _rows(path)
    n = len(steps)
    for entity in ("/camera", "/belief_view", "/map/robot", "/map/belief", "/map/hypotheses", "/metrics/free_energy"):
        assert rows.get(entity) == n, (entity, rows)
    assert rows.get("/goal") == 1 and rows.get("/map/area") == 1
    acted = sum(1 for s in steps if s.get("info"))
    assert rows.get("/metrics/distance_m") == acted


def test_the_wrapper_records_every_episode_of_any_policy(tmp_path: Path) -> None:
    path = tmp_path / "episodes.rrd"
    env = RecordRerun(gym.make("aifnav/BusyRoomNav-v0", max_episode_steps=3), path)
    for seed in (0, 1):
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            done = terminated or truncated
    env.close()
    rows = _rows(path)
    # Two episodes of 3 steps, each with its reset frame.
    assert rows.get("/camera") == 8 and rows.get("/map/robot") == 8
    assert rows.get("/goal") == 2 and rows.get("/metrics/reward") == 6


def test_side_by_side_observations_record_the_camera_half(tmp_path: Path) -> None:
    path = tmp_path / "sbs.rrd"
    env = RecordRerun(gym.make("aifnav/SquaresNav-v0", observation_layout="side_by_side"), path)
    obs, _ = env.reset(seed=0)
    env.close()
    assert obs.shape == (80, 160, 3)
    camera = [c.to_record_batch() for c in RrdReader(path).stream() if str(c.entity_path) == "/camera"]
    assert len(camera) == 1
    assert _image_bytes(camera[0]) == [bytes(np.ascontiguousarray(obs[:, :80]).tobytes())]


def test_bad_arguments_are_clear_errors(tmp_path: Path) -> None:
    env = gym.make("aifnav/Squares-v0")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        open_recording(tmp_path / "missing" / "run.rrd")
    with pytest.raises(ValueError, match="exactly one"):
        open_recording()
    with pytest.raises(ValueError, match="exactly one"):
        log_rollout([], env)
    with pytest.raises(ValueError, match="step dicts of aifnav.rollout"):
        log_rollout([{"belief_m": [0.0, 0.0]}], env, tmp_path / "bad.rrd")
    with pytest.raises(TypeError, match="aifnav env"):
        RecordRerun(gym.make("CartPole-v1"), tmp_path / "cart.rrd")
    if hasattr(__import__("os"), "geteuid") and __import__("os").geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(PermissionError, match="not writable"):
            open_recording(ro / "run.rrd")


def test_recordings_of_the_same_run_hold_the_same_frames(tmp_path: Path) -> None:
    def frames(name: str) -> Any:
        env = RecordRerun(gym.make("aifnav/SparseRoom-v0"), tmp_path / name)
        env.reset(seed=4)
        for _ in range(3):
            env.step(np.array([0.5, 0.5], np.float32))
        env.close()
        batches = [c.to_record_batch() for c in RrdReader(tmp_path / name).stream() if str(c.entity_path) == "/camera"]
        return [f for b in batches for f in _image_bytes(b)]

    a = frames("a.rrd")
    assert len(a) == 4 and a == frames("b.rrd")


def test_an_unsupported_rerun_version_is_a_clear_error() -> None:
    check_version(rr.__version__)
    for bad in ("0.46.1", "1.0.0", "dev"):
        with pytest.raises(gym.error.DependencyNotInstalled, match="rerun-sdk"):
            check_version(bad)
