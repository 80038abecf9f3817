"""Benchmark of the sweep engine: throughput (cases per second) with 1 and 2 workers.

Run ``python benchmarks/bench_sweep.py [--cases N]``. The batch is N seeded unicycle goals
(``configs/unicycle.yaml``, LS order 2, each case: build, solve, re-simulate, write plan.json,
trajectory.csv, path.png and report.md). It runs on the local process pool with 1 and 2 workers
and on a Dask ``LocalCluster`` (processes, one thread each) with 1 and 2 workers; every worker
keeps BLAS/OpenMP to one thread (no oversubscription on two cores).

Columns: ``cold s`` is the first sweep of the executor (fork server or Dask workers importing the
pipeline, the cluster already running); ``wall s`` the mean over ``--repeats`` later sweeps of the
batch into fresh output directories, from which ``cases/s`` and the ``speedup`` over 1 worker of
the same executor are computed; ``case s`` is the mean wall time of one case on its worker (if it
grows with the workers, the cores are shared with other processes: compare the load average).
Target: 2 workers at least 1.6 times the throughput of 1.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stratopt.sweep import run_sweep  # noqa: E402

DEFAULT_CASES = 16
DEFAULT_REPEATS = 2
WORKER_COUNTS = (1, 2)
TARGET_SPEEDUP = 1.6
WARMUP_CASES = 2
GOAL_RADIUS = 0.5
GOAL_SEED = 7
BASE = ROOT / "configs" / "unicycle.yaml"
#: Iterations of the pure-Python loop that measures how many cores are free right now.
BURN_ITERATIONS = 5_000_000
BURN_TASKS = 4


def burn(iterations: int) -> float:
    """A CPU-bound task of pure Python (no imports, no I/O); returns its wall time."""
    t0 = time.perf_counter()
    total = 0
    for i in range(iterations):
        total += i * i
    return time.perf_counter() - t0


def machine_parallelism() -> float:
    """Throughput of a 2-process pool over a 1-process pool on ``burn`` (2.0 on two free cores)."""
    walls = []
    for n in WORKER_COUNTS:
        with ProcessPoolExecutor(n) as pool:
            list(pool.map(burn, [1] * n))
            t0 = time.perf_counter()
            list(pool.map(burn, [BURN_ITERATIONS] * BURN_TASKS))
            walls.append(time.perf_counter() - t0)
    return walls[0] / walls[-1]


def write_sweep(directory: Path, name: str, cases: int) -> Path:
    """A sweep of ``cases`` seeded unicycle goals."""
    path = directory / f"{name}.yaml"
    path.write_text(
        f"name: {name}\nbase: {BASE}\nparameters:\n  planner.order: [2]\n"
        f"goals: {{count: {cases}, seed: {GOAL_SEED}, radius: {GOAL_RADIUS}, waypoint: 0, "
        f"states: [x, y, th]}}\n",
        encoding="utf-8",
    )
    return path


def timed(path: Path, output: Path, **kwargs) -> tuple[float, float]:
    """(sweep wall time, mean case wall time on its worker) of one sweep into a fresh directory."""
    shutil.rmtree(output, ignore_errors=True)
    t0 = time.perf_counter()
    result = run_sweep(path, output=output, **kwargs)
    wall = time.perf_counter() - t0
    if result.status != "ok" or result.skipped:
        raise SystemExit(f"benchmark sweep did not run cleanly: {result.message}")
    return wall, statistics.mean(r.wall_s for r in result.rows)


def measure(
    work: Path, cases: int, repeats: int, label: str, **kwargs
) -> tuple[float, float, float]:
    """(cold wall, mean warm wall, mean case time) of the batch on one executor."""
    warm_path = write_sweep(work, f"warm_{label}", WARMUP_CASES)
    cold, _ = timed(warm_path, work / f"out_warm_{label}", **kwargs)
    path = write_sweep(work, f"bench_{label}", cases)
    runs = [timed(path, work / f"out_{label}_{k}", **kwargs) for k in range(repeats)]
    return (
        cold,
        statistics.mean(w for w, _ in runs),
        statistics.mean(c for _, c in runs),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=DEFAULT_CASES)
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS)
    args = parser.parse_args()

    import distributed

    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {platform.system()}, "
        f"{os.cpu_count()} CPUs, load average {load}; python {platform.python_version()}"
    )
    print(
        "versions: "
        + ", ".join(
            f"{p} {version(p)}" for p in ("stratopt", "numpy", "scipy", "dask", "distributed")
        )
    )
    print(f"batch: {args.cases} unicycle goals (order 2), {args.repeats} timed sweeps each")
    print(
        f"free cores now: a pure-Python CPU loop runs {machine_parallelism():.2f}x faster on 2 "
        f"processes than on 1 (2.00 on an idle two-core machine)\n"
    )
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        work = Path(tmp)
        for n in WORKER_COUNTS:
            rows.append(
                ("process pool", n, *measure(work, args.cases, args.repeats, f"pool{n}", workers=n))
            )
        for n in WORKER_COUNTS:
            with distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            ) as cluster:
                timing = measure(
                    work, args.cases, args.repeats, f"dask{n}", scheduler=cluster.scheduler_address
                )
            rows.append(("dask LocalCluster", n, *timing))

    print("| executor | workers | cases | cold s | wall s | case s | cases/s | speedup |")
    print("|---|---|---|---|---|---|---|---|")
    single: dict[str, float] = {}
    verdicts = []
    for executor, n, cold, wall, case in rows:
        rate = args.cases / wall
        single.setdefault(executor, rate)
        speedup = rate / single[executor]
        print(
            f"| {executor} | {n} | {args.cases} | {cold:.2f} | {wall:.2f} | {case:.3f} | {rate:.2f} | "
            f"{speedup:.2f}x |"
        )
        if n == max(WORKER_COUNTS):
            ok = speedup >= TARGET_SPEEDUP
            verdicts.append(f"{executor}: {speedup:.2f}x ({'meets' if ok else 'below'} target)")
    print(f"\n2 workers vs 1 (target >= {TARGET_SPEEDUP}x): " + "; ".join(verdicts))
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"load average after: {load} (other processes compete for the cores when it exceeds 2)")


if __name__ == "__main__":
    main()
