"""Ray, on a local instance of 2 CPUs: the envs registered with Ray's
registry and built inside a worker; sweeps (equal to the sequential run, a
killed worker's run retried and recorded once, resumed from the folder); a
bank trained one world per task."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import ray
from gymnasium.utils.env_checker import data_equivalence

import aifnav
from aifnav import bank_training, ray_envs, sweep

from conftest import MAKE_KWARGS

# The experiment wrappers below are defined here, so Ray must ship them by value.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[None]:
    """A local Ray instance of 2 CPUs for this module's tests."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def seeded_episode(env: gym.Env[Any, Any], seed: int, steps: int) -> list[Any]:
    """reset(seed) then ``steps`` seeded random actions (no reset on episode end)."""
    env.action_space.seed(seed)
    out: list[Any] = [env.reset(seed=seed)]
    for _ in range(steps):
        t = env.step(env.action_space.sample())
        out.append(t)
        if t[2] or t[3]:
            break
    return out


@ray.remote(num_cpus=1)
def episode_in_worker(env_id: str, config: dict[str, Any], seed: int, steps: int) -> tuple[int, list[Any]]:
    """Looks ``env_id`` up in Ray's registry (as an RLlib env runner does),
    builds it from ``config`` and runs a seeded episode: (worker pid, episode)."""
    creator = ray_envs.registered_env_creator(env_id)
    env = creator(config)
    try:
        return os.getpid(), seeded_episode(env, seed, steps)
    finally:
        env.close()


def test_every_env_id_is_registered_and_runs_in_a_worker_as_in_the_driver(ray_instance: None) -> None:
    ids = ray_envs.register_ray_envs()
    assert ids == sorted(aifnav.ENV_IDS)
    configs = {i: dict(MAKE_KWARGS[i]) for i in ids}
    configs["aifnav/SquaresNav-v0"]["action_mode"] = "absolute"
    refs = {i: episode_in_worker.remote(i, configs[i], 3, 4) for i in ids}
    for env_id, ref in refs.items():
        pid, got = ray.get(ref)
        assert pid != os.getpid()
        want = seeded_episode(gym.make(env_id, **configs[env_id]), 3, 4)
        assert len(got) == len(want) >= 2
        assert data_equivalence(got, want, exact=True), env_id


def test_bad_env_ids_and_configs_are_refused_in_the_driver_and_in_the_worker(ray_instance: None) -> None:
    with pytest.raises(ValueError, match="unknown aifnav env id 'aifnav/Nowhere-v0'.*aifnav/Squares-v0"):
        ray_envs.register_ray_envs(["aifnav/Nowhere-v0"])
    with pytest.raises(TypeError, match="env id must be a str"):
        ray_envs.register_ray_envs([3])  # type: ignore[list-item]
    with pytest.raises(FileNotFoundError, match="nowhere"):
        ray_envs.register_ray_envs(configs={"aifnav/World-v0": {"world": "nowhere"}})
    with pytest.raises(ValueError, match="unknown key.*'colour'.*expected some of world"):
        ray_envs.register_ray_envs(configs={"aifnav/Squares-v0": {"colour": "red"}})
    with pytest.raises(ValueError, match="max_step = -1.0 must be finite and > 0"):
        ray_envs.check_env_config("aifnav/Squares-v0", {"max_step": -1})
    with pytest.raises(ValueError, match="config given for aifnav/Circles-v0, which is not among"):
        ray_envs.register_ray_envs(["aifnav/Squares-v0"], configs={"aifnav/Circles-v0": {}})
    with pytest.raises(TypeError, match="must be a mapping"):
        ray_envs.check_env_config("aifnav/Squares-v0", ["world"])  # type: ignore[arg-type]
    # A worker given a bad config raises the env's own error, through Ray.
    ray_envs.register_ray_envs(["aifnav/World-v0"])
    with pytest.raises(FileNotFoundError, match="nowhere"):
        ray.get(episode_in_worker.remote("aifnav/World-v0", {"world": "nowhere"}, 0, 1))


@ray.remote(num_cpus=1)
def vector_batch_in_worker(env_id: str, config: dict[str, Any], seed: int, steps: int) -> tuple[str, list[Any]]:
    """The registered creator called as an RLlib env runner calls it with
    ``gym_env_vectorize_mode="vector_entry_point"`` (``num_envs`` in the
    config): (the env's class name, reset and seeded random batch steps)."""
    env = ray_envs.registered_env_creator(env_id)(config)
    try:
        env.action_space.seed(seed)
        out: list[Any] = [env.reset(seed=seed)]
        out += [env.step(env.action_space.sample()) for _ in range(steps)]
        return type(env).__name__, out
    finally:
        env.close()


