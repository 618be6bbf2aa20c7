"""Rerun recordings: the files open with Rerun's own reader and hold what
the module docs promise."""

from __future__ import annotations

import json
import os
import subprocess
import sys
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


def _images(path: Path, entity: str) -> list[np.ndarray]:
    """The images of ``entity`` in the recording, in step order."""
    out = []
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) != entity:
            continue
        batch = chunk.to_record_batch()
        (buf,) = [n for n in batch.schema.names if n.endswith("Image:buffer")]
        for row in batch.column(buf).to_pylist():
            out.append(np.asarray(row[0], np.uint8))
    return out


def test_with_the_agent_a_rollout_records_predictions_errors_and_the_context(bank: Path, tmp_path: Path) -> None:
    agent = aifnav.Agent.load(bank, mode="global", hypotheses=4, context="vote")
    env = gym.make("aifnav/Squares-v0")
    env.reset(seed=1)
    agent.reset([0.0, 0.0])
    steps = aifnav.rollout(agent, env, 3)
    path = tmp_path / "run.rrd"
    log_rollout(steps, env, path, agent=agent)
    rows = _rows(path)
    n = len(steps)
    for entity in ("/prediction", "/error", "/metrics/image_mse", "/context/active", "/context/unknown"):
        assert rows.get(entity) == n, (entity, rows)
    # The classifier's probability of each of the bank's worlds.
    assert rows.get("/context/probability/squares") == n and rows.get("/context/probability/circles") == n
    # The prediction is the active decoder's image at the reported
    # hypothesis' prior, the one the step's image MSE was measured against.
    last = steps[-1]
    prior = last["hypotheses"][last["best"]]["prior_m"]
    expected = agent.predict(prior, context=last["context"]["active"])
    predictions = _images(path, "/prediction")
    assert len(predictions) == n
    assert bytes(predictions[-1].tobytes()) == bytes(expected.tobytes())
    camera = _images(path, "/camera")[-1].reshape(expected.shape).astype(np.float64)
    mse = float(np.mean((camera / 255.0 - expected.astype(np.float64) / 255.0) ** 2))
    # 8-bit rounding of the prediction moves the MSE by < 1/255 per pixel.
    assert abs(mse - last["mse"]) < 4e-3, (mse, last["mse"])


def test_the_evidence_filter_posterior_is_recorded_per_world(calibrated_bank: Path, tmp_path: Path) -> None:
    agent = aifnav.Agent.load(calibrated_bank, mode="global", hypotheses=4, context="evidence")
    env = gym.make("aifnav/Squares-v0")
    env.reset(seed=2)
    agent.reset([0.0, 0.0])
    steps = aifnav.rollout(agent, env, 2)
    out = tmp_path / "ev.rrd"
    log_rollout(steps, env, out, agent=agent)
    rows = _rows(out)
    for label in ("squares", "circles", "unknown"):
        assert rows.get(f"/context/posterior/{label}") == len(steps), (label, rows)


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
    if hasattr(os, "geteuid") and os.geteuid() != 0:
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


def test_the_cli_writes_a_recording_of_its_run(bank: Path, cli: Path, tmp_path: Path) -> None:
    out = tmp_path / "cli.rrd"
    cmd = [str(cli), "localize", "--models", str(bank), "--world", "squares", "--truth", "0.5,0.5"]
    cmd += ["--steps", "3", "--mode", "global", "--hypotheses", "4", "--rerun", str(out)]
    env = {**os.environ, "AIFNAV_PYTHON": sys.executable}
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    assert done.returncode == 0, done.stderr
    rows = _rows(out)
    for entity in ("/camera", "/prediction", "/error", "/map/hypotheses", "/metrics/free_energy", "/context/active"):
        assert rows.get(entity) == 3, (entity, rows)
    run = json.loads(out.with_suffix(".run.json").read_text())
    assert run["format"] == aifnav.recording.RUN_FORMAT and len(run["steps"]) == 3


def test_the_cli_refuses_a_recording_it_cannot_make_before_the_run(bank: Path, cli: Path, tmp_path: Path) -> None:
    base = [str(cli), "localize", "--models", str(bank), "--truth", "0.5,0.5", "--steps", "2"]
    env = {**os.environ, "AIFNAV_PYTHON": sys.executable}
    missing = subprocess.run(
        [*base, "--rerun", str(tmp_path / "no" / "run.rrd")], capture_output=True, text=True, env=env, check=False
    )
    assert missing.returncode != 0 and "does not exist" in missing.stderr
    # An interpreter without the aifnav package (Python in isolated mode
    # with no site-packages).
    lacking = tmp_path / "python-without-aifnav"
    lacking.write_text(f"#!/bin/sh\nexec {sys.executable} -I -S \"$@\"\n")
    lacking.chmod(0o755)
    no_pkg = subprocess.run(
        [*base, "--rerun", str(tmp_path / "run.rrd")],
        capture_output=True,
        text=True,
        env={**os.environ, "AIFNAV_PYTHON": str(lacking)},
        check=False,
    )
    assert no_pkg.returncode != 0 and "needs Python with the aifnav package" in no_pkg.stderr
    assert not (tmp_path / "run.rrd").exists()
