"""The committed plans (``results/**/plan.json``) against the reference integrator and TOPPRA.

Run ``python benchmarks/check_committed_plans.py [--retiming] [--integrator] [PLAN ...]``
(both checks when neither is named; every committed plan when no plan is named).

``--retiming``
    Every plan of constant-input segments whose model declares ``limits:`` (or whose recorded
    retiming names its limits): the time-optimal duration of every moving segment by the exact
    closed form (stratopt's default retiming back end) and by TOPPRA
    (:func:`stratopt.timing.backend_agreement`): the largest and smallest relative excess of
    TOPPRA over the closed form, TOPPRA's fallbacks, and each back end's time.
``--integrator``
    Every plan: the boundary states of the verification integrator that ``HybridSimulator``
    uses against SciPy's DOP853 (rtol = atol = 1e-12) on the same segments: the largest
    difference relative to ``max(1, |x|)``, and the time of each
    (:func:`stratopt.simulate.integrator_agreement`).

The plans are read as ``stratopt retime`` reads them (the recorded model, or the manipulation
problem file they name).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def committed_plans() -> list[Path]:
    return sorted((ROOT / "results").glob("**/plan.json"))


def load(plan_file: Path):
    """``(plan, system)`` as ``stratopt retime`` loads them."""
    from stratopt.cli import _load_plan_and_system

    plan, _problem, _spec, system, _info = _load_plan_and_system(plan_file, None)
    return plan, system


def plan_limits(plan):
    """The limits of a plan: its model's ``limits:``, else those its retiming recorded."""
    from stratopt.timing import Limits

    data = (plan.model or {}).get("limits") or (plan.info.get("retiming") or {}).get("limits")
    return Limits.from_mapping(data, source="plan limits") if data else None


def check_retiming(files: list[Path]) -> None:
    from stratopt.timing import ClosedFormBackend, ToppraBackend, backend_agreement

    print(
        "| plan | segments | moving | TOPPRA / closed form - 1: min | max | fallbacks | "
        "closed form [ms] | TOPPRA [ms] |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for f in files:
        plan, system = load(f)
        limits = plan_limits(plan)
        if limits is None or any(s.is_ramp for s in plan.segments):
            continue
        a = backend_agreement(
            plan.segments, system, limits, ClosedFormBackend(), ToppraBackend(), plan.x0
        )
        print(
            f"| {f.parent.relative_to(ROOT / 'results')} | {a.segments} | {a.moving} | "
            f"{a.min_excess:.2e} | {a.max_excess:.2e} | {a.fallbacks} | "
            f"{1e3 * a.reference_seconds:.1f} | {1e3 * a.other_seconds:.1f} |"
        )


def check_integrator(files: list[Path]) -> None:
    from stratopt.simulate import integrator_agreement

    print(
        "| plan | segments | max rel. difference to DOP853 | DOP853 [ms] | verification "
        "integrator [ms] | its build [ms] | integrator |"
    )
    print("|---|---:|---:|---:|---:|---:|---|")
    for f in files:
        plan, system = load(f)
        a = integrator_agreement(system, plan.x0, plan.segments)
        print(
            f"| {f.parent.relative_to(ROOT / 'results')} | {len(plan.segments)} | "
            f"{a.max_relative:.2e} | {1e3 * a.reference_seconds:.1f} | "
            f"{1e3 * a.seconds:.1f} | {1e3 * a.build_seconds:.1f} | {a.integrator} |"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plans", nargs="*", type=Path)
    parser.add_argument("--retiming", action="store_true")
    parser.add_argument("--integrator", action="store_true")
    args = parser.parse_args(argv)
    files = [p.resolve() for p in args.plans] or committed_plans()
    both = not (args.retiming or args.integrator)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"load {', '.join(f'{v:.2f}' for v in os.getloadavg())}"
    )
    if args.retiming or both:
        check_retiming(files)
    if args.integrator or both:
        check_integrator(files)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
