"""Benchmark of the CasADi refinement: NLP size, build and solve times, warm vs cold starts.

Run: ``python benchmarks/bench_refine.py [--full] [--graph sx]`` (``--full`` adds the whole
1320-segment hexapod plan of configs/hexapod_constant_paper_rule.yaml; ``--graph`` picks the NLP
builder of :mod:`stratopt.refine.nlp`: ``blocks``, the default, or the inlined SX reference). Two
objectives on the same NLP: ``closeness`` (the default: effort 1e-6, closeness to the LS plan 1)
and ``effort`` (effort 1, closeness 0: the plain minimum-effort OCP, where the initial guess
matters most). ``build s`` is the longest NLP build (graph and ``nlpsol``) among a row's runs
(0 when all its solvers were cached).
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stratopt.config import load_run  # noqa: E402
from stratopt.pipeline import solve_run  # noqa: E402
from stratopt.refine import RefinementOptions, refine  # noqa: E402
from stratopt.refine import nlp as refine_nlp  # noqa: E402

CASES = [
    ("unicycle", "unicycle", None),
    ("kinematic_car", "kinematic_car", None),
    ("hexapod short (3 points)", "hexapod_constant_paper_plain", 3),
]
FULL_CASE = ("hexapod full (rule, 12 points)", "hexapod_constant_paper_rule", None)
OBJECTIVES = {
    "closeness": RefinementOptions(),
    "effort": RefinementOptions(effort_weight=1.0, warm_weight=0.0),
}
COLD = ("zeros", "linear", "noise")
SEED = 0


def _plan(config: str, described: int | None, directory: Path):
    t0 = time.perf_counter()
    out = solve_run(load_run(ROOT / "configs" / f"{config}.yaml"), directory)
    ls_time = time.perf_counter() - t0
    wps = out.plan.waypoints
    if described is not None:
        last = [i for i, w in enumerate(wps) if w.kind == "described"][described - 1]
        wps = wps[: last + 1]
    return out.system, out.plan.x0, out.plan.segments[: wps[-1].segment_end], wps, ls_time


def _cell(res) -> str:
    tag = "ok" if res.success else res.ipopt_status
    return f"{tag} {res.iterations} it {res.solve_time:.2f}s"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--full", action="store_true", help="add the 1320-segment hexapod plan")
    parser.add_argument(
        "--graph", choices=refine_nlp.GRAPHS, default=refine_nlp.GRAPH, help="NLP builder"
    )
    args = parser.parse_args()
    refine_nlp.GRAPH = args.graph
    import casadi
    import numpy
    import scipy

    print(
        f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
        f"{platform.system()} {platform.release()}; Python {platform.python_version()}, "
        f"casadi {casadi.__version__} (IPOPT/MUMPS), numpy {numpy.__version__}, "
        f"scipy {scipy.__version__}, sympy {md.version('sympy')}"
    )
    defaults = RefinementOptions()
    print(
        f"options: intervals_per_segment {defaults.intervals_per_segment}, max RK4 step "
        f"{defaults.max_step:g}, tol {defaults.tolerance:g}, constr_viol_tol "
        f"{defaults.constraint_tolerance:g}, max_iter {defaults.max_iterations}, seed {SEED}, "
        f"graph {args.graph}"
    )
    header = (
        "| problem | objective | segments | variables | constraints | LS s | build s | "
        "warm | zeros | linear | noise | residual before | after (warm) |"
    )
    print()
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    cases = [*CASES, FULL_CASE] if args.full else CASES
    with tempfile.TemporaryDirectory() as tmp:
        for label, config, described in cases:
            system, x0, segs, wps, ls_time = _plan(config, described, Path(tmp) / config)
            for objective, opts in OBJECTIVES.items():
                if objective == "effort" and config == FULL_CASE[1]:
                    continue
                warm = refine(segs, system, x0, wps, opts)
                colds = [refine(segs, system, x0, wps, opts, initial=c, seed=SEED) for c in COLD]
                build = max(r.build_time for r in (warm, *colds))
                print(
                    f"| {label} | {objective} | {len(segs)} | {warm.n_variables} | "
                    f"{warm.n_constraints} | {ls_time:.2f} | {build:.2f} | {_cell(warm)} | "
                    + " | ".join(_cell(r) for r in colds)
                    + f" | {warm.residual_before:.2e} | {warm.residual_after:.2e} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
