"""Benchmark of the Python API against the command line: a long-lived process replanning.

Run ``python benchmarks/bench_api.py [--goals N] [--seed S] [--configs A.yaml B.yaml]``.

For each config (default ``hexapod_constant`` and ``hexapod_constant_refined``), in one run on the
same machine:

* **cold CLI solve**: wall time of ``python -m stratopt solve CONFIG -o TMP`` in a fresh process
  (interpreter start, imports, config, model from the disk cache as it is, planning, re-simulation,
  every output written: plan.json, CSVs, figures, report, animation);
* **in-process first solve**: in this process, ``stratopt.Planner(stratopt.load_run(CONFIG))``
  (the model built or loaded from the cache once) plus ``planner.plan()`` of the config's own
  waypoints (the first import of the API is timed separately);
* **in-process re-solves**: ``planner.plan(goals, times=...)`` of ``--goals`` new paths, each the
  config's described waypoints with ``x, y`` moved by a seeded normal offset (standard deviation
  :data:`GOAL_SIGMA` m), the same times. Every plan is verified: ``plan()`` itself re-simulates the
  plan independently (SciPy DOP853 on the problem's dynamics, hybrid checks) as the CLI does; the
  column ``+simulate`` adds a second, explicit :meth:`PlanResult.simulate` and the check that its
  gap is within 1e-9 and no hybrid check failed. No file is written by a re-solve.

The speed-up is the cold CLI time divided by the median re-solve time (verification included).
The in-process first solve's plan.json is checked byte-identical to the CLI's. Timings on a shared
machine are noisy: the load average is printed before and after; ``--repeats N`` takes the median
of N cold CLI solves. The CPU times (user + system, of the child process for the CLI, of this
process for a re-solve) are printed beside the wall times: on a machine shared with other work
they move much less with its load than the wall times do.

With ``--baseline DIR`` (another checkout of stratopt, e.g. ``git worktree add /tmp/base main``
or ``git archive``), its cold CLI solve of the same config file (this tree's, into a sibling
output directory) is timed in the same run, alternating with this tree's, and its plan.json
compared byte for byte with this tree's: the "refined CLI solve 1.5 times faster with
byte-identical plan.json" of issue 16.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_CONFIGS = ("configs/hexapod_constant.yaml", "configs/hexapod_constant_refined.yaml")
DEFAULT_GOALS = 10
DEFAULT_SEED = 16
GOAL_SIGMA = 0.02
"""Standard deviation (m) of the seeded offsets of x and y of every described waypoint."""
VERIFY_TOLERANCE = 1e-9
TARGETS = {"hexapod_constant": 25.0, "hexapod_constant_refined": 10.0}
"""Issue 16's targets: re-solve at least this many times faster than the cold CLI solve."""
PACKAGES = ("stratopt", "numpy", "scipy", "sympy", "casadi", "toppra", "matplotlib")


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def cli_solve(config: str, out: Path, *extra: str, code: Path = ROOT) -> float:
    """Wall time of ``stratopt solve`` in a fresh process with the stratopt of ``code`` (by
    default this worktree's) on this worktree's config (and so problem) file.

    The process runs in ``code``: ``python -m`` puts the working directory first on
    ``sys.path``, ahead of ``PYTHONPATH``.
    """
    env = {**os.environ, "PYTHONPATH": str(code)}
    config_path = str((ROOT / config).resolve())
    cmd = [sys.executable, "-m", "stratopt", "solve", config_path, "-o", str(out), "-q", "--force"]
    cmd += list(extra)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=code, env=env, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{config}: stratopt solve exited {proc.returncode}: {proc.stderr}")
    CHILD_CPU[out] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed


CHILD_CPU: dict[Path, float] = {}
"""CPU time (user + system, s) of the last ``cli_solve`` into each output directory."""


def new_goals(run, rng) -> tuple[list[list[float]], list[float]]:
    """The run's waypoints with x and y moved by N(0, GOAL_SIGMA), and their times."""
    names = list(run.state_names)
    ix, iy = names.index("x"), names.index("y")
    goals, times = [], []
    for w in run.waypoints:
        state = list(w.state)
        state[ix] += float(rng.normal(0.0, GOAL_SIGMA))
        state[iy] += float(rng.normal(0.0, GOAL_SIGMA))
        goals.append(state)
        times.append(w.t)
    return goals, times


