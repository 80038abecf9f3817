"""Benchmark of the LS planner: setup (symbolic + compiled) and one LS step per problem.

Prints a table; run ``python benchmarks/bench_planning.py``. "LS step" is one Lafferriere-Sussmann
step once compiled: fictitious inputs along the line, the formal ODE integrated (Chebyshev), the word
synthesised; "execute" runs that word on the real (stratified) system with the compiled RK4 flows;
"solve" is the whole iteration to the tolerance from the start to the config's first waypoint.
"""

from __future__ import annotations

import platform
import statistics
import sys
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stratopt.config import load_run  # noqa: E402
from stratopt.pipeline import build_planner  # noqa: E402
from stratopt.systems.strata import stratified_system_from_spec  # noqa: E402

CONFIGS = [
    "brockett",
    "chained4",
    "chained5",
    "unicycle",
    "kinematic_car",
    "hexapod_constant",
    "tetrapod_arc",
]
REPEATS = 50


def median_ms(fn, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main() -> None:
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {platform.system()}, "
        f"python {platform.python_version()}"
    )
    print(
        "versions: " + ", ".join(f"{p} {version(p)}" for p in ("numpy", "sympy", "casadi", "scipy"))
    )
    print()
    header = f"{'config':<18}{'m':>3}{'k':>3}{'s':>5}{'setup s':>9}{'LS step ms':>12}{'execute ms':>12}{'segments':>10}{'solve ms':>10}{'iters':>7}"
    print(header)
    print("-" * len(header))
    for name in CONFIGS:
        print(bench_config(name))


def bench_config(name: str) -> str:
    """One table row: setup, LS step, execution and whole-solve times of a config's first goal."""
    run = load_run(ROOT / "configs" / f"{name}.yaml")
    t0 = time.perf_counter()
    system = stratified_system_from_spec(run.problem)
    x0 = np.asarray(run.start, dtype=float)
    setup = build_planner(run, system)
    planner, executor, bsys = setup.planner, setup.executor, setup.planner.system
    goal = np.asarray(run.waypoints[0].state, dtype=float)
    step = planner.step(x0, goal)
    executor.execute(x0, step.word)
    setup = time.perf_counter() - t0
    step_ms = median_ms(lambda: planner.step(x0, goal))
    exe_ms = median_ms(lambda: executor.execute(x0, step.word), 20)
    results = []

    def solve() -> None:
        results.append(
            planner.solve(x0, goal, executor, run.planner.tolerance, run.planner.max_iterations)
        )

    solve_ms = median_ms(solve, 10)
    return (
        f"{name:<18}{bsys.m:>3}{planner.order:>3}{len(planner.basis):>5}{setup:>9.2f}"
        f"{step_ms:>12.2f}{exe_ms:>12.2f}{len(step.word):>10}{solve_ms:>10.1f}"
        f"{len(results[-1].steps):>7}"
    )


if __name__ == "__main__":
    main()