def test_a_config_with_num_envs_builds_the_native_vector_env_in_a_worker(ray_instance: None) -> None:
    ray_envs.register_ray_envs(["aifnav/SquaresNav-v0"])
    config = {"action_mode": "absolute", "num_envs": 3}
    name, got = ray.get(vector_batch_in_worker.remote("aifnav/SquaresNav-v0", config, 5, 4))
    assert name == "AifnavVectorEnv"
    want_env = gym.make_vec("aifnav/SquaresNav-v0", num_envs=3, vectorization_mode="vector_entry_point",
                            action_mode="absolute")
    want_env.action_space.seed(5)
    want = [want_env.reset(seed=5)] + [want_env.step(want_env.action_space.sample()) for _ in range(4)]
    assert got[0][0]["image"].shape == (3, 80, 80, 3)
    assert data_equivalence(got, want, exact=True)
    with pytest.raises(TypeError, match="num_envs must be an int"):
        ray_envs.make_registered_env("aifnav/Squares-v0", {"num_envs": "3"})
    with pytest.raises(ValueError, match="num_envs = 0 must be >= 1"):
        ray_envs.make_vector_env("aifnav/Squares-v0", 0)


# --- sweeps -----------------------------------------------------------------


#: Runs of :func:`tiny_grid`.
TINY_RUNS = 8


def tiny_grid(bank: Path, seeds: int = 2) -> dict[str, Any]:
    """2 worlds x (global K = 4, thesis) x ``seeds`` seeds, 3 steps each."""
    return {
        "bank": str(bank),
        "worlds": ["squares", "circles"],
        "seeds": seeds,
        "modes": ["global", "thesis"],
        "hypotheses": [4],
        "steps": 3,
    }


