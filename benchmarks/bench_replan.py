"""Benchmark of one re-plan cycle in a long-lived process: plan, refine, retime, verify (issue 27).

Run ``python benchmarks/bench_replan.py [--goals 20] [--cases unicycle kinematic_car hexapod]
[--json OUT.json]``.

In ONE process, through the Python API (:class:`stratopt.Planner`, :class:`stratopt.PlanResult`),
for each case a planner is built once and ``--goals`` seeded goals are solved one after another
(the case's comparison config with its ``refine:`` section off for ``plan()``, on for
``refine()``; the goals of that config, ``configs/compare/<case>.yaml``: its first waypoint
plus a seeded uniform offset of half-width ``compare.radius`` in the bottom stratum's tangent
directions, :func:`stratopt.compare.runner.sample_goals`). Per goal and phase (milliseconds):

``plan``
    :meth:`Planner.plan` of the goal: LS iterations and segmenter (``ls``), the time scaling and
    the plan's own independent re-simulation (``plan`` is the whole call).
``simulate``
    :meth:`PlanResult.simulate`: the explicit independent re-simulation of the LS plan with the
    hybrid checks and its gap (accepted at 1e-9).
``refine``
    :meth:`PlanResult.refine` with ``objective="effort"`` (the whole call: NLP structure, build
    when not cached, coarse start, IPOPT, the refined plan's independent re-simulation);
    ``ipopt`` is IPOPT's own wall time (``nlpsol`` statistic ``t_wall_total`` of every solve of
    the call, the coarse start's included; ``ipopt cpu`` the same for ``t_proc_total``) and
    ``build`` the time spent building NLPs for this goal (0 when the solvers were cached).
``retime``
    :meth:`PlanResult.retime` with ``motion="segments"`` (the rest-to-rest time-optimal timing of
    the refined plan's segments under the problem's ``limits:``).
``cycle``
    plan + simulate + refine + retime: what a replanning controller pays per goal for an
    effort-refined, timed and independently verified plan; ``plain cycle`` is plan + simulate +
    retime of the LS plan. ``cycle / ipopt`` is the ratio the issue's targets bound.
``time-refined`` (the first ``--time-goals`` goals, default 3: a solve takes seconds)
    :meth:`PlanResult.refine` with ``objective="time"``: the minimum-time motion with continuous
    inputs (:mod:`stratopt.motion`, its multistart, NLP builds, IPOPT solves and independent
    re-simulation ``check_motion``; the motion is timed, so nothing is retimed). Its cycle is
    plan + simulate + that call, its IPOPT time the ``t_wall_total`` (``t_proc_total``) of every
    solve of the motion (``MotionResult.ipopt_wall_time``, ``ipopt_proc_time``).

A cold-started CasADi ``Opti`` multiple-shooting peer, written here independently of stratopt
(N = ``--peer-n`` intervals of constant inputs, one RK4 step each, ``min sum |u|^2 dt`` at the LS
plan's duration, ``x(0) = x0``, ``x(T) = goal``, straight-line state guess and seeded small input
noise), solves the same goals for the unicycle and the car (the car with the same ``|phi| <= 1.2``
bound as stratopt's refinement); its ``solve`` is ``opti.solve()`` (the problem is built once,
goal, start and duration are Opti parameters) and ``verify`` the same independent re-simulation
stratopt's plans get (:class:`stratopt.simulate.HybridSimulator` of its piecewise-constant inputs)
with the end-point error. ``peer effort / stratopt effort - 1`` compares the objectives.

The machine (CPU, cores), the versions and the load average (before and after) are printed. On a
machine shared with other work the wall times move with its load; medians over the goals are
printed with the worst goal, and the CPU times of this process (``time.process_time``) beside
the wall times, with the ratio of the cycle's CPU time to IPOPT's own (``t_proc_total``): they
move much less with the load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import stratopt  # noqa: E402
from stratopt.compare.runner import sample_goals  # noqa: E402
from stratopt.plan import Segment  # noqa: E402
from stratopt.simulate import HybridSimulator  # noqa: E402

DEFAULT_GOALS = 20
DEFAULT_TIME_GOALS = 3
"""Goals of the time-refined row (the minimum-time motion takes 1-30 s per goal)."""
PACKAGES = ("stratopt", "numpy", "scipy", "casadi", "toppra", "sympy")
VERIFY_TOLERANCE = 1e-9
"""Largest accepted gap of a re-simulation and end-point error of a converged plan."""
PEER_INTERVALS = 100
PEER_NOISE = 1e-2
"""Standard deviation of the peer's seeded initial input guess (the zero guess is degenerate)."""
PEER_SEED = 27
PHI_BOUND = 1.2
"""|phi| <= 1.2 on the car (configs/compare/kinematic_car.yaml: without it the effort optimum
drives phi through pi/2, where tan(phi) is infinite)."""

