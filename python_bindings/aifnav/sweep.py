"""Experiment sweeps: a grid of agent runs (world, seed, mode, K, agent
parameters) run as Ray tasks, one run per task, merged into one table.

A grid (:class:`Grid`, from a dict or a JSON/TOML file) expands into runs,
its product of ``worlds`` x ``modes`` x ``hypotheses`` (the global mode's K;
the thesis mode has none) x every combination of ``params`` x ``seeds``.
Each run (:func:`run_experiment`) builds the world's env, loads the agent
from the model bank, resets both (the env with the run's seed, the
global-mode agent from the cover of the area and with the run's seed as its
own, the thesis-mode agent at the true start pose, as the thesis ran it)
and calls the Rust rollout (:func:`aifnav.rollout`, the GIL released).

The output folder holds::

    sweep.json         the grid, its hash and the bank's (written first)
    records/<run>.json one record per finished run (written atomically)
    results.csv        every record, one row per run, sorted by run key
    results.parquet    the same table (when pyarrow is installed)
    timings.csv        wall and CPU seconds per run (not part of the results)
    report.md          a summary per group of runs

Runs are deterministic: the same grid gives a byte-identical
``results.csv`` whether run on Ray (any number of workers, any retries) or
in this process (``backend="local"``, ``--sequential``). A run is written
when its result reaches the driver, so a worker killed mid-run loses
nothing: Ray retries its task (``retries``, Ray's ``max_retries`` for
system failures) and the run is recorded once. A sweep started again on
its folder skips the runs already recorded; a folder of another grid (or
another bank) is refused before any task starts, as is an invalid grid.

Command line::

    python -m aifnav.sweep GRID.json --out runs/sweep              # local Ray instance, every core
    python -m aifnav.sweep GRID.json --out runs/sweep --workers 2
    python -m aifnav.sweep GRID.json --out runs/sweep --address auto   # the running cluster (ray start)
    python -m aifnav.sweep GRID.json --out runs/sweep --sequential     # this process, no Ray
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Union

import aifnav
from aifnav.envs import AifnavEnv

__all__ = [
    "Grid",
    "RunSpec",
    "SweepError",
    "SweepResult",
    "main",
    "run_experiment",
    "run_sweep",
]

#: The agent modes a grid may list.
MODES = ("thesis", "global")
#: The tasks a grid may run.
TASKS = ("localization", "navigation")
#: Agent keywords a grid sets through its axes, not through ``params``.
_AXIS_KEYWORDS = ("mode", "hypotheses", "seed", "global")
#: Success radii of localization (metres) reported per run.
LOCALIZATION_RADII_M = (0.10, 0.25)
#: Name of the manifest in a sweep's output folder.
MANIFEST = "sweep.json"
_MANIFEST_FORMAT = "aifnav-sweep-1"
_U64 = (1 << 64) - 1

Experiment = Callable[["RunSpec"], dict[str, Any]]
PathArg = Union[str, "os.PathLike[str]"]


class SweepError(ValueError):
    """A sweep that cannot start (an output folder of another sweep, a record
    that does not belong to its grid) or a run that failed."""


def _int(name: str, value: Any, minimum: int, maximum: int = _U64) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"grid: {name} must be an int, got {type(value).__name__} {value!r}")
    if not minimum <= value <= maximum:
        raise ValueError(f"grid: {name} = {value} must be within {minimum}..={maximum}")
    return value


def _list(name: str, value: Any) -> list[Any]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise TypeError(f"grid: {name} must be a list, got {type(value).__name__} {value!r}")
    if not value:
        raise ValueError(f"grid: {name} is empty")
    return list(value)


def _unique(name: str, values: list[Any]) -> None:
    seen = [json.dumps(v, sort_keys=True) for v in values]
    dup = sorted({s for s in seen if seen.count(s) > 1})
    if dup:
        raise ValueError(f"grid: {name} lists {', '.join(dup)} more than once")


def _json_value(name: str, value: Any) -> Any:
    """``value`` if it is plain JSON (numbers, strings, bools, lists, dicts of those)."""
    try:
        text = json.dumps(value, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise TypeError(f"grid: {name} = {value!r} is not a plain JSON value ({e})") from None
    return json.loads(text)


@dataclasses.dataclass(frozen=True)
class Grid:
    """A sweep's grid. Every field is plain JSON, so a grid is a JSON or TOML
    file (:meth:`load`) or a dict (:meth:`from_dict`); construction
    validates it without touching the bank (:meth:`check` does that).

    - ``bank``: the model bank directory (``aifnav train``'s); on a cluster
      it must be at this path on every node.
    - ``worlds``: built-in world names or world files, each a world of the bank.
    - ``seeds``: the env seeds (and the global mode's agent seeds): a list of
      distinct ints, or an int ``n`` for ``0..n-1``.
    - ``modes``: ``"global"`` and/or ``"thesis"``.
    - ``hypotheses``: the global mode's K values (ints >= 1).
    - ``params``: agent keyword -> list of values (``{"sigma_o": [5000,
      10000]}``), every combination is run; any keyword of
      :meth:`aifnav.Agent.load` but ``mode``, ``hypotheses``, ``seed``, ``global``.
    - ``task``: ``"localization"`` (default) or ``"navigation"``.
    - ``steps``: agent steps per run (the navigation episode may end sooner).
    """

    bank: str
    worlds: tuple[str, ...]
    seeds: tuple[int, ...]
    modes: tuple[str, ...] = ("global",)
    hypotheses: tuple[int, ...] = (32,)
    params: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    task: str = "localization"
    steps: int = 20

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Grid:
        """Validates ``data`` (the fields above) into a grid. Raises
        ``TypeError`` / ``ValueError`` naming the field for an unknown field, a
        wrong type, an empty or repeated list, an unknown mode or task, K <= 0,
        a negative seed, steps <= 0 or a parameter set by an axis."""
        if not isinstance(data, Mapping):
            raise TypeError(f"grid must be a mapping, got {type(data).__name__}")
        fields = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(str(k) for k in data if k not in fields)
        if unknown:
            raise ValueError(f"grid: unknown field(s) {', '.join(unknown)}; expected some of {', '.join(fields)}")
        for required in ("bank", "worlds", "seeds"):
            if required not in data:
                raise ValueError(f"grid: {required} is required")
        bank = data["bank"]
        if not isinstance(bank, (str, os.PathLike)):
            raise TypeError(f"grid: bank must be a path, got {type(bank).__name__}")
        worlds = _list("worlds", data["worlds"])
        for w in worlds:
            if not isinstance(w, (str, os.PathLike)):
                raise TypeError(f"grid: worlds must be names or paths, got {type(w).__name__} {w!r}")
        worlds = [os.fspath(w) for w in worlds]
        _unique("worlds", worlds)
        seeds_arg = data["seeds"]
        if isinstance(seeds_arg, int) and not isinstance(seeds_arg, bool):
            seeds = list(range(_int("seeds", seeds_arg, 1, 10_000_000)))
        else:
            seeds = [_int("seeds[]", s, 0) for s in _list("seeds", seeds_arg)]
            _unique("seeds", seeds)
        modes = _list("modes", data.get("modes", ["global"]))
        for m in modes:
            if m not in MODES:
                raise ValueError(f"grid: unknown mode {m!r}: expected {' or '.join(repr(x) for x in MODES)}")
        _unique("modes", modes)
        ks = [_int("hypotheses[]", k, 1, 1 << 20) for k in _list("hypotheses", data.get("hypotheses", [32]))]
        _unique("hypotheses", ks)
        params_arg = data.get("params", {})
        if not isinstance(params_arg, Mapping):
            raise TypeError(f"grid: params must be a mapping of agent keyword -> list, got {type(params_arg).__name__}")
        params = []
        for name in sorted(params_arg):
            if not isinstance(name, str):
                raise TypeError(f"grid: params keys must be str, got {name!r}")
            if name in _AXIS_KEYWORDS:
                raise ValueError(f"grid: params may not set {name!r}: the grid's {name} axis sets it")
            values = [_json_value(f"params.{name}[]", v) for v in _list(f"params.{name}", params_arg[name])]
            _unique(f"params.{name}", values)
            params.append((name, tuple(values)))
        task = data.get("task", "localization")
        if task not in TASKS:
            raise ValueError(f"grid: unknown task {task!r}: expected {' or '.join(repr(x) for x in TASKS)}")
        steps = _int("steps", data.get("steps", 20), 1, 100_000)
        return cls(
            bank=os.fspath(bank),
            worlds=tuple(worlds),
            seeds=tuple(seeds),
            modes=tuple(modes),
            hypotheses=tuple(ks),
            params=tuple(params),
            task=str(task),
            steps=steps,
        )

    @classmethod
    def load(cls, path: PathArg) -> Grid:
        """Reads a grid from a JSON file or (``.toml``) a TOML file."""
        p = Path(path)
        text = p.read_text(encoding="utf-8")
        if p.suffix == ".toml":
            import tomllib

            try:
                data = tomllib.loads(text)
            except tomllib.TOMLDecodeError as e:
                raise ValueError(f"grid file {p}: not valid TOML: {e}") from None
        else:
            try:
                data = json.loads(text)
            except json.JSONDecodeError as e:
                raise ValueError(f"grid file {p}: not valid JSON: {e}") from None
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """The grid as plain JSON (:meth:`from_dict` reads it back)."""
        return {
            "bank": self.bank,
            "worlds": list(self.worlds),
            "seeds": list(self.seeds),
            "modes": list(self.modes),
            "hypotheses": list(self.hypotheses),
            "params": {name: list(values) for name, values in self.params},
            "task": self.task,
            "steps": self.steps,
        }

    def runs(self) -> list[RunSpec]:
        """Every run of the grid, sorted by run key."""
        names = [name for name, _ in self.params]
        combos = [dict(zip(names, c)) for c in itertools.product(*(v for _, v in self.params))]
        runs = []
        for world, mode, params, seed in itertools.product(self.worlds, self.modes, combos, self.seeds):
            for k in self.hypotheses if mode == "global" else (None,):
                runs.append(
                    RunSpec(
                        bank=self.bank, world=world, seed=seed, mode=mode, hypotheses=k,
                        params=tuple(sorted(params.items())), task=self.task, steps=self.steps,
                    )
                )
        return sorted(runs, key=RunSpec.sort_key)

    def check(self) -> str:
        """Checks the grid against the bank and the worlds without running
        anything: the bank loads, every world builds and is a world of the bank
        (by name), and the agent accepts every (mode, K, params) combination.
        Returns the bank's fingerprint (the SHA-256 of ``bank.json`` and the
        model files it names). Raises ``FileNotFoundError`` (no bank, no world
        file), ``ValueError`` / ``TypeError`` (from the env and the agent,
        naming the value)."""
        fingerprint = bank_fingerprint(self.bank)
        agent = aifnav.Agent.load(self.bank)
        names = {}
        for world in self.worlds:
            env = AifnavEnv(world=world, task=self.task)
            name = env._core.world_name
            env.close()
            if name not in agent.worlds:
                raise ValueError(
                    f"grid: world {world!r} ({name}) is not a world of the bank {self.bank} "
                    f"(its worlds: {', '.join(agent.worlds)})"
                )
            if name in names:
                raise ValueError(f"grid: worlds {names[name]!r} and {world!r} are both the world {name}")
            names[name] = world
        seen = set()
        for spec in self.runs():
            combo = (spec.mode, spec.hypotheses, spec.params)
            if combo not in seen:
                seen.add(combo)
                aifnav.Agent.load(self.bank, **spec.agent_kwargs())
                AifnavEnv(world=spec.world, task=self.task, action_mode=_env_action_mode(spec.params)).close()
        return fingerprint


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a grid: what :func:`run_experiment` needs, picklable."""

    bank: str
    world: str
    seed: int
    mode: str
    hypotheses: int | None
    params: tuple[tuple[str, Any], ...]
    task: str
    steps: int

    def sort_key(self) -> tuple[Any, ...]:
        """The run's place in the table: world, mode, K, params (numbers by
        value), seed."""
        params = tuple((name, _value_key(v)) for name, v in self.params)
        return (self.world, self.mode, self.hypotheses or 0, params, self.seed)

    @property
    def run_id(self) -> str:
        """A file-safe name unique within the grid (its record's file name)."""
        k = "" if self.hypotheses is None else f"_K{self.hypotheses}"
        params = "".join(f"_{n}={json.dumps(v, sort_keys=True)}" for n, v in self.params)
        # A world file's path is not file-safe: its id gets a digest of the key (unique).
        raw = f"{self.world}_{self.mode}{k}{params}_seed{self.seed}"
        safe = "".join(c if c.isalnum() or c in "_-=.," else "-" for c in raw)
        if len(safe) > 120 or safe != raw:
            digest = hashlib.sha256(json.dumps(self.key_fields(), sort_keys=True).encode()).hexdigest()[:12]
            safe = f"{safe[:100]}_{digest}"
        return safe

    def key_fields(self) -> dict[str, Any]:
        """The run's key as the first columns of its row."""
        return {
            "world": self.world,
            "mode": self.mode,
            "hypotheses": self.hypotheses,
            "params": json.dumps(dict(self.params), sort_keys=True),
            "seed": self.seed,
        }

    def agent_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :meth:`aifnav.Agent.load` for this run."""
        kwargs: dict[str, Any] = dict(self.params)
        kwargs["mode"] = self.mode
        if self.mode == "global":
            kwargs["hypotheses"] = self.hypotheses
            kwargs["seed"] = self.seed
        return kwargs


def _value_key(v: Any) -> tuple[int, Any]:
    """An order over JSON values: bools, then numbers by value, strings, the rest by their JSON."""
    if isinstance(v, bool):
        return (0, int(v))
    if isinstance(v, (int, float)):
        return (1, float(v))
    if isinstance(v, str):
        return (2, v)
    return (3, json.dumps(v, sort_keys=True))


def _env_action_mode(params: Iterable[tuple[str, Any]]) -> str:
    """The env's action mode: the agent's (``params``' ``action_mode``, else
    the agent's default, absolute targets), so its actions fit the env."""
    mode = dict(params).get("action_mode", "absolute")
    return mode if isinstance(mode, str) else "absolute"


def bank_fingerprint(bank: PathArg) -> str:
    """SHA-256 of a bank's ``bank.json`` and of the model files it names (not
    of training logs or resume states). Raises ``FileNotFoundError`` without
    ``bank.json``, ``ValueError`` when it is not a bank index."""
    root = Path(bank)
    index_path = root / "bank.json" if root.is_dir() or not root.suffix else root
    root = index_path.parent
    if not index_path.is_file():
        raise FileNotFoundError(f"no model bank at {bank}: {index_path} does not exist (write one with aifnav train)")
    text = index_path.read_bytes()
    try:
        index = json.loads(text)
        stems = list(index["decoders"]) + ([index["classifier"]] if index.get("classifier") else [])
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{index_path} is not a model bank index: {e}") from None
    h = hashlib.sha256(text)
    for stem in stems:
        for suffix in (".safetensors", ".json"):
            f = root / f"{stem}{suffix}"
            if f.is_file():
                h.update(f.name.encode())
                h.update(f.read_bytes())
    return h.hexdigest()


def _float(x: Any) -> float | None:
    return None if x is None else float(x)


#: The 95% quantile of chi^2 with 2 degrees of freedom (-2 ln 0.05).
_CHI2_2_95 = -2.0 * math.log(0.05)


def _inside_95(covariance: Any, belief: Sequence[float], truth: Sequence[float]) -> bool | None:
    """Whether the true position lies inside the belief's 95% ellipse (of the
    position block of the reported covariance); ``None`` without one."""
    if not covariance:
        return None
    (a, b), (c, d) = covariance[0][:2], covariance[1][:2]
    det = a * d - b * c
    if not det > 0:
        return None
    dx, dy = truth[0] - belief[0], truth[1] - belief[1]
    m2 = (d * dx * dx - (b + c) * dx * dy + a * dy * dy) / det
    return bool(m2 <= _CHI2_2_95)


def _digest(steps: Iterable[Mapping[str, Any]]) -> str:
    """SHA-256 of every step's belief, free energy and hypotheses (their JSON):
    equal digests mean equal trajectories, bit for bit."""
    h = hashlib.sha256()
    for s in steps:
        part = {k: s.get(k) for k in ("belief_m", "free_energy", "mse", "action", "hypotheses", "covariance_m", "pose")}
        h.update(json.dumps(part, sort_keys=True, default=list).encode())
    return h.hexdigest()


def run_experiment(spec: RunSpec) -> dict[str, Any]:
    """Runs one grid run and returns its record (plain JSON; the run's key
    fields are added by the sweep): the final belief, the true pose, the
    final pose error, success within :data:`LOCALIZATION_RADII_M`, the final
    free energy, the steps run, in navigation the final distance to the goal
    and the env's success, and ``digest``, a hash of the whole trajectory.
    Deterministic: the same spec gives the same record in any process."""
    agent = aifnav.Agent.load(spec.bank, **spec.agent_kwargs())
    env = AifnavEnv(world=spec.world, task=spec.task, action_mode=_env_action_mode(spec.params))
    try:
        obs, info = env.reset(seed=spec.seed)
        truth = [float(x) for x in info["pose"]]
        x0, x1, y0, y1 = agent.area
        if spec.mode == "global":
            start = [(x0 + x1) / 2, (y0 + y1) / 2] + [0.0] * (agent.pose_dim - 2)
        else:
            start = truth[: agent.pose_dim]
        agent.reset(start)
        steps = aifnav.rollout(agent, env, spec.steps)
    finally:
        env.close()
    last = steps[-1]
    belief = [float(b) for b in last["belief_m"]]
    error = _float(last["pose_error_m"])
    record: dict[str, Any] = {
        "task": spec.task,
        "steps_run": len(steps),
        "start": "cover" if spec.mode == "global" else "truth",
        "truth_x": truth[0],
        "truth_y": truth[1],
        "truth_heading": truth[2],
        "belief_x": belief[0],
        "belief_y": belief[1],
        "belief_heading": belief[2] if len(belief) > 2 else None,
        "error_m": error,
    }
    for r in LOCALIZATION_RADII_M:
        record[f"within_{r:.2f}_m"] = error is not None and error <= r
    fe = last.get("free_energy") or {}
    record["free_energy"] = _float(fe.get("total"))
    record["sensory_free_energy"] = _float(fe.get("sensory"))
    record["mse"] = _float(last.get("mse"))
    record["inside_95_ellipse"] = _inside_95(last.get("covariance_m"), belief, truth)
    if spec.task == "navigation":
        acted = [s for s in steps if s["info"] is not None]
        final = acted[-1]["info"] if acted else info
        record["goal_distance_m"] = _float(final.get("distance"))
        record["is_success"] = bool(final.get("is_success", False))
    record["digest"] = _digest(steps)
    return record


def _execute(experiment: Experiment, spec: RunSpec) -> tuple[dict[str, Any], float, float]:
    """One run with its wall and CPU seconds (what a Ray task runs)."""
    wall, cpu = time.perf_counter(), time.process_time()
    record = experiment(spec)
    return record, time.perf_counter() - wall, time.process_time() - cpu


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did."""

    #: The output folder.
    out: Path
    #: Runs in the grid.
    runs: int
    #: Runs executed by this call.
    ran: int
    #: Runs found recorded by an earlier call and skipped.
    skipped: int
    #: Wall seconds of this call (checks, runs, merge).
    wall_s: float
    #: ``"ray"`` or ``"local"``.
    backend: str


def _write_atomic(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file in the same folder
    and a rename, so a reader sees the whole file or none."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _grid_hash(grid: Grid, bank_sha: str) -> str:
    text = json.dumps({"grid": grid.to_dict(), "bank_sha256": bank_sha}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _prepare_out(out: Path, grid: Grid, bank_sha: str, specs: list[RunSpec]) -> dict[str, dict[str, Any]]:
    """Creates the folder and its manifest, or checks an existing one is this
    grid's; returns the records already there, by run id."""
    grid_hash = _grid_hash(grid, bank_sha)
    manifest_path = out / MANIFEST
    records_dir = out / "records"
    if manifest_path.exists():
        try:
            manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
            theirs = manifest["grid_sha256"]
        except (ValueError, KeyError, TypeError) as e:
            raise SweepError(f"{manifest_path} is not a sweep manifest ({e}); use another --out") from None
        if theirs != grid_hash:
            raise SweepError(
                f"{out} holds another sweep (grid hash {theirs[:12]}, this grid's {grid_hash[:12]}: a different "
                f"grid or bank); use another --out, or delete that folder to start over"
            )
    elif out.exists() and not out.is_dir():
        raise SweepError(f"{out} is a file, not a folder; use another --out")
    elif out.exists() and any(out.iterdir()):
        raise SweepError(f"{out} is not empty and is not a sweep folder (no {MANIFEST}); use another --out")
    else:
        records_dir.mkdir(parents=True, exist_ok=True)
        manifest = {
            "format": _MANIFEST_FORMAT,
            "grid_sha256": grid_hash,
            "bank_sha256": bank_sha,
            "grid": grid.to_dict(),
            "runs": len(specs),
            "aifnav_version": aifnav.__version__,
        }
        _write_atomic(manifest_path, json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    records_dir.mkdir(exist_ok=True)
    by_id = {s.run_id: s for s in specs}
    done: dict[str, dict[str, Any]] = {}
    for f in sorted(records_dir.glob("*.json")):
        run_id = f.stem
        if run_id not in by_id:
            raise SweepError(f"{f} is not a run of this grid; the folder was changed by hand")
        try:
            done[run_id] = json.loads(f.read_text(encoding="utf-8"))
        except ValueError as e:
            raise SweepError(f"{f} is not a run record ({e}); delete it to run it again") from None
    return done


def _record_file(out: Path, spec: RunSpec, record: dict[str, Any], wall_s: float, cpu_s: float) -> dict[str, Any]:
    # The record's own key order is the table's column order.
    entry = {"run": spec.key_fields(), "record": record, "wall_s": wall_s, "cpu_s": cpu_s}
    _write_atomic(out / "records" / f"{spec.run_id}.json", json.dumps(entry) + "\n")
    return entry


def _run_local(
    specs: list[RunSpec], experiment: Experiment, out: Path
) -> None:
    for spec in specs:
        record, wall_s, cpu_s = _execute(experiment, spec)
        _record_file(out, spec, record, wall_s, cpu_s)


def _run_ray(
    specs: list[RunSpec], experiment: Experiment, out: Path, retries: int, address: str | None, workers: int | None
) -> None:
    import ray

    from aifnav.ray_session import one_cpu_task, ray_session

    with ray_session(address, workers) as one_thread:
        # One CPU per run and one rayon thread inside it: Ray schedules as many
        # runs as there are CPUs and each uses one.
        task = one_cpu_task(_execute, retries, one_thread)
        pending = {task.remote(experiment, spec): spec for spec in specs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    record, wall_s, cpu_s = ray.get(ref)
                except Exception as e:
                    for other in pending:
                        ray.cancel(other)
                    # A run's own exception arrives wrapped in RayTaskError; name the original.
                    cause = e.cause if isinstance(e, ray.exceptions.RayTaskError) and e.cause is not None else e
                    raise SweepError(
                        f"run {spec.run_id} failed: {type(cause).__name__}: {cause}; the runs recorded so far "
                        f"are kept, run the sweep again on {out} to resume"
                    ) from e
                _record_file(out, spec, record, wall_s, cpu_s)


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> list[str]:
    columns: list[str] = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow([_csv_value(row.get(c)) for c in columns])
    _write_atomic(path, buf.getvalue())
    return columns


def _write_parquet(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    table = pa.table({c: [row.get(c) for row in rows] for c in columns})
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


def _fmt(x: float, digits: int = 3) -> str:
    return "-" if math.isnan(x) else f"{x:.{digits}f}"


def _report(grid: Grid, rows: list[dict[str, Any]], timings: list[dict[str, Any]], result: SweepResult) -> str:
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["world"], row["mode"], row["hypotheses"], row["params"]), []).append(row)
    lines = [
        "# Sweep report",
        "",
        f"{len(rows)} runs: {len(grid.worlds)} world(s) x {len(grid.modes)} mode(s) x K {list(grid.hypotheses)} "
        f"(global mode) x {max(1, math.prod(len(v) for _, v in grid.params))} parameter combination(s) x "
        f"{len(grid.seeds)} seed(s); task {grid.task}, {grid.steps} steps per run; bank `{grid.bank}`. "
        "Global mode: beliefs from the cover of the area; thesis mode: started at the true pose.",
        "",
        "| world | mode | K | params | runs | within 0.10 m | within 0.25 m | median error m | mean error m |"
        + (" nav success | median goal distance m |" if grid.task == "navigation" else ""),
        "|---|---|---|---|---|---|---|---|---|" + ("---|---|" if grid.task == "navigation" else ""),
    ]
    for (world, mode, k, params), rs in groups.items():
        errors = [r["error_m"] for r in rs if r["error_m"] is not None and not math.isnan(r["error_m"])]
        line = (
            f"| {world} | {mode} | {'-' if k is None else k} | `{params}` | {len(rs)} | "
            f"{100 * sum(r['within_0.10_m'] for r in rs) / len(rs):.1f}% | "
            f"{100 * sum(r['within_0.25_m'] for r in rs) / len(rs):.1f}% | "
            f"{_fmt(statistics.median(errors) if errors else math.nan)} | "
            f"{_fmt(statistics.fmean(errors) if errors else math.nan)} |"
        )
        if grid.task == "navigation":
            dists = [r["goal_distance_m"] for r in rs if r["goal_distance_m"] is not None]
            line += (
                f" {100 * sum(r['is_success'] for r in rs) / len(rs):.1f}% |"
                f" {_fmt(statistics.median(dists) if dists else math.nan)} |"
            )
        lines.append(line)
    cpu = sum(t["cpu_s"] for t in timings)
    lines += [
        "",
        f"Run CPU time: {cpu:.1f} s in all (timings.csv per run). This call: {result.ran} run(s) executed, "
        f"{result.skipped} found recorded and skipped, backend {result.backend}, {result.wall_s:.1f} s wall.",
        "",
    ]
    return "\n".join(lines)


def _merge(out: Path, grid: Grid, specs: list[RunSpec], result: SweepResult) -> None:
    rows, timings = [], []
    for spec in specs:
        entry = json.loads((out / "records" / f"{spec.run_id}.json").read_text(encoding="utf-8"))
        rows.append({**spec.key_fields(), **entry["record"]})
        timings.append({**spec.key_fields(), "wall_s": entry["wall_s"], "cpu_s": entry["cpu_s"]})
    columns = _write_csv(out / "results.csv", rows)
    _write_parquet(out / "results.parquet", rows, columns)
    _write_csv(out / "timings.csv", timings)
    _write_atomic(out / "report.md", _report(grid, rows, timings, result))


def run_sweep(
    grid: Grid | Mapping[str, Any],
    out: PathArg,
    *,
    backend: str = "ray",
    workers: int | None = None,
    address: str | None = None,
    retries: int = 3,
    experiment: Experiment = run_experiment,
) -> SweepResult:
    """Runs ``grid`` into the folder ``out`` and merges the table and report.

    ``backend="ray"`` runs one Ray task per run (1 CPU each) on the Ray
    instance already initialised in this process, else on the cluster at
    ``address`` (``"auto"``: the one ``ray start`` runs here), else on a new
    local instance of ``workers`` CPUs (default: every core);
    ``backend="local"`` runs them one after another in this process. A worker
    that dies mid-run is retried up to ``retries`` times (Ray's
    ``max_retries``); an exception raised by a run is not retried: the sweep
    stops with :class:`SweepError` and keeps what was recorded.
    ``experiment`` is the function run per run (default
    :func:`run_experiment`); it must be deterministic and importable or
    picklable by Ray.

    Before any run: the grid is validated (:meth:`Grid.from_dict`,
    :meth:`Grid.check`) and ``out`` must be new, empty, or a folder of this
    same grid and bank (whose recorded runs are then skipped); otherwise
    ``SweepError`` / ``ValueError`` / ``TypeError`` / ``FileNotFoundError``.
    """
    t0 = time.perf_counter()
    if not isinstance(grid, Grid):
        grid = Grid.from_dict(grid)
    if backend not in ("ray", "local"):
        raise ValueError(f"backend = {backend!r}: expected 'ray' or 'local'")
    _int("retries", retries, 0, 1000)
    if workers is not None:
        _int("workers", workers, 1, 4096)
    if not callable(experiment):
        raise TypeError(f"experiment must be callable, got {type(experiment).__name__}")
    bank_sha = grid.check()
    specs = grid.runs()
    out = Path(out)
    done = _prepare_out(out, grid, bank_sha, specs)
    todo = [s for s in specs if s.run_id not in done]
    if todo:
        if backend == "local":
            _run_local(todo, experiment, out)
        else:
            _run_ray(todo, experiment, out, retries, address, workers)
    result = SweepResult(
        out=out, runs=len(specs), ran=len(todo), skipped=len(specs) - len(todo),
        wall_s=time.perf_counter() - t0, backend=backend,
    )
    _merge(out, grid, specs, result)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (``python -m aifnav.sweep``, ``aifnav-sweep``)."""
    p = argparse.ArgumentParser(
        prog="python -m aifnav.sweep",
        description="Run a grid of aifnav agent runs as Ray tasks and merge them into one table and report.",
    )
    p.add_argument("grid", type=Path, help="the grid, a JSON or TOML file (see aifnav.sweep.Grid)")
    p.add_argument("--out", type=Path, required=True, help="output folder (new, or this grid's to resume)")
    p.add_argument("--sequential", action="store_true", help="run every run in this process, without Ray")
    p.add_argument("--address", help="Ray cluster to join (e.g. auto, or HEAD_IP:6379); default: a new local instance")
    p.add_argument("--workers", type=int, help="CPUs of the new local Ray instance (default: every core)")
    p.add_argument("--retries", type=int, default=3, help="retries of a run whose worker died (default 3)")
    args = p.parse_args(argv)
    try:
        grid = Grid.load(args.grid)
        result = run_sweep(
            grid, args.out, backend="local" if args.sequential else "ray",
            workers=args.workers, address=args.address, retries=args.retries,
        )
    except (SweepError, ValueError, TypeError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(
        f"{result.runs} runs ({result.ran} run now, {result.skipped} resumed) in {result.wall_s:.1f} s "
        f"[{result.backend}]: {result.out / 'results.csv'}, {result.out / 'report.md'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
