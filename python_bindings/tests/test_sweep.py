"""`aifnav.sweep` without Ray: grids, their bad values, output folders of
another sweep, the command line (the Ray runs are in test_ray.py)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import aifnav
from aifnav import sweep


def grid(bank_dir: Path, **changes: Any) -> dict[str, Any]:
    base: dict[str, Any] = {
        "bank": str(bank_dir),
        "worlds": ["squares"],
        "seeds": [0, 1],
        "modes": ["global"],
        "hypotheses": [2, 4],
        "params": {"sigma_o": [5000, 10000]},
        "steps": 2,
    }
    base.update(changes)
    return base


def test_a_grid_expands_into_its_sorted_product(bank: Path) -> None:
    g = sweep.Grid.from_dict(grid(bank, worlds=["squares", "circles"], modes=["thesis", "global"]))
    runs = g.runs()
    # circles/squares x (thesis: no K; global: K 2, 4) x 2 sigma_o x 2 seeds
    assert len(runs) == 2 * (1 + 2) * 2 * 2
    assert runs == sorted(runs, key=sweep.RunSpec.sort_key)
    assert len({r.run_id for r in runs}) == len(runs)
    assert runs[0].key_fields() == {
        "world": "circles", "mode": "global", "hypotheses": 2, "params": '{"sigma_o": 5000}', "seed": 0,
    }
    assert {r.hypotheses for r in runs if r.mode == "thesis"} == {None}
    assert runs[0].agent_kwargs() == {"sigma_o": 5000, "mode": "global", "hypotheses": 2, "seed": 0}
    assert sweep.Grid.from_dict(g.to_dict()) == g
    assert sweep.Grid.from_dict(grid(bank, seeds=3)).seeds == (0, 1, 2)
    # World files of one file name in two folders still get distinct run ids.
    by_path = sweep.Grid.from_dict(grid(bank, worlds=["a/squares.toml", "b/squares.toml"], hypotheses=[2], params={}))
    ids = [r.run_id for r in by_path.runs()]
    assert len(set(ids)) == len(ids) == 4 and all("/" not in i for i in ids)


#: Invalid grids: (case, change to a valid grid, exception, message regex).
#: ``docs/bad-input.md`` lists every case (``test_docs_list_every_grid_case``).
GRID_CASES: list[tuple[str, dict[str, Any], type[Exception], str]] = [
    ("grid_world_unknown", {"worlds": ["atlantis"]}, FileNotFoundError, "atlantis"),
    ("grid_world_not_in_bank", {"worlds": ["two_walls"]}, ValueError, r"world 'two_walls' \(two_walls\) is not a world of the bank"),
    ("grid_worlds_empty", {"worlds": []}, ValueError, "worlds is empty"),
    ("grid_world_repeated", {"worlds": ["squares", "squares"]}, ValueError, 'worlds lists "squares" more than once'),
    ("grid_worlds_not_list", {"worlds": "squares"}, TypeError, "worlds must be a list"),
    ("grid_k_zero", {"hypotheses": [0]}, ValueError, r"hypotheses\[\] = 0 must be within 1"),
    ("grid_k_negative", {"hypotheses": [-3]}, ValueError, r"hypotheses\[\] = -3 must be within 1"),
    ("grid_k_float", {"hypotheses": [2.5]}, TypeError, r"hypotheses\[\] must be an int, got float"),
    ("grid_k_bool", {"hypotheses": [True]}, TypeError, r"hypotheses\[\] must be an int, got bool"),
    ("grid_mode_unknown", {"modes": ["greedy"]}, ValueError, "unknown mode 'greedy'"),
    ("grid_task_unknown", {"task": "racing"}, ValueError, "unknown task 'racing'"),
    ("grid_seed_negative", {"seeds": [-1]}, ValueError, r"seeds\[\] = -1 must be within 0"),
    ("grid_seed_repeated", {"seeds": [1, 1]}, ValueError, "seeds lists 1 more than once"),
    ("grid_seed_count_zero", {"seeds": 0}, ValueError, "seeds = 0 must be within 1"),
    ("grid_steps_zero", {"steps": 0}, ValueError, "steps = 0 must be within 1"),
    ("grid_param_out_of_range", {"params": {"sigma_o": [-5]}}, ValueError, "sigma_o"),
    ("grid_param_unknown", {"params": {"sigmaa_o": [1.0]}}, ValueError, "sigmaa_o"),
    ("grid_param_is_an_axis", {"params": {"hypotheses": [8]}}, ValueError, "params may not set 'hypotheses'"),
    ("grid_param_nan", {"params": {"sigma_o": [float("nan")]}}, TypeError, "not a plain JSON value"),
    ("grid_param_not_list", {"params": {"sigma_o": 5000}}, TypeError, "params.sigma_o must be a list"),
    ("grid_field_unknown", {"colour": "red"}, ValueError, "unknown field"),
    ("grid_bank_missing", {"bank": "/nowhere/bank"}, FileNotFoundError, "no model bank at /nowhere/bank"),
]


@pytest.mark.parametrize(("case", "changes", "error", "match"), GRID_CASES, ids=[c[0] for c in GRID_CASES])
def test_an_invalid_grid_is_refused_before_any_run(
    bank: Path, tmp_path: Path, case: str, changes: dict[str, Any], error: type[Exception], match: str
) -> None:
    calls: list[sweep.RunSpec] = []

    def experiment(spec: sweep.RunSpec) -> dict[str, Any]:
        calls.append(spec)
        return sweep.run_experiment(spec)

    with pytest.raises(error, match=match):
        sweep.run_sweep(grid(bank, **changes), tmp_path / "out", backend="local", experiment=experiment)
    assert calls == []
    assert not (tmp_path / "out").exists()


def test_a_folder_of_another_sweep_is_refused_before_any_run(bank: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = sweep.run_sweep(grid(bank, hypotheses=[2], params={}), out, backend="local")
    assert first.ran == 2
    before = {p.name: p.stat().st_mtime_ns for p in (out / "records").iterdir()}
    calls: list[sweep.RunSpec] = []

    def experiment(spec: sweep.RunSpec) -> dict[str, Any]:
        calls.append(spec)
        return sweep.run_experiment(spec)

    with pytest.raises(sweep.SweepError, match=f"{out} holds another sweep .*a different grid or bank"):
        sweep.run_sweep(grid(bank, hypotheses=[2], params={}, seeds=[0, 1, 2]), out, backend="local", experiment=experiment)
    # The same grid on a bank retrained at the same path is another sweep too.
    own_bank = tmp_path / "own-bank"
    aifnav._core.write_untrained_bank(own_bank, ["squares", "circles"], classifier=True, seed=1)
    own = tmp_path / "own"
    sweep.run_sweep(grid(own_bank, hypotheses=[2], params={}, seeds=[0]), own, backend="local")
    aifnav._core.write_untrained_bank(own_bank, ["squares", "circles"], classifier=True, seed=2)
    with pytest.raises(sweep.SweepError, match="holds another sweep"):
        sweep.run_sweep(grid(own_bank, hypotheses=[2], params={}, seeds=[0]), own, backend="local", experiment=experiment)
    assert calls == []
    assert {p.name: p.stat().st_mtime_ns for p in (out / "records").iterdir()} == before
    moved = out
    # A folder that is not a sweep's, and a record that is not this grid's.
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(sweep.SweepError, match="is not empty and is not a sweep folder"):
        sweep.run_sweep(grid(bank), stranger, backend="local", experiment=experiment)
    (moved / "records" / "intruder.json").write_text("{}")
    with pytest.raises(sweep.SweepError, match="intruder.json is not a run of this grid"):
        sweep.run_sweep(grid(bank, hypotheses=[2], params={}), moved, backend="local", experiment=experiment)
    (moved / "sweep.json").write_text("not json")
    with pytest.raises(sweep.SweepError, match="is not a sweep manifest"):
        sweep.run_sweep(grid(bank, hypotheses=[2], params={}), moved, backend="local", experiment=experiment)
    assert calls == []
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(sweep.SweepError, match="is a file, not a folder"):
        sweep.run_sweep(grid(bank), tmp_path / "a-file", backend="local", experiment=experiment)
    with pytest.raises(ValueError, match="backend = 'dask'"):
        sweep.run_sweep(grid(bank), tmp_path / "b", backend="dask")
    with pytest.raises(ValueError, match="retries = -1"):
        sweep.run_sweep(grid(bank), tmp_path / "b", retries=-1)


def test_the_records_are_the_runs_of_the_rust_rollout(bank: Path, tmp_path: Path) -> None:
    """A record is the rollout's last step, checked against a rollout run by hand."""
    out = tmp_path / "out"
    sweep.run_sweep(grid(bank, hypotheses=[4], params={}, seeds=[5], modes=["global", "thesis"]), out, backend="local")
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["mode"], r["hypotheses"]) for r in rows] == [("global", "4"), ("thesis", "")]
    env = aifnav.AifnavEnv(world="squares", task="localization", action_mode="absolute")
    obs, info = env.reset(seed=5)
    for row, agent in zip(
        rows, [aifnav.Agent.load(bank, mode="global", hypotheses=4, seed=5), aifnav.Agent.load(bank, mode="thesis")]
    ):
        env.reset(seed=5)
        agent.reset([0.0, 0.0] if row["mode"] == "global" else list(info["pose"][:2]))
        last = aifnav.rollout(agent, env, 2)[-1]
        assert float(row["belief_x"]) == last["belief_m"][0] and float(row["belief_y"]) == last["belief_m"][1]
        assert float(row["error_m"]) == last["pose_error_m"]
        assert float(row["truth_x"]) == info["pose"][0] and row["steps_run"] == "2"
        assert row["within_0.25_m"] == ("true" if last["pose_error_m"] <= 0.25 else "false")
    assert (out / "report.md").read_text().startswith("# Sweep report")


def test_the_command_line_runs_a_grid_and_reports_bad_input(bank: Path, tmp_path: Path) -> None:
    grid_file = tmp_path / "grid.json"
    grid_file.write_text(json.dumps(grid(bank, hypotheses=[2], params={})))
    cmd = [sys.executable, "-m", "aifnav.sweep", str(grid_file), "--out", str(tmp_path / "out"), "--sequential"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "2 runs (2 run now, 0 resumed)" in done.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "2 runs (0 run now, 2 resumed)" in again.stdout
    toml_file = tmp_path / "grid.toml"
    toml_file.write_text(f'bank = "{bank}"\nworlds = ["squares"]\nseeds = 1\nhypotheses = [0]\n')
    bad = subprocess.run(cmd[:3] + [str(toml_file)] + cmd[4:], capture_output=True, text=True)
    assert bad.returncode == 2 and "error: grid: hypotheses[] = 0 must be within 1" in bad.stderr


def test_docs_list_every_grid_case() -> None:
    doc = (Path(__file__).resolve().parents[2] / "docs" / "bad-input.md").read_text()
    missing = [c[0] for c in GRID_CASES if f"| `{c[0]}` | sweep grid |" not in doc]
    assert not missing, f"docs/bad-input.md lacks rows for {missing}"