@pytest.fixture(scope="module")
def sequential(bank: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny grid run in this process, without Ray (the reference)."""
    out = tmp_path_factory.mktemp("sequential")
    result = sweep.run_sweep(tiny_grid(bank), out, backend="local")
    assert (result.runs, result.ran, result.skipped) == (TINY_RUNS, TINY_RUNS, 0)
    return out


def record_files(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "records").iterdir())


def kill_worker_once(marker_dir: str, victims: frozenset[str], spec: sweep.RunSpec) -> dict[str, Any]:
    """Runs the experiment, then, on the first attempt of a victim run, kills
    this worker with SIGKILL before the result is returned: the run's work
    is done but lost, and Ray must run it again."""
    record = sweep.run_experiment(spec)
    marker = Path(marker_dir) / spec.run_id
    if spec.run_id in victims and not marker.exists():
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return record


def fail_on(victim: str, spec: sweep.RunSpec) -> dict[str, Any]:
    """Raises (an application error, which is not retried) on one run."""
    if spec.run_id == victim:
        raise RuntimeError(f"injected failure in {spec.run_id}")
    return sweep.run_experiment(spec)


def test_the_sweep_on_two_workers_equals_the_sequential_run(
    ray_instance: None, bank: Path, sequential: Path, tmp_path: Path
) -> None:
    result = sweep.run_sweep(tiny_grid(bank), tmp_path / "ray", backend="ray")
    assert (result.runs, result.ran, result.skipped, result.backend) == (TINY_RUNS, TINY_RUNS, 0, "ray")
    want = (sequential / "results.csv").read_bytes()
    assert (tmp_path / "ray" / "results.csv").read_bytes() == want
    assert record_files(tmp_path / "ray") == record_files(sequential)
    lines = want.decode().splitlines()
    assert len(lines) == TINY_RUNS + 1 and lines[0].startswith("world,mode,hypotheses,params,seed,")
    # Different seeds are different runs (the equality above is not vacuous).
    rows = [line.split(",") for line in lines[1:]]
    digest = lines[0].split(",").index("digest")
    assert len({r[digest] for r in rows}) == TINY_RUNS
    import pyarrow.parquet as pq

    assert pq.read_table(tmp_path / "ray" / "results.parquet").equals(pq.read_table(sequential / "results.parquet"))
    report = (tmp_path / "ray" / "report.md").read_text()
    assert "| squares | global | 4 | `{}` | 2 |" in report and "| circles | thesis | - | `{}` | 2 |" in report


def test_a_worker_killed_mid_sweep_loses_and_duplicates_no_run(
    ray_instance: None, bank: Path, sequential: Path, tmp_path: Path
) -> None:
    specs = sweep.Grid.from_dict(tiny_grid(bank)).runs()
    victims = frozenset({specs[1].run_id, specs[7].run_id})
    markers = tmp_path / "markers"
    markers.mkdir()
    out = tmp_path / "ray"
    experiment = functools.partial(kill_worker_once, str(markers), victims)
    result = sweep.run_sweep(tiny_grid(bank), out, backend="ray", retries=2, experiment=experiment)
    # Both victims' workers died once (their markers), and every run is recorded once.
    assert sorted(p.name for p in markers.iterdir()) == sorted(victims)
    assert result.ran == TINY_RUNS
    assert record_files(out) == record_files(sequential) and len(record_files(out)) == TINY_RUNS
    assert (out / "results.csv").read_bytes() == (sequential / "results.csv").read_bytes()
    # Without retries the killed worker's run fails the sweep, which keeps what it recorded.
    for m in markers.iterdir():
        m.unlink()
    with pytest.raises(sweep.SweepError, match=r"failed: .*Error.*run the sweep again on"):
        sweep.run_sweep(tiny_grid(bank), tmp_path / "no-retry", backend="ray", retries=0, experiment=experiment)


def test_a_failed_sweep_resumes_from_its_folder(
    ray_instance: None, bank: Path, sequential: Path, tmp_path: Path
) -> None:
    out = tmp_path / "sweep"
    specs = sweep.Grid.from_dict(tiny_grid(bank)).runs()
    victim = specs[-1].run_id
    with pytest.raises(sweep.SweepError, match=f"run {victim} failed: RuntimeError: injected failure in {victim}; the runs recorded"):
        sweep.run_sweep(tiny_grid(bank), out, backend="ray", experiment=functools.partial(fail_on, victim))
    recorded = record_files(out)
    assert f"{victim}.json" not in recorded
    mtimes = {name: (out / "records" / name).stat().st_mtime_ns for name in recorded}
    result = sweep.run_sweep(tiny_grid(bank), out, backend="ray")
    assert (result.ran, result.skipped) == (TINY_RUNS - len(recorded), len(recorded))
    # The runs recorded before were not run again.
    assert {name: (out / "records" / name).stat().st_mtime_ns for name in recorded} == mtimes
    assert (out / "results.csv").read_bytes() == (sequential / "results.csv").read_bytes()
    # A third call finds everything recorded and runs nothing.
    assert sweep.run_sweep(tiny_grid(bank), out, backend="ray").ran == 0


# --- a bank trained one world per task -----------------------------------------

TRAIN_LOCAL_CODE = """
import sys
from aifnav.bank_training import train_bank
train_bank(["squares", "circles"], sys.argv[1], profile="tiny", seed=3, epochs=2, backend="local", classifier=True)
"""


def test_a_bank_trained_one_task_per_model_equals_local_and_cli_training(
    ray_instance: None, cli: Path, tmp_path: Path
) -> None:
    out = tmp_path / "ray-bank"
    summaries = bank_training.train_bank(["squares", "circles"], out, profile="tiny", seed=3, epochs=2, classifier=True)
    decoders, classifier = summaries[:2], summaries[2]
    assert [(s["world"], s["class"], s["epochs"]) for s in decoders] == [("squares", 0, 2), ("circles", 1, 2)]
    assert all(np.isfinite(s["final_val_loss"]) and s["train_samples"] == 40 for s in decoders)
    assert classifier["worlds"] == ["squares", "circles"] and classifier["train_samples"] == 80
    assert 0.0 <= classifier["val_accuracy"] <= 1.0 and classifier["views_warning"] is None
    agent = aifnav.Agent.load(out, mode="global", hypotheses=2)
    assert agent.worlds == ["squares", "circles"] and agent.has_classifier
    env = aifnav.AifnavEnv(world="circles")
    env.reset(seed=0)
    agent.reset([0.0, 0.0])
    assert len(aifnav.rollout(agent, env, 1)) == 1
    # The same training in another process on one rayon thread (as each Ray task runs) gives the same weights.
    local = tmp_path / "local-bank"
    env_vars = {**os.environ, "RAYON_NUM_THREADS": "1"}
    subprocess.run([sys.executable, "-c", TRAIN_LOCAL_CODE, str(local)], check=True, env=env_vars)
    models = ("decoder-squares.safetensors", "decoder-circles.safetensors", "classifier.safetensors")
    for name in models:
        assert tensors(out / name) == tensors(local / name), name
    assert (out / "bank.json").read_bytes() == (local / "bank.json").read_bytes()
    # And the same as `aifnav train`'s bank of the same worlds, profile and seed: the pieces are its loops.
    cli_bank = tmp_path / "cli-bank"
    cmd = [str(cli), "train", "--world", "squares", "--world", "circles", "--profile", "tiny", "--seed", "3"]
    cmd += ["--epochs", "2", "--classifier", "yes", "--no-cache", "--quiet", "--check-runs", "0", "--out", str(cli_bank)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env_vars, check=False)
    assert done.returncode == 0, done.stderr
    for name in models:
        assert tensors(out / name) == tensors(cli_bank / name), name


def tensors(path: Path) -> tuple[Any, bytes]:
    """A safetensors file's tensor table and data, without its metadata (which
    holds the training's wall time)."""
    raw = path.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8 : 8 + n])
    header.pop("__metadata__", None)
    return header, raw[8 + n :]
