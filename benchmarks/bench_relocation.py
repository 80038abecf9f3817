"""Relocation solve times: every committed relocation demo (models A and B) and the two-step stair (issue 15).

Usage (from the repository root)::

    python benchmarks/bench_relocation.py            # each config once
    python benchmarks/bench_relocation.py --repeat 3 configs/stair_climb.yaml

For each config: the model setup (load, strata, compiled fields), the planning by the one driver
(steps 1-6), the re-simulation check, and the total, in wall-clock seconds; the target is a
total of at most :data:`BUDGET` s on two cores. The exit status is 1 when a run does not converge,
its plan fails the check, or a total exceeds the budget.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from stratopt.config.relocation import load_run  # noqa: E402
from stratopt.manipulation.check import check_plan  # noqa: E402
from stratopt.manipulation.driver import RelocationDriver  # noqa: E402

BUDGET = 15.0
"""Largest accepted solve time of one relocation run (seconds, two cores)."""
CONFIGS = (
    "configs/stair_climb.yaml",
    "configs/stair_two_steps.yaml",
    "configs/stair_down.yaml",
    "configs/stair_ramp.yaml",
    "configs/regrasp.yaml",
    "configs/regrasp_collision.yaml",
    "configs/regrasp_simultaneous.yaml",
    "configs/regrasp_three_fingers.yaml",
)
"""The benchmarked runs (default): every committed relocation demo and the two-step stair."""


def bench(config: Path) -> tuple[float, float, float, bool]:
    """``(setup, plan, check)`` seconds and whether the run converged with a clean check."""
    t0 = time.perf_counter()
    run = load_run(config)
    run.model.system  # noqa: B018 - the symbolic setup happens here
    run.model.check_system  # noqa: B018
    t1 = time.perf_counter()
    res = RelocationDriver(run.model, run).plan()
    t2 = time.perf_counter()
    chk = check_plan(run.model, run.start, res.segments)
    t3 = time.perf_counter()
    return t1 - t0, t2 - t1, t3 - t2, res.success and chk.ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/bench_relocation.py")
    ap.add_argument("configs", nargs="*", default=list(CONFIGS))
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    bad = False
    print(f"{'config':<34} {'setup s':>8} {'plan s':>8} {'check s':>8} {'total s':>8}  ok")
    for cfg in args.configs:
        for _ in range(args.repeat):
            setup, plan, check, ok = bench(ROOT / cfg)
            total = setup + plan + check
            bad |= not ok or total > BUDGET
            print(f"{cfg:<34} {setup:8.2f} {plan:8.2f} {check:8.2f} {total:8.2f}  {ok}")
    return int(bad)


if __name__ == "__main__":
    sys.exit(main())
