"""Benchmark of the timing layer: time-optimal retiming against uniform scaling of the plan.

Prints a table; run ``python benchmarks/bench_timing.py``. Per problem: the plan is solved from its
config, then retimed under the limits below with TOPPRA (closed-form fallback) and with the closed
form alone. Columns:

* ``planned``: the plan's own duration (constant ``|u|`` per segment);
* ``T_opt``: time-optimal total (rest to rest on every segment; TOPPRA, then the closed form);
* ``uni_vel``: one common factor on all planned durations, the smallest meeting every *velocity*
  limit (acceleration then unbounded at the corners);
* ``uni_feas``: one common factor on all planned durations, the smallest with which every segment
  can be run rest to rest under *all* limits (``max_i T*_i / T_i``);
* ``toppra s`` / ``closed s``: retiming wall time; ``sample s``: dense sampling with integrated
  states; ``fallbacks``: segments where TOPPRA fell back to the closed form; ``max viol``: largest
  relative limit violation over the dense samples.
"""

from __future__ import annotations

import platform
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stratopt.config import load_run  # noqa: E402
from stratopt.pipeline import solve_run  # noqa: E402
from stratopt.timing import (  # noqa: E402
    ClosedFormBackend,
    Limits,
    ToppraBackend,
    compare_uniform_scaling,
    retime,
)

SAMPLES_PER_SEGMENT = 25
RUNS = {
    # swing rates in rad/s and rad/s^2, lift rates in m/s and m/s^2
    "hexapod_constant": Limits(
        velocity={"u1": 1.0, "u2": 1.0, "u3": 0.5, "u4": 0.5},
        acceleration={"u1": 4.0, "u2": 4.0, "u3": 2.0, "u4": 2.0},
    ),
    # forward speed in m/s and m/s^2, turn rate in rad/s and rad/s^2
    "unicycle": Limits(velocity={"v": 0.5, "w": 1.0}, acceleration={"v": 1.0, "w": 2.0}),
}


def main() -> None:
    print(
        f"machine: {platform.machine()} {platform.processor() or ''}, {platform.system()}, "
        f"python {platform.python_version()}"
    )
    print(
        "versions: " + ", ".join(f"{p} {version(p)}" for p in ("numpy", "scipy", "sympy", "toppra"))
    )
    print()
    header = (
        f"{'config':<18}{'segments':>9}{'planned s':>11}{'T_opt s':>10}{'uni_vel s':>11}"
        f"{'uni_feas s':>13}{'toppra s':>10}{'closed s':>10}{'sample s':>10}{'fallbacks':>10}"
        f"{'max viol':>10}"
    )
    print(header)
    print("-" * len(header))
    for name, limits in RUNS.items():
        with tempfile.TemporaryDirectory() as tmp:
            out = solve_run(load_run(ROOT / "configs" / f"{name}.yaml"), Path(tmp))
        segs, system, x0 = out.plan.segments, out.system, out.plan.x0
        cmp = compare_uniform_scaling(segs, system, limits, backend=ToppraBackend(), x0=x0)
        t = time.perf_counter()
        retime(segs, system, limits, backend=ClosedFormBackend(), x0=x0)
        closed = time.perf_counter() - t
        res = retime(segs, system, limits, backend=ToppraBackend(), x0=x0)
        t = time.perf_counter()
        traj = res.sample(n_per_segment=SAMPLES_PER_SEGMENT)
        sample = time.perf_counter() - t
        viol = max(traj.max_relative_violation(limits).values())
        uni_vel = f"{cmp.uniform_velocity:.4g}" if cmp.uniform_velocity is not None else "-"
        print(
            f"{name:<18}{cmp.segments:>9}{cmp.planned:>11.4g}{cmp.time_optimal:>10.4g}"
            f"{uni_vel:>11}{cmp.uniform_feasible:>13.4g}{cmp.retiming_seconds:>10.2f}"
            f"{closed:>10.2f}{sample:>10.2f}{cmp.fallbacks:>10}{viol:>10.1g}"
        )
        worst = cmp.factor_feasible_segment
        if worst is not None:
            seg = segs[worst]
            print(
                f"{'':<18}uni_feas is set by segment {worst} ({seg.label}, planned "
                f"{seg.duration:.3g} s, minimum {res.rows[worst].minimum_duration:.3g} s)"
            )
    print()
    print("limits:")
    for name, limits in RUNS.items():
        print(f"  {name}: {limits.to_dict()}")


if __name__ == "__main__":
    main()
