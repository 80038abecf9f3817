"""Benchmark of ``stratopt solve``: cold and warm wall times, LS step, refinement, sweep throughput.

Run ``python benchmarks/bench_solve.py [--repeats N] [--configs A.yaml B.yaml] [--sweep-cases N]``.

* **cold / warm solve**: wall time of ``stratopt solve CONFIG`` in a fresh process (``python -m
  stratopt``), cold with an empty cache directory (``STRATOPT_CACHE_DIR``, a new one per run), warm
  with the directory populated by a previous run; the median of ``--repeats`` runs each, and the
  ratio cold/warm. Both write every output (plan.json, CSVs, figures, report, animation); the plans
  are checked to be byte-identical.
* **phases**: one cold and one warm run of each config in a fresh process, timed phase by phase
  (imports, loading the config, symbolic setup, planning, re-simulation, retiming, writing the
  outputs), to show where the time of a warm solve goes (the floor the cache cannot remove).
* **LS step**: median wall time of one LS step (extended system, formal ODE, word) on the hexapod,
  in process, over the first waypoint's iterations repeated.
* **refinement**: the CasADi/IPOPT refinement time of ``configs/hexapod_constant_refined.yaml``
  (``timings["refinement"]`` of the pipeline, median over the repeats, in process).
* **sweep**: cases per second of a seeded unicycle sweep with 1 and 2 local workers, measured by
  :mod:`bench_sweep` (its process-pool measurement, reused, not duplicated).

Timings on a shared machine are noisy: the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

DEFAULT_CONFIGS = ("configs/hexapod_constant.yaml", "configs/unicycle.yaml")
REFINED_CONFIG = "configs/hexapod_constant_refined.yaml"
LS_CONFIG = "configs/hexapod_constant.yaml"
DEFAULT_REPEATS = 3
SWEEP_REPEATS = 1
LS_STEP_REPEATS = 20
TARGET_WARM_SPEEDUP = 5.0
TARGET_SWEEP_SPEEDUP = 1.6
PACKAGES = ("stratopt", "numpy", "scipy", "sympy", "casadi", "matplotlib", "toppra")
CACHE_DIR_ENV = "STRATOPT_CACHE_DIR"


def load_average() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (platform.processor() is often empty on Linux)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def solve_once(config: str, out: Path, cache_dir: Path) -> float:
    """Wall time of ``stratopt solve config`` in a fresh process with the given cache dir."""
    env = {**os.environ, CACHE_DIR_ENV: str(cache_dir)}
    cmd = [sys.executable, "-m", "stratopt", "solve", config, "-o", str(out), "-q"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0,):
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return wall


def cold_warm(config: str, work: Path, repeats: int) -> tuple[float, float]:
    """Median cold and warm wall times; checks that the plans are byte-identical."""
    colds, warms = [], []
    warm_cache = work / "warm-cache"
    plans = set()
    for k in range(repeats):
        out = work / f"cold{k}"
        colds.append(solve_once(config, out, work / f"cold-cache-{k}"))
        plans.add((out / "plan.json").read_bytes())
    solve_once(config, work / "populate", warm_cache)
    for k in range(repeats):
        out = work / f"warm{k}"
        warms.append(solve_once(config, out, warm_cache))
        plans.add((out / "plan.json").read_bytes())
    if len(plans) != 1:
        raise SystemExit(f"{config}: cold and warm plan.json differ")
    return statistics.median(colds), statistics.median(warms)


PHASE_SCRIPT = r"""
import json, sys, time
t0 = time.perf_counter()
import stratopt.cli  # what `stratopt solve` imports before it starts
from stratopt.config import load_run
from stratopt.pipeline import solve_run, write_outputs
from stratopt import cache
t1 = time.perf_counter()
run = load_run(sys.argv[1])
t2 = time.perf_counter()
outcome = solve_run(run, sys.argv[2])
t3 = time.perf_counter()
write_outputs(outcome, sys.argv[2])
t4 = time.perf_counter()
phases = {"imports": t1 - t0, "load config": t2 - t1}
phases.update({f"solve: {k}": v for k, v in outcome.timings.items()})
phases["solve: other"] = (t3 - t2) - sum(outcome.timings.values())
phases["write outputs"] = t4 - t3
phases["total (in process)"] = t4 - t0
phases["symbolic builds"] = float(sum(cache.BUILD_COUNTS.values()))
print(json.dumps(phases))
"""


def phases(config: str, work: Path) -> tuple[dict[str, float], dict[str, float]]:
    """Phase times of one cold and one warm run, each in a fresh process."""
    cache_dir = work / "phase-cache"
    out = []
    for label in ("cold", "warm"):
        env = {**os.environ, CACHE_DIR_ENV: str(cache_dir)}
        proc = subprocess.run(
            [sys.executable, "-c", PHASE_SCRIPT, config, str(work / f"phase-{label}")],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
        )
        if proc.returncode:
            raise SystemExit(f"phase run of {config} failed: {proc.stderr.strip()}")
        out.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def ls_step_time(repeats: int) -> tuple[float, int]:
    """Median seconds of one LS step on the hexapod (first waypoint), and the steps timed."""
    import numpy as np

    from stratopt.config import load_run
    from stratopt.pipeline import build_planner, build_system

    run = load_run(ROOT / LS_CONFIG)
    system, _ = build_system(run.problem)
    setup = build_planner(run, system)
    x0 = np.asarray(run.start, dtype=float)
    goal = np.asarray(run.waypoints[0].state, dtype=float)
    goal = x0 + (goal - x0) * (run.segmenter.initial_distance / np.linalg.norm(goal - x0))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        setup.planner.step(x0, goal)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), repeats


def refinement_time(repeats: int, work: Path) -> tuple[float, float, str]:
    """Median refinement seconds and median whole solve_run seconds of the refined config."""
    from stratopt.config import load_run
    from stratopt.pipeline import solve_run

    refine, total, status = [], [], ""
    for k in range(repeats):
        run = load_run(ROOT / REFINED_CONFIG)
        t0 = time.perf_counter()
        outcome = solve_run(run, work / f"refined{k}")
        total.append(time.perf_counter() - t0)
        refine.append(outcome.timings.get("refinement", float("nan")))
        status = outcome.plan.status
    return statistics.median(refine), statistics.median(total), status


def sweep_throughput(cases: int, work: Path) -> list[tuple[int, float, float]]:
    """(workers, cases/s, mean case s) with 1 and 2 local workers (bench_sweep's measurement)."""
    import bench_sweep

    rows = []
    for n in bench_sweep.WORKER_COUNTS:
        _, wall, case = bench_sweep.measure(work, cases, SWEEP_REPEATS, f"pool{n}", workers=n)
        rows.append((n, cases / wall, case))
    return rows


def main() -> None:
    import bench_sweep

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS)
    parser.add_argument("--configs", nargs="+", default=list(DEFAULT_CONFIGS))
    # the same batch as bench_sweep: with fewer cases process start-up weighs on the 2-worker row
    parser.add_argument("--sweep-cases", type=int, default=bench_sweep.DEFAULT_CASES)
    parser.add_argument("--skip-sweep", action="store_true", help="Leave out the sweep rows.")
    parser.add_argument("--skip-refine", action="store_true", help="Leave out the refinement row.")
    args = parser.parse_args()
    if args.repeats < 1 or args.sweep_cases < 1:
        raise SystemExit("--repeats and --sweep-cases must be >= 1")

    print(
        f"machine: {cpu_model()}, {platform.system()} {platform.machine()}, "
        f"{os.cpu_count()} CPUs; python {platform.python_version()}"
    )
    print("versions: " + ", ".join(f"{p} {_version(p)}" for p in PACKAGES))
    print(f"load average before: {load_average()}; median of {args.repeats} runs per cell\n")

    with tempfile.TemporaryDirectory(prefix="bench-solve-") as tmp:
        work = Path(tmp)
        # in-process measurements use a private cache too (never the user's)
        os.environ[CACHE_DIR_ENV] = str(work / "inprocess-cache")
        print("| config | cold solve s | warm solve s | cold / warm |")
        print("|---|---|---|---|")
        ratios = {}
        breakdowns = {}
        for k, config in enumerate(args.configs):
            sub = work / f"config{k}"
            sub.mkdir()
            cold, warm = cold_warm(config, sub, args.repeats)
            ratios[config] = cold / warm
            print(f"| {config} | {cold:.2f} | {warm:.2f} | {cold / warm:.2f}x |", flush=True)
            breakdowns[config] = phases(config, sub)

        for config, (cold, warm) in breakdowns.items():
            print(f"\nphases of {config} (seconds, one fresh process each)\n")
            print("| phase | cold | warm |")
            print("|---|---|---|")
            for name in cold:
                fmt = "{:.0f}" if name == "symbolic builds" else "{:.3f}"
                print(f"| {name} | {fmt.format(cold[name])} | {fmt.format(warm.get(name, 0))} |")

        step, count = ls_step_time(LS_STEP_REPEATS)
        print(
            f"\nLS step (hexapod, order 2, first segment): {step * 1e3:.2f} ms (median of {count})"
        )
        if not args.skip_refine:
            ref, total, status = refinement_time(args.repeats, work)
            print(
                f"refinement ({REFINED_CONFIG}): {ref:.2f} s of a {total:.2f} s solve_run "
                f"(median of {args.repeats}; status {status})"
            )
        sweep_ratio = None
        if not args.skip_sweep:
            import bench_sweep

            free = bench_sweep.machine_parallelism()
            rows = sweep_throughput(args.sweep_cases, work)
            print(f"\nsweep ({args.sweep_cases} unicycle goals, local process pool)\n")
            print("| workers | cases/s | case s | speedup |")
            print("|---|---|---|---|")
            for n, rate, case in rows:
                print(f"| {n} | {rate:.2f} | {case:.3f} | {rate / rows[0][1]:.2f}x |")
            sweep_ratio = rows[-1][1] / rows[0][1]
            print(
                f"\nfree cores at the time: a pure-Python CPU loop ran {free:.2f}x faster on 2 "
                f"processes than on 1 (2.00 on an idle two-core machine; bench_sweep)"
            )

    print("\ntargets:")
    for config, ratio in ratios.items():
        verdict = "meets" if ratio >= TARGET_WARM_SPEEDUP else "below"
        print(f"  warm solve of {config}: {ratio:.2f}x faster than cold ({verdict} 5x)")
    if sweep_ratio is not None:
        verdict = "meets" if sweep_ratio >= TARGET_SWEEP_SPEEDUP else "below"
        print(f"  sweep 2 workers / 1 worker: {sweep_ratio:.2f}x ({verdict} 1.6x)")
    print(f"load average after: {load_average()} (above 2 the two cores are shared)")


if __name__ == "__main__":
    main()