def bench(
    config: str,
    n_goals: int,
    seed: int,
    tmp: Path,
    repeats: int = 1,
    baseline: Path | None = None,
) -> dict:
    import numpy as np

    import stratopt

    name = Path(config).stem
    cli_dir = tmp / f"{name}_cli"
    base_dir = tmp / f"{name}_baseline"  # a sibling: plan.json's relative problem path matches
    plan_dir = tmp / f"{name}_plan_only"
    colds, base_colds, plan_onlys = [], [], []
    cold_cpus, base_cpus, plan_only_cpus = [], [], []
    for _ in range(repeats):
        if baseline is not None:
            base_colds.append(cli_solve(config, base_dir, code=baseline))
            base_cpus.append(CHILD_CPU[base_dir])
        colds.append(cli_solve(config, cli_dir))
        cold_cpus.append(CHILD_CPU[cli_dir])
        plan_onlys.append(cli_solve(config, plan_dir, "--outputs", "plan"))
        plan_only_cpus.append(CHILD_CPU[plan_dir])
    cold = statistics.median(colds)
    plan_only = statistics.median(plan_onlys)
    base_identical = (
        baseline is not None
        and (base_dir / "plan.json").read_bytes() == (cli_dir / "plan.json").read_bytes()
    )
    plan_only_identical = (plan_dir / "plan.json").read_bytes() == (
        cli_dir / "plan.json"
    ).read_bytes()
    t0 = time.perf_counter()
    run = stratopt.load_run(ROOT / config)
    planner = stratopt.Planner(run)
    build = time.perf_counter() - t0
    first = planner.plan()
    first_total = time.perf_counter() - t0
    api_dir = first.save(tmp / f"{name}_api")
    identical = (api_dir / "plan.json").read_bytes() == (cli_dir / "plan.json").read_bytes()
    rng = np.random.default_rng(seed)
    plan_times, total_times, errors, statuses, plan_cpus = [], [], [], [], []
    phases: dict[str, list[float]] = {}
    for _ in range(n_goals):
        goals, times = new_goals(run, rng)
        c1, t1 = time.process_time(), time.perf_counter()
        plan = planner.plan(goals, times=times)
        t2, c2 = time.perf_counter(), time.process_time()
        check = plan.simulate(VERIFY_TOLERANCE)
        t3 = time.perf_counter()
        if not check.ok:
            raise SystemExit(
                f"{name}: a re-solve failed its check: gap {check.gap:.3g}, {check.violations[:3]}"
            )
        plan_times.append(t2 - t1)
        plan_cpus.append(c2 - c1)
        total_times.append(t3 - t1)
        errors.append(plan.max_error)
        statuses.append(plan.status)
        for key, value in plan.outcome.timings.items():
            phases.setdefault(key, []).append(value)
    return {
        "name": name,
        "cold": cold,
        "build": build,
        "first": first_total,
        "first_plan": first.wall_time,
        "identical": identical,
        "resolve_median": statistics.median(plan_times),
        "resolve_range": (min(plan_times), max(plan_times)),
        "verified_median": statistics.median(total_times),
        "max_error": max(errors),
        "statuses": sorted(set(statuses)),
        "plan_only": plan_only,
        "plan_only_identical": plan_only_identical,
        "phases": {k: statistics.median(v) for k, v in phases.items()},
        "baseline": statistics.median(base_colds) if base_colds else None,
        "baseline_identical": base_identical,
        "colds": colds,
        "cold_cpu": statistics.median(cold_cpus),
        "baseline_cpu": statistics.median(base_cpus) if base_cpus else None,
        "plan_only_cpu": statistics.median(plan_only_cpus),
        "resolve_cpu": statistics.median(plan_cpus),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=list(DEFAULT_CONFIGS))
    parser.add_argument("--goals", type=int, default=DEFAULT_GOALS)
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--repeats", type=int, default=1, help="cold CLI solves per config")
    parser.add_argument(
        "--baseline", type=Path, default=None, help="another stratopt checkout to time its CLI"
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    baseline = args.baseline.resolve() if args.baseline is not None else None
    if baseline is not None and not (baseline / "stratopt" / "__init__.py").is_file():
        parser.error(f"--baseline {baseline}: not a stratopt checkout (no stratopt/__init__.py)")
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs, {platform.platform()}")
    print(
        f"python {platform.python_version()}; " + ", ".join(f"{p} {_version(p)}" for p in PACKAGES)
    )
    print(f"load average before: {load_average()} (a shared machine: timings are noisy)")
    t0 = time.perf_counter()
    import stratopt.api  # noqa: F401  (the in-process imports, once)

    print(f"in-process import of stratopt.api: {time.perf_counter() - t0:.2f} s")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_api_") as tmp:
        for config in args.configs:
            rows.append(bench(config, args.goals, args.seed, Path(tmp), args.repeats, baseline))
    print()
    print(f"{args.goals} re-solves per config (seed {args.seed}, x/y offsets sigma {GOAL_SIGMA} m)")
    print()
    print(
        "| config | cold CLI solve (s) | in-process first solve (s) [model build] | "
        "re-solve median (s) [min-max] | re-solve +simulate median (s) | speed-up cold/re-solve "
        "(+simulate) | target | max error | status | plan.json API == CLI |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        lo, hi = r["resolve_range"]
        speed = r["cold"] / r["resolve_median"]
        speed_v = r["cold"] / r["verified_median"]
        target = TARGETS.get(r["name"])
        print(
            f"| {r['name']} | {r['cold']:.2f} | {r['first']:.2f} [{r['build']:.2f}] | "
            f"{r['resolve_median']:.3f} [{lo:.3f}-{hi:.3f}] | {r['verified_median']:.3f} | "
            f"{speed:.1f} ({speed_v:.1f}) | {'-' if target is None else f'>= {target:g}'} | "
            f"{r['max_error']:.2e} | {', '.join(r['statuses'])} | "
            f"{'yes' if r['identical'] else 'NO'} |"
        )
    print()
    print("Re-solve phases (median s; the pipeline's own timings, plan() minus these is the API's")
    print("goal checks and the plan assembly):")
    for r in rows:
        parts = ", ".join(f"{k} {v:.3f}" for k, v in r["phases"].items())
        print(f"- {r['name']}: {parts}")
    print()
    print("CPU time (user + system; the cold CLI's child process, the re-solve's in this process):")
    print()
    print("| config | cold CLI CPU (s) | re-solve CPU median (s) | speed-up cold/re-solve (CPU) |")
    print("|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['name']} | {r['cold_cpu']:.2f} | {r['resolve_cpu']:.3f} | "
            f"{r['cold_cpu'] / r['resolve_cpu']:.1f} |"
        )
    print()
    print(
        "| config | cold CLI solve (s) [CPU] | cold CLI --outputs plan (s) [CPU] | ratio [CPU] | "
        "plan.json identical |"
    )
    print("|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['name']} | {r['cold']:.2f} [{r['cold_cpu']:.2f}] | {r['plan_only']:.2f} "
            f"[{r['plan_only_cpu']:.2f}] | {r['plan_only'] / r['cold']:.2f} "
            f"[{r['plan_only_cpu'] / r['cold_cpu']:.2f}] | "
            f"{'yes' if r['plan_only_identical'] else 'NO'} |"
        )
    if baseline is not None:
        print()
        print(f"Cold CLI solve against the baseline {baseline} (median of {args.repeats}):")
        print()
        print(
            "| config | baseline cold CLI (s) [CPU] | this tree cold CLI (s) [CPU] | speed-up "
            "[CPU] | plan.json identical |"
        )
        print("|---|---|---|---|---|")
        for r in rows:
            print(
                f"| {r['name']} | {r['baseline']:.2f} [{r['baseline_cpu']:.2f}] | "
                f"{r['cold']:.2f} [{r['cold_cpu']:.2f}] | {r['baseline'] / r['cold']:.2f} "
                f"[{r['baseline_cpu'] / r['cold_cpu']:.2f}] | "
                f"{'yes' if r['baseline_identical'] else 'NO'} |"
            )
    print()
    print(f"load average after: {load_average()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