CASES = {
    "unicycle": {"config": "configs/compare/unicycle.yaml", "peer": True, "constraints": None},
    "kinematic_car": {
        "config": "configs/compare/kinematic_car.yaml",
        "peer": True,
        "constraints": {"state_bounds": {"phi": [-PHI_BOUND, PHI_BOUND]}},
    },
    "hexapod": {"config": "configs/compare/hexapod.yaml", "peer": False, "constraints": None},
}
MS = 1e3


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


# ------------------------------------------------------------------------------ the peer
class OptiPeer:
    """Direct multiple shooting with CasADi ``Opti``, written independently of stratopt.

    ``min sum_k |U_k|^2 h`` with ``h = T / N``, ``X_{k+1} = RK4(f, X_k, U_k, h)``, ``X_0 = x0``,
    ``X_N = goal``, optional ``|x_i| <= b_i`` at every node; ``T``, ``x0`` and the goal are
    parameters, so the problem is built once and re-solved per goal.
    """

    def __init__(self, system, bounds: dict[str, float] | None, intervals: int) -> None:
        import casadi as ca

        self.ca = ca
        self.n, self.m = system.n, len(system.inputs)
        self.N = intervals
        self.system = system
        stratum = next(iter(system.strata))
        self.stratum = stratum
        f = self._rhs(system, stratum)
        t0 = time.perf_counter()
        opti = ca.Opti()
        X = opti.variable(self.n, self.N + 1)
        U = opti.variable(self.m, self.N)
        T = opti.parameter()
        x0 = opti.parameter(self.n)
        goal = opti.parameter(self.n)
        h = T / self.N
        for k in range(self.N):
            xk, uk = X[:, k], U[:, k]
            k1 = f(xk, uk)
            k2 = f(xk + h / 2 * k1, uk)
            k3 = f(xk + h / 2 * k2, uk)
            k4 = f(xk + h * k3, uk)
            opti.subject_to(X[:, k + 1] == xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        opti.subject_to(X[:, 0] == x0)
        opti.subject_to(X[:, self.N] == goal)
        for name, b in (bounds or {}).items():
            i = list(system.state_names).index(name)
            opti.subject_to(opti.bounded(-b, X[i, :], b))
        opti.minimize(ca.sumsqr(U) * h)
        opti.solver(
            "ipopt",
            {"print_time": False, "record_time": True},
            {"print_level": 0, "sb": "yes", "max_iter": 3000, "tol": 1e-10},
        )
        self.opti, self.X, self.U, self.T, self.x0, self.goal = opti, X, U, T, x0, goal
        self.build_time = time.perf_counter() - t0
        self.rng = np.random.default_rng(PEER_SEED)

    @staticmethod
    def _rhs(system, stratum):
        """``f(x, u)`` of the stratum's dynamics as a CasADi function, from the model's
        expressions (SymPy -> CasADi through lambdify with CasADi's functions)."""
        import casadi as ca
        import sympy as sp

        dyn = system.substituted(system.strata[stratum].dynamics)
        xs, us = ca.SX.sym("x", system.n), ca.SX.sym("u", len(system.inputs))
        fn = sp.lambdify(list(system.states) + list(system.inputs), list(dyn), modules=[ca])
        out = fn(*[xs[i] for i in range(system.n)], *[us[j] for j in range(len(system.inputs))])
        return ca.Function("f", [xs, us], [ca.vertcat(*out)])

    def solve(self, x0: np.ndarray, goal: np.ndarray, duration: float) -> dict:
        opti = self.opti
        opti.set_value(self.T, duration)
        opti.set_value(self.x0, x0)
        opti.set_value(self.goal, goal)
        s = np.linspace(0.0, 1.0, self.N + 1)
        opti.set_initial(self.X, np.outer(x0, 1 - s) + np.outer(goal, s))
        opti.set_initial(self.U, self.rng.normal(0.0, PEER_NOISE, (self.m, self.N)))
        t0 = time.perf_counter()
        try:
            sol = opti.solve()
            ok = True
            u = np.asarray(sol.value(self.U)).reshape(self.m, self.N)
        except RuntimeError:
            ok = False
            u = np.asarray(opti.debug.value(self.U)).reshape(self.m, self.N)
        solve = time.perf_counter() - t0
        stats = opti.stats()
        h = duration / self.N
        return {
            "ok": ok and stats.get("success", False),
            "solve": solve,
            "ipopt": float(stats.get("t_wall_total", float("nan"))),
            "iterations": int(stats.get("iter_count", 0)),
            "effort": float(np.sum(u**2) * h),
            "segments": [
                Segment(self.stratum, h, tuple(float(v) for v in u[:, k])) for k in range(self.N)
            ],
        }


# ------------------------------------------------------------------------------ the cycle
def _refinement(result) -> object:
    return result.outcome.refinement


def run_case(name: str, n_goals: int, peer_n: int, time_goals: int = 0) -> dict:
    case = CASES[name]
    run = stratopt.load_run(ROOT / case["config"])
    options: dict = {"refine": {"enabled": False}}  # plan() is the LS plan; refine() refines it
    if case["constraints"] is not None:
        options["constraints"] = case["constraints"]
    t0 = time.perf_counter()
    planner = stratopt.Planner(run, **options)
    build = time.perf_counter() - t0
    if n_goals > run.compare.goals:
        raise SystemExit(f"{case['config']}: at most compare.goals = {run.compare.goals} goals")
    goals = sample_goals(run, planner.system, planner.model.setup.bottom)[:n_goals]
    peer = None
    if case["peer"]:
        bounds = None
        if case["constraints"] is not None:
            bounds = {k: v[1] for k, v in case["constraints"]["state_bounds"].items()}
        peer = OptiPeer(planner.system, bounds, peer_n)
        verifier = HybridSimulator(planner.system)
    rows = []
    for k, goal in enumerate(goals):
        row: dict[str, float | bool | int | str] = {"goal": k}
        cpu = time.process_time()
        t = time.perf_counter()
        plan = planner.plan(goal)
        row["plan"] = time.perf_counter() - t
        row["ls"] = plan.outcome.timings.get("planning", float("nan"))
        row["plan_resim"] = plan.outcome.timings.get("resimulation", float("nan"))
        row["segments"] = len(plan.segments)
        row["plan_ok"] = plan.success
        t = time.perf_counter()
        check = plan.simulate()
        row["simulate"] = time.perf_counter() - t
        row["gap"] = check.gap
        row["sim_ok"] = check.ok
        cpu_plan = time.process_time() - cpu
        t, c = time.perf_counter(), time.process_time()
        plain = plan.retime(mode="time_optimal", motion="segments")
        row["retime_plain"] = time.perf_counter() - t
        cpu_plain = time.process_time() - c
        row["plain_timed_ok"] = plain.timing is not None and plain.timing.success
        c = time.process_time()
        t = time.perf_counter()
        refined = plan.refine(objective="effort")
        row["refine"] = time.perf_counter() - t
        r = _refinement(refined)
        row["refined"] = bool(r is not None and r.success and refined.success)
        row["ipopt"] = r.ipopt_wall_time
        row["ipopt_cpu"] = r.ipopt_proc_time
        row["solve"] = r.solve_time
        row["build"] = r.build_time
        row["verify"] = r.verify_time
        row["iterations"] = r.iterations
        row["effort"] = r.effort
        row["refined_error"] = refined.max_error
        t = time.perf_counter()
        timed = refined.retime(mode="time_optimal", motion="segments")
        row["retime"] = time.perf_counter() - t
        row["timed_ok"] = timed.timing is not None and timed.timing.success
        row["duration"] = timed.duration
        row["cycle_cpu"] = cpu_plan + time.process_time() - c
        row["ratio_cpu"] = row["cycle_cpu"] / row["ipopt_cpu"] if row["ipopt_cpu"] > 0 else np.nan
        row["plain_cycle_cpu"] = cpu_plan + cpu_plain
        row["cycle"] = row["plan"] + row["simulate"] + row["refine"] + row["retime"]
        row["plain_cycle"] = row["plan"] + row["simulate"] + row["retime_plain"]
        row["ratio"] = row["cycle"] / row["ipopt"] if row["ipopt"] > 0 else float("nan")
        if peer is not None:
            c = time.process_time()
            res = peer.solve(planner.start, np.asarray(goal, dtype=float), plan.planned_duration)
            t = time.perf_counter()
            sim = verifier.run(planner.start, res["segments"])
            row["peer_verify"] = time.perf_counter() - t
            row["peer_cycle_cpu"] = time.process_time() - c
            row["peer_solve"] = res["solve"]
            row["peer_ipopt"] = res["ipopt"]
            err = float(np.linalg.norm(sim.final - np.asarray(goal, dtype=float)))
            row["peer_error"] = err
            row["peer_ok"] = bool(res["ok"])
            row["peer_effort_gap"] = res["effort"] / r.effort - 1.0 if row["refined"] else np.nan
            row["peer_cycle"] = row["peer_solve"] + row["peer_verify"]
        if k < time_goals:
            c = time.process_time()
            t = time.perf_counter()
            motion_result = plan.refine(objective="time")
            row["time_refine"] = time.perf_counter() - t
            row["time_cycle_cpu"] = cpu_plan + time.process_time() - c
            motion = motion_result.outcome.motion
            row["time_ok"] = bool(motion is not None and motion.success and motion_result.success)
            row["time_ipopt"] = motion.ipopt_wall_time if motion is not None else np.nan
            row["time_ipopt_cpu"] = motion.ipopt_proc_time if motion is not None else np.nan
            row["time_build"] = motion.build_time if motion is not None else np.nan
            row["time_duration"] = motion_result.duration
            row["time_cycle"] = row["plan"] + row["simulate"] + row["time_refine"]
            row["time_ratio"] = row["time_cycle"] / row["time_ipopt"]
            row["time_ratio_cpu"] = row["time_cycle_cpu"] / row["time_ipopt_cpu"]
        rows.append(row)
    return {
        "case": name,
        "config": case["config"],
        "build": build,
        "peer_build": peer.build_time if peer is not None else None,
        "rows": rows,
    }


def _median(rows, key) -> float:
    values = [float(r[key]) for r in rows if key in r and np.isfinite(float(r[key]))]
    return statistics.median(values) if values else float("nan")


def _worst(rows, key) -> float:
    values = [float(r[key]) for r in rows if key in r and np.isfinite(float(r[key]))]
    return max(values) if values else float("nan")


PHASES = [
    ("plan (LS + its re-simulation)", "plan"),
    ("  of which LS iterations + segmenter", "ls"),
    ("  of which the plan's re-simulation", "plan_resim"),
    ("simulate() (explicit re-simulation)", "simulate"),
    ("refine, objective effort", "refine"),
    ("  of which IPOPT's own solve (t_wall_total)", "ipopt"),
    ("  of which IPOPT's own CPU (t_proc_total)", "ipopt_cpu"),
    ("  of which nlpsol calls (solve_time)", "solve"),
    ("  of which NLP built for this goal", "build"),
    ("  of which re-simulations in refine", "verify"),
    ("retime (segments, rest to rest)", "retime"),
    ("**cycle** (plan+simulate+refine+retime)", "cycle"),
    ("cycle, CPU time of this process", "cycle_cpu"),
    ("plain cycle (plan+simulate+retime of LS)", "plain_cycle"),
    ("plain cycle, CPU time", "plain_cycle_cpu"),
]


def print_report(results: list[dict], load_before: str, load_after: str) -> None:
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, {platform.system()}")
    print(
        "versions: python "
        + platform.python_version()
        + ", "
        + ", ".join(f"{p} {_version(p)}" for p in PACKAGES)
    )
    print(f"load average (1, 5, 15 min): before {load_before}; after {load_after}")
    print()
    names = [r["case"] for r in results]
    print("median over the goals (worst goal in parentheses), milliseconds")
    print()
    print("| phase | " + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    for label, key in PHASES:
        cells = [
            f"{MS * _median(r['rows'], key):.1f} ({MS * _worst(r['rows'], key):.1f})"
            for r in results
        ]
        print(f"| {label} | " + " | ".join(cells) + " |")
    cells = [
        f"**{_median(r['rows'], 'ratio'):.2f}** ({_worst(r['rows'], 'ratio'):.2f})" for r in results
    ]
    print("| cycle / IPOPT's own time | " + " | ".join(cells) + " |")
    cells = [
        f"**{_median(r['rows'], 'ratio_cpu'):.2f}** ({_worst(r['rows'], 'ratio_cpu'):.2f})"
        for r in results
    ]
    print("| cycle CPU / IPOPT's own CPU | " + " | ".join(cells) + " |")
    ratio_of_medians = [
        f"{_median(r['rows'], 'cycle') / _median(r['rows'], 'ipopt'):.2f}" for r in results
    ]
    print("| median cycle / median IPOPT | " + " | ".join(ratio_of_medians) + " |")
    conv = [f"{sum(1 for x in r['rows'] if x['refined'])}/{len(r['rows'])}" for r in results]
    print("| refined and converged | " + " | ".join(conv) + " |")
    sim_ok = [f"{sum(1 for x in r['rows'] if x['sim_ok'])}/{len(r['rows'])}" for r in results]
    print("| LS plan re-simulated within 1e-9 | " + " | ".join(sim_ok) + " |")
    timed_ok = [f"{sum(1 for x in r['rows'] if x['timed_ok'])}/{len(r['rows'])}" for r in results]
    print("| retimed, every limit holds | " + " | ".join(timed_ok) + " |")
    segs = [f"{_median(r['rows'], 'segments'):.0f}" for r in results]
    print("| LS segments (median) | " + " | ".join(segs) + " |")
    its = [f"{_median(r['rows'], 'iterations'):.0f}" for r in results]
    print("| IPOPT iterations (median) | " + " | ".join(its) + " |")
    errs = [f"{_worst(r['rows'], 'refined_error'):.2g}" for r in results]
    print("| worst refined error | " + " | ".join(errs) + " |")
    builds = [f"{r['build']:.2f} s" for r in results]
    print("| Planner built (once) | " + " | ".join(builds) + " |")
    peers = [r for r in results if r["peer_build"] is not None]
    if peers:
        print()
        print(f"Opti multiple-shooting peer (N = {PEER_INTERVALS}, cold start), milliseconds")
        print()
        print("| | " + " | ".join(r["case"] for r in peers) + " |")
        print("|---|" + "---:|" * len(peers))
        for label, key in [
            ("peer opti.solve()", "peer_solve"),
            ("  of which IPOPT's own (t_wall_total)", "peer_ipopt"),
            ("peer verification (same re-simulation)", "peer_verify"),
            ("**peer solve + verify**", "peer_cycle"),
            ("peer solve + verify, CPU time", "peer_cycle_cpu"),
            ("stratopt effort cycle", "cycle"),
            ("stratopt effort cycle, CPU time", "cycle_cpu"),
        ]:
            cells = [
                f"{MS * _median(r['rows'], key):.1f} ({MS * _worst(r['rows'], key):.1f})"
                for r in peers
            ]
            print(f"| {label} | " + " | ".join(cells) + " |")
        cells = [
            f"{_median(r['rows'], 'cycle') / _median(r['rows'], 'peer_cycle'):.2f}" for r in peers
        ]
        print("| stratopt cycle / peer (medians) | " + " | ".join(cells) + " |")
        cells = [
            f"{_median(r['rows'], 'cycle_cpu') / _median(r['rows'], 'peer_cycle_cpu'):.2f}"
            for r in peers
        ]
        print("| stratopt cycle / peer, CPU (medians) | " + " | ".join(cells) + " |")
        cells = [
            f"{sum(1 for x in r['rows'] if x['peer_ok'] and x['peer_error'] <= 1e-6)}/"
            f"{len(r['rows'])}"
            for r in peers
        ]
        print("| peer converged, end error <= 1e-6 | " + " | ".join(cells) + " |")
        cells = []
        for r in peers:
            gaps = [x["peer_effort_gap"] for x in r["rows"] if np.isfinite(x["peer_effort_gap"])]
            if gaps:
                cells.append(
                    f"median {100 * statistics.median(gaps):+.2f} %, worst {100 * max(gaps):+.1f} %"
                )
            else:
                cells.append("-")
        print("| peer effort / stratopt effort - 1 | " + " | ".join(cells) + " |")
        builds = [f"{r['peer_build']:.2f} s" for r in peers]
        print("| peer built (once) | " + " | ".join(builds) + " |")
    timed = [r for r in results if any("time_refine" in x for x in r["rows"])]
    if timed:
        counts = ", ".join(
            f"{r['case']} {sum(1 for x in r['rows'] if 'time_refine' in x)}" for r in timed
        )
        print()
        print(
            f"time-refined: refine(objective='time'), the minimum-time motion (goals: {counts}), "
            "milliseconds"
        )
        print()
        print("| | " + " | ".join(r["case"] for r in timed) + " |")
        print("|---|" + "---:|" * len(timed))
        for label, key in [
            ("refine(objective='time')", "time_refine"),
            ("  of which IPOPT's own (t_wall_total)", "time_ipopt"),
            ("  of which IPOPT's own CPU (t_proc_total)", "time_ipopt_cpu"),
            ("  of which NLPs built", "time_build"),
            ("**time-refined cycle** (plan+simulate+motion)", "time_cycle"),
            ("time-refined cycle, CPU time", "time_cycle_cpu"),
        ]:
            cells = [
                f"{MS * _median(r['rows'], key):.1f} ({MS * _worst(r['rows'], key):.1f})"
                for r in timed
            ]
            print(f"| {label} | " + " | ".join(cells) + " |")
        for label, key in [
            ("time-refined cycle / IPOPT's own time", "time_ratio"),
            ("time-refined cycle CPU / IPOPT's own CPU", "time_ratio_cpu"),
        ]:
            cells = [f"{_median(r['rows'], key):.2f} ({_worst(r['rows'], key):.2f})" for r in timed]
            print(f"| {label} | " + " | ".join(cells) + " |")
        cells = [
            f"{sum(1 for x in r['rows'] if x.get('time_ok'))}/"
            f"{sum(1 for x in r['rows'] if 'time_refine' in x)}"
            for r in timed
        ]
        print("| converged, re-simulated within tolerance | " + " | ".join(cells) + " |")
        cells = [f"{_median(r['rows'], 'time_duration'):.3f} s" for r in timed]
        print("| minimum time (median) | " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=DEFAULT_GOALS)
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--peer-n", type=int, default=PEER_INTERVALS)
    parser.add_argument(
        "--time-goals",
        type=int,
        default=DEFAULT_TIME_GOALS,
        help="goals of the time-refined row (0: none)",
    )
    parser.add_argument("--json", type=Path, default=None, help="write every goal's numbers")
    args = parser.parse_args(argv)
    load_before = load_average()
    results = [run_case(name, args.goals, args.peer_n, args.time_goals) for name in args.cases]
    load_after = load_average()
    print_report(results, load_before, load_after)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
