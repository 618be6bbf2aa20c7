"""The RL baseline comparison (examples/rl_baseline): the SB3 adapter over the
native vector env, the fixed pairs, a tiny end-to-end run, the privileged
PPO and pose-regression CNN baselines and the merged table. Skipped without
the `rl` extra (stable-baselines3, torch, matplotlib, safetensors)."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("matplotlib")

import aifnav  # noqa: E402
from conftest import REPO  # noqa: E402

sys.path.insert(0, str(REPO / "examples"))

from rl_baseline.cli import main  # noqa: E402
from rl_baseline.pairs import make_pairs, read_pairs, write_pairs  # noqa: E402
from rl_baseline.sb3_vec_env import NativeVecEnv  # noqa: E402


def test_adapter_gives_sb3_dones_terminal_observations_and_ignores_autoreset_actions() -> None:
    """Against the native env stepped alongside with the same actions: an
    ended sub-env is `done` with its terminal observation (and the truncation
    flag) in its info, the next step is the native autoreset (reward 0, the
    new episode's first frame), and the counter counts those steps."""
    kw = {"success_radius": 4.0, "max_episode_steps": 6}
    adapter = NativeVecEnv(3, world="squares", **kw)
    native = aifnav.AifnavVectorEnv(num_envs=3, world="squares", task="navigation", **kw)
    adapter.seed(7)
    obs = adapter.reset()
    ref, _ = native.reset(seed=7)
    assert all(np.array_equal(obs[k], ref[k]) for k in ("image", "goal"))
    rng = np.random.default_rng(0)
    pending = np.zeros(3, bool)
    ends = autoresets = truncations = 0
    for _ in range(30):
        actions = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        obs, rewards, dones, infos = adapter.step(actions)
        ref, ref_r, te, tr, _ = native.step(actions)
        assert all(np.array_equal(obs[k], ref[k]) for k in ("image", "goal"))
        np.testing.assert_allclose(rewards, ref_r, rtol=1e-6)
        assert rewards.dtype == np.float32 and isinstance(infos, list) and len(infos) == 3
        np.testing.assert_array_equal(dones, te | tr)
        for i in range(3):
            if pending[i]:
                assert rewards[i] == 0.0 and not dones[i] and infos[i]["step"] == 0
                autoresets += 1
            if dones[i]:
                assert np.array_equal(infos[i]["terminal_observation"]["image"], ref["image"][i])
                assert infos[i]["TimeLimit.truncated"] == bool(tr[i] and not te[i])
                truncations += infos[i]["TimeLimit.truncated"]
                ends += 1
            else:
                assert "terminal_observation" not in infos[i]
        pending = dones
    assert ends >= 6 and truncations >= 1
    assert adapter.autoreset_steps == autoresets and adapter.native_steps == 90
    assert adapter.get_attr("num_envs") == [3, 3, 3] and adapter.env_is_wrapped(object) == [False] * 3


def test_pairs_are_seeded_and_round_trip(tmp_path: Path) -> None:
    a, b = make_pairs(5, 123), make_pairs(5, 123)
    assert a == b and len({p.start for p in a}) == 5
    assert make_pairs(1, 124)[0] == a[1]
    for p in a:
        assert np.hypot(p.start[0] - p.goal[0], p.start[1] - p.goal[1]) >= 0.25
        assert all(-8 <= v <= 8 for v in (*p.start, *p.goal))
    write_pairs(tmp_path / "pairs.json", a)
    assert read_pairs(tmp_path / "pairs.json") == a
    (tmp_path / "other.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(ValueError, match="not an"):
        read_pairs(tmp_path / "other.json")


TINY = ["--num-envs", "2", "--n-steps", "32", "--batch-size", "32", "--n-epochs", "1", "--pairs-count", "1",
        "--eval-every", "64", "--checkpoint-every", "64", "--hypotheses", "2", "--no-progress"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 128-step comparison on an untrained model bank: (bank, out dir)."""
    tmp = tmp_path_factory.mktemp("rl")
    bank = tmp / "bank"
    aifnav._core.write_untrained_bank(bank, ["squares"], classifier=False, seed=0)
    out = tmp / "out"
    assert main(["--steps", "128", "--models", str(bank), "--out", str(out), *TINY]) == 0
    return bank, out


def test_tiny_comparison_writes_the_table_plot_and_curve(tiny_run: tuple[Path, Path]) -> None:
    """End to end on an untrained model bank (the loading and evaluation
    path, not the agent's accuracy) with a few hundred PPO steps."""
    _, out = tiny_run
    for name in ("rl_comparison.md", "rl_comparison.png", "learning_curve.csv", "results.json", "pairs.json",
                 "ppo_final.zip"):
        assert (out / name).stat().st_size > 0, name
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "latest.json", "latest.zip", "ppo_128_steps.zip", "ppo_64_steps.zip"]
    md = (out / "rl_comparison.md").read_text()
    policies = [line.split("|")[1].strip() for line in md.splitlines() if line.startswith("| ") and "---" not in line]
    assert policies == ["policy", "PPO", "random", "agent (thesis)", "agent (global, K = 2)"]
    with (out / "learning_curve.csv").open() as f:
        curve = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in curve] == [0, 64, 128]
    rows = json.loads((out / "results.json").read_text())["rows"]
    assert [r["episodes"] for r in rows] == [1, 1, 1, 1]
    for r in rows:
        assert len(r["final_distances_m"]) == 1 and all(d >= 0 for d in r["final_distances_m"])
        assert 0 <= r["success_025"] <= r["success_1m"] <= 1
        assert 0 < r["eval_env_steps"] <= 100
    assert rows[0]["train_steps"] == 128 and rows[1]["train_steps"] == 0
    # the untrained bank records no training
    assert rows[2]["train_seconds"] == 0.0
    assert read_pairs(out / "pairs.json") == make_pairs(1, 10_000)


def test_resume_continues_the_earlier_runs_ppo(tiny_run: tuple[Path, Path], tmp_path: Path) -> None:
    bank, first = tiny_run
    out = tmp_path / "resumed"
    argv = ["--steps", "64", "--resume", str(first), "--models", str(bank), "--out", str(out), "--no-global",
            "--sequential", *TINY]
    assert main(argv) == 0
    with (out / "learning_curve.csv").open() as f:
        assert [int(r["env_steps"]) for r in csv.DictReader(f)] == [0, 64, 128, 192]
    before = json.loads((first / "results.json").read_text())["rows"][0]
    after = json.loads((out / "results.json").read_text())["rows"][0]
    assert after["train_steps"] == 192 and after["train_seconds"] > before["train_seconds"]
    assert "Resumed from" in (out / "rl_comparison.md").read_text()


def tiny_dataset(path: Path, n: int = 40, seed: int = 0) -> Path:
    """A decoder dataset file of ``n`` frames at uniform positions (the
    layout ``aifnav train --data-cache`` writes)."""
    from safetensors.numpy import save_file

    env = gym.make("aifnav/Squares-v0")
    x0, x1, y0, y1 = env.unwrapped._core.area
    rng = np.random.default_rng(seed)
    uv = rng.uniform(0.05, 0.95, (n, 2))
    metres = np.stack([x0 + uv[:, 0] * (x1 - x0), y0 + uv[:, 1] * (y1 - y0)], axis=1)
    images = np.stack([env.unwrapped._core.render_at([*m, math.pi / 2]).transpose(2, 0, 1) for m in metres])
    env.close()
    save_file({"images": np.ascontiguousarray(images, np.uint8), "poses": uv.astype(np.float32),
               "poses_m": metres}, str(path))
    return path


def test_privileged_ppo_the_pose_cnn_and_their_merge_with_the_first_run(
    tiny_run: tuple[Path, Path], tmp_path: Path
) -> None:
    pytest.importorskip("safetensors")
    _, first = tiny_run
    out = tmp_path / "privileged"
    dataset = tiny_dataset(tmp_path / "frames.safetensors")
    argv = ["--steps", "64", "--observation", "pose", "--no-agents", "--pose-cnn", str(dataset),
            "--pose-cnn-train", "30", "--pose-cnn-epochs", "2", "--pairs", str(first / "pairs.json"),
            "--out", str(out), *TINY]
    assert main(argv) == 0
    rows = json.loads((out / "results.json").read_text())["rows"]
    assert [r["policy"] for r in rows] == ["PPO (privileged pose)", "random", "pose-regression CNN"]
    assert rows[2]["train_steps"] == 40 and "validation mean error" in rows[2]["train_note"]
    with (out / "learning_curve.csv").open() as f:
        curve = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in curve] == [0, 64]
    assert float(curve[0]["train_s"]) == pytest.approx(0.0, abs=1.0) and float(curve[1]["train_s"]) > 0
    assert 0 < float(curve[1]["train_cpu_s"])
    merged = tmp_path / "merged"
    assert main(["--merge", str(first), str(out), "--out", str(merged)]) == 0
    md = (merged / "fair_comparison.md").read_text()
    policies = [line.split("|")[1].strip() for line in md.splitlines() if line.startswith("| ") and "---" not in line]
    assert policies == ["policy", "PPO", "random", "agent (thesis)", "agent (global, K = 2)",
                        "PPO (privileged pose)", "pose-regression CNN"]
    assert (merged / "fair_comparison.png").stat().st_size > 0
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "results.json").write_text((out / "results.json").read_text())
    (tmp_path / "other" / "pairs.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(ValueError, match="pairs differ"):
        main(["--merge", str(first), str(tmp_path / "other"), "--out", str(merged)])


def test_a_run_stopped_before_its_end_resumes_from_its_last_curve_point(
    tiny_run: tuple[Path, Path], tmp_path: Path
) -> None:
    import shutil

    bank, first = tiny_run
    stopped = tmp_path / "stopped"
    shutil.copytree(first, stopped)
    # What a run killed before its end leaves: no final model, no results.
    (stopped / "ppo_final.zip").unlink()
    (stopped / "results.json").unlink()
    state = json.loads((stopped / "checkpoints" / "latest.json").read_text())
    assert state["env_steps"] == 128 and state["train_seconds"] > 0 and state["train_cpu_seconds"] > 0
    out = tmp_path / "resumed"
    argv = ["--steps", "64", "--resume", str(stopped), "--models", str(bank), "--out", str(out), "--no-global",
            "--sequential", *TINY]
    assert main(argv) == 0
    with (out / "learning_curve.csv").open() as f:
        curve = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in curve] == [0, 64, 128, 192]
    seconds = [float(r["train_s"]) for r in curve]
    assert seconds == sorted(seconds) and seconds[2] == pytest.approx(state["train_seconds"], abs=0.05)
    # An unfinished run merges with its last saved point as its PPO row.
    assert main(["--merge", str(stopped), "--out", str(tmp_path / "merged")]) == 0
    assert "128 env steps (the run's last saved point" in (tmp_path / "merged" / "fair_comparison.md").read_text()
    (stopped / "checkpoints" / "latest.zip").unlink()
    with pytest.raises(ValueError, match="neither a finished run"):
        main(["--resume", str(stopped), "--out", str(tmp_path / "again"), "--no-agents", *TINY])


def test_no_ppo_evaluates_only_the_other_rows(tiny_run: tuple[Path, Path], tmp_path: Path) -> None:
    bank, first = tiny_run
    out = tmp_path / "no-ppo"
    argv = ["--no-ppo", "--models", str(bank), "--no-global", "--sequential", "--pairs", str(first / "pairs.json"),
            "--out", str(out), *TINY]
    assert main(argv) == 0
    rows = json.loads((out / "results.json").read_text())["rows"]
    assert [r["policy"] for r in rows] == ["random", "agent (thesis)"]
    assert not (out / "checkpoints").exists()
