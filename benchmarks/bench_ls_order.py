"""Lafferriere-Sussmann planning time against the truncation order (issue 27, item 4).

Run ``python benchmarks/bench_ls_order.py [--config configs/kinematic_car.yaml] [--orders 3 4 5 6]
[--repeats 3]``.

For each order ``k`` a :class:`stratopt.Planner` is built with ``planner={"order": k}`` on the
config (its first waypoint is the goal, refinement off) and the goal is planned ``--repeats``
times in the same process; the table gives the median wall and CPU time of
:meth:`Planner.plan` (LS iterations, segmenter, time scaling and the plan's independent
re-simulation), the LS part alone (``timings["planning"]``), the plan's segment count and its
largest end-point error. The first solve of each order is not counted (it compiles the formal
ODE and the flows). The machine, versions and load are printed with the table.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import stratopt  # noqa: E402
from benchmarks.bench_replan import cpu_model  # noqa: E402

DEFAULT_CONFIG = "configs/kinematic_car.yaml"
DEFAULT_ORDERS = (3, 4, 5, 6)
DEFAULT_REPEATS = 3
PACKAGES = ("stratopt", "numpy", "scipy", "casadi", "sympy")


def measure(config: str, order: int, repeats: int) -> dict:
    run = stratopt.load_run(ROOT / config)
    planner = stratopt.Planner(run, planner={"order": order}, refine={"enabled": False})
    goal = run.waypoints[0].state
    planner.plan(goal)  # compiles what the order needs; not counted
    wall, cpu, ls, result = [], [], [], None
    for _ in range(repeats):
        c, t = time.process_time(), time.perf_counter()
        result = planner.plan(goal)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        ls.append(result.outcome.timings.get("planning", float("nan")))
    return {
        "order": order,
        "wall": statistics.median(wall),
        "cpu": statistics.median(cpu),
        "ls": statistics.median(ls),
        "segments": len(result.segments),
        "error": result.max_error,
        "success": result.success,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=DEFAULT_CONFIG)
    parser.add_argument("--orders", type=int, nargs="+", default=list(DEFAULT_ORDERS))
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS)
    args = parser.parse_args(argv)
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores; Python {platform.python_version()}")
    print("versions: " + ", ".join(f"{p} {version(p)}" for p in PACKAGES))
    print("load average before: " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    rows = [measure(args.config, k, args.repeats) for k in args.orders]
    print("load average after: " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"\n{args.config}, median of {args.repeats} plans per order\n")
    print(
        "| order | plan() wall [s] | plan() CPU [s] | LS + segmenter [s] | segments | max error | converged |"
    )
    print("|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(
            f"| {r['order']} | {r['wall']:.3f} | {r['cpu']:.3f} | {r['ls']:.3f} | {r['segments']} "
            f"| {r['error']:.2e} | {r['success']} |"
        )
    return 0 if all(r["success"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
