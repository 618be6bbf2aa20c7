"""Sweep speed-up: one grid of global-localization runs in one process
(the anchor) and on a local Ray instance of 2 workers, side by side, with
a check that both give the same ``results.csv`` byte for byte; and the
same seeds dealt to as many plain processes as workers, started together
(no Ray): the machine's own scaling, which bounds what Ray can show.

    python python_bindings/ray_sweep_bench.py --bank runs/quick/models --runs 200 --out runs/ray-sweep

Prints a markdown table (wall seconds, runs per second, speed-up over the
anchor) with the CPU, the command and the load average before and after.
The anchor runs in a child process with ``RAYON_NUM_THREADS=1`` (one core,
as each Ray task runs); a second single-process row with the default
thread pool shows what the kernels' own threads give without Ray.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

ONE_PROCESS = """
import sys
from aifnav.sweep import run_sweep, Grid
result = run_sweep(Grid.load(sys.argv[1]), sys.argv[2], backend="local")
print(result.wall_s)
"""

ON_RAY = """
import sys
from aifnav.sweep import run_sweep, Grid
result = run_sweep(Grid.load(sys.argv[1]), sys.argv[2], backend="ray", workers=int(sys.argv[3]))
print(result.wall_s)
"""


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def timed(code: str, args: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall seconds of the whole child process, the sweep's own wall seconds)."""
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, *args], env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - t, float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bank", required=True, help="model bank directory")
    p.add_argument("--world", default="squares")
    p.add_argument("--runs", type=int, default=200, help="global-localization runs (seeds 0..N-1)")
    p.add_argument("--hypotheses", type=int, default=32)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, required=True, help="folder for the grid and the sweeps' outputs (replaced)")
    p.add_argument("--skip-threads", action="store_true", help="skip the single-process row with the default threads")
    p.add_argument("--skip-processes", action="store_true",
                   help="skip the row of plain processes (the machine's own scaling without Ray)")
    args = p.parse_args()
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    grid = {
        "bank": str(Path(args.bank).resolve()), "worlds": [args.world], "seeds": args.runs,
        "modes": ["global"], "hypotheses": [args.hypotheses], "steps": args.steps,
    }
    grid_file = args.out / "grid.json"
    grid_file.write_text(json.dumps(grid, indent=2) + "\n")
    one_thread = {**os.environ, "RAYON_NUM_THREADS": "1"}
    rows = []
    before = load()
    wall, inner = timed(ONE_PROCESS, [str(grid_file), str(args.out / "one-process")], one_thread)
    anchor = wall
    rows.append(("1 process, 1 thread (anchor)", wall, inner))
    if not args.skip_threads:
        env = {k: v for k, v in os.environ.items() if k != "RAYON_NUM_THREADS"}
        wall, inner = timed(ONE_PROCESS, [str(grid_file), str(args.out / "one-process-threads")], env)
        rows.append(("1 process, default rayon threads", wall, inner))
    wall, inner = timed(ON_RAY, [str(grid_file), str(args.out / "ray"), str(args.workers)], dict(os.environ))
    rows.append((f"Ray, {args.workers} local workers (1 CPU, 1 thread each)", wall, inner))
    if not args.skip_processes:
        # The machine's own scaling, without Ray: the grid's seeds dealt to
        # `workers` plain processes started together (1 thread each).
        procs, t = [], time.perf_counter()
        for k in range(args.workers):
            part = args.out / f"grid-{k}.json"
            part.write_text(json.dumps(dict(grid, seeds=list(range(k, args.runs, args.workers))), indent=2) + "\n")
            procs.append(subprocess.Popen([sys.executable, "-c", ONE_PROCESS, str(part), str(args.out / f"process-{k}")],
                                          env=one_thread, stdout=subprocess.PIPE, text=True))
        inner = max(float(p.communicate()[0].strip().splitlines()[-1]) for p in procs)
        if any(p.returncode for p in procs):
            raise SystemExit("a plain process of the scaling row failed")
        rows.append((f"{args.workers} plain processes, the seeds dealt between them (no Ray)",
                     time.perf_counter() - t, inner))
    after = load()
    want = (args.out / "one-process" / "results.csv").read_bytes()
    same = {
        name: (args.out / name / "results.csv").read_bytes() == want
        for name in ("one-process-threads", "ray")
        if (args.out / name).exists()
    }
    cmd = "python python_bindings/ray_sweep_bench.py " + " ".join(sys.argv[1:])
    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical CPUs; load average (1, 5, 15 min) before {before}, after {after}")
    print(f"command: {cmd}")
    print(
        f"grid: {args.runs} global-localization runs, world {args.world}, K = {args.hypotheses}, "
        f"{args.steps} steps, bank {args.bank}"
    )
    print()
    print("| how | wall s (process) | wall s (sweep) | runs/s | speed-up vs anchor |")
    print("| --- | --- | --- | --- | --- |")
    for name, wall, inner in rows:
        print(f"| {name} | {wall:.1f} | {inner:.1f} | {args.runs / wall:.2f} | {anchor / wall:.2f}x |")
    print()
    print(
        "results.csv byte-identical to the anchor's: "
        + ", ".join(f"{name}: {'yes' if ok else 'NO'}" for name, ok in same.items())
    )


if __name__ == "__main__":
    main()
