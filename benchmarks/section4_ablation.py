"""The paper's section-4 claims, measured (issue 18; docs/section4.md explains the tables).

Run from the repository root::

    python benchmarks/section4_ablation.py            # every table below (about 2 minutes on 2 cores)
    python benchmarks/section4_ablation.py --only far  # one part: ablation, far, radius, tangent

It writes into ``results/ablation/``:

``table.md``, ``table.csv``
    The four combinations of the step-length rule and distance correction (neither = the paper's
    Fig. 4, ``configs/hexapod_*_paper_plain.yaml``; both = Fig. 5, ``configs/hexapod_*_paper_rule.yaml``;
    rule only and correction only in ``configs/ablation/``) for the constant and the tangent
    orientation: error at each described point, inserted points, segments, total time, LS
    iterations, wall time, and the sub-segments whose LS pass missed ``planner.tolerance`` (which is
    what makes a run ``partial``, exit code 4).
``far_points.md``, ``far_points.csv``
    The far-then-close path of ``configs/ablation/car_far_close_*.yaml`` (kinematic car): every
    point planned, with its distance ``d_i`` from the point it is planned from, the rule's D and
    branch, the LS iterations and status, the error.
``radius.md``, ``radius.csv``
    Iterated LS on the hexapod from the origin to single far goals: how far the points of the
    hexapod can be before LS stops converging.
``tangent_constant.md``, ``tangent_constant.csv``
    One LS pass per described point from the point reached (correction only, no rule, so each error
    is one step's own error) on variants of the hexapod path that separate the path, the
    parametrisation of the orientation, the gait and the robot's moment arm ``l``.

The step-length rule's parameters are swept by ``stratopt sweep`` (configs/sweeps/step_rule_*.yaml).
"""

from __future__ import annotations

import argparse
import copy
import csv
import io
import math
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stratopt.config import load_run  # noqa: E402
from stratopt.pipeline import SolveOutcome, solve_run  # noqa: E402

CONFIGS = ROOT / "configs"
OUTPUT = ROOT / "results" / "ablation"
ORIENTATIONS = ("constant", "tangent")
COMBINATIONS = (
    # (label, step rule, distance correction, config path relative to configs/)
    ("neither", False, False, "hexapod_{o}_paper_plain.yaml"),
    ("rule only", True, False, "ablation/hexapod_{o}_rule_only.yaml"),
    ("correction only", False, True, "ablation/hexapod_{o}_correction_only.yaml"),
    ("both", True, True, "hexapod_{o}_paper_rule.yaml"),
)
FAR_VARIANTS = ("no_rule", "rule", "rule_uncapped")
RADIUS_GOALS = (
    # (moment arm l, goal x, y, th): iterated LS from the origin, tolerance 1e-6
    (0.5, 2.0, 0.0, 0.0),
    (0.5, 0.0, 2.0, 0.0),
    (0.5, 10.0, 0.0, 0.0),
    (0.5, 0.0, 10.0, 0.0),
    (0.5, 5.0, 5.0, 0.0),
    (0.5, 0.0, 0.0, 6.0),
    (0.5, 3.0, 3.0, 3.0),
    (4.0, 1.0, 0.0, 0.0),
    (4.0, 2.0, 0.0, 0.0),
)
RADIUS_PLANNER = {"order": 2, "tolerance": 1e-6, "max_iterations": 30}
ERROR_FORMAT = "{:.2e}"


def _solve_file(path: Path) -> tuple[SolveOutcome, float]:
    run = load_run(path)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        outcome = solve_run(run, Path(tmp) / "out")
        wall = time.perf_counter() - t0
    return outcome, wall


def _solve_data(data: dict[str, Any]) -> tuple[SolveOutcome, float]:
    """Solve a run config given as data (the problem path must be absolute)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        return _solve_file(path)


def _described_errors(outcome: SolveOutcome) -> list[float]:
    plan = outcome.plan
    return [e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"]


def _ls_misses(outcome: SolveOutcome) -> list[tuple[int, float]]:
    """(point number, LS error) of every planned point whose LS pass missed the tolerance.

    LS measures its error where it executed the word: from the point reached with distance
    correction, from the previous described point without it.
    """
    return [
        (k + 1, p.iteration_errors[-1])
        for k, p in enumerate(outcome.path.points)
        if p.status != "converged"
    ]


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _csv(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def _write(name: str, title: str, intro: str, header, rows, csv_rows=None) -> None:
    OUTPUT.mkdir(parents=True, exist_ok=True)
    text = f"# {title}\n\n{intro}\n\n{_table(header, rows)}\n"
    (OUTPUT / f"{name}.md").write_text(text, encoding="utf-8")
    (OUTPUT / f"{name}.csv").write_text(_csv(header, csv_rows or rows), encoding="utf-8")
    print(f"wrote {OUTPUT / name}.md, .csv", flush=True)


def ablation() -> None:
    """The four combinations for both orientations."""
    n_points = None
    rows, csv_rows = [], []
    for o in ORIENTATIONS:
        for label, rule, correction, pattern in COMBINATIONS:
            path = CONFIGS / pattern.format(o=o)
            run = load_run(path)
            if (run.segmenter.step_rule, run.segmenter.distance_correction) != (rule, correction):
                raise SystemExit(
                    f"{path}: expected step_rule {rule}, distance_correction {correction}"
                )
            outcome, wall = _solve_file(path)
            plan = outcome.plan
            errors = _described_errors(outcome)
            n_points = len(errors)
            inserted = sum(1 for w in plan.waypoints if w.kind != "described")
            iterations = sum(plan.info["iterations"])
            misses = _ls_misses(outcome)
            miss_text = "; ".join(f"point {k}: {e:.5g}" for k, e in misses) if misses else "none"
            head = [
                o,
                label,
                path.relative_to(ROOT).as_posix(),
                plan.status,
                ERROR_FORMAT.format(max(errors)),
                ERROR_FORMAT.format(float(np.mean(errors))),
            ]
            tail = [inserted, len(plan.segments), f"{plan.duration:.6g}", iterations, f"{wall:.1f}"]
            rows.append(head + tail + [miss_text] + [ERROR_FORMAT.format(e) for e in errors])
            csv_rows.append(head + tail + [miss_text] + [repr(e) for e in errors])
            print(f"  {o} {label}: {plan.status}, max {max(errors):.3g}, {wall:.1f} s", flush=True)
    header = [
        "orientation",
        "rule / correction",
        "config",
        "status",
        "max error",
        "mean error",
        "inserted",
        "segments",
        "total time s",
        "LS iterations",
        "wall s",
        "LS passes over tolerance 1e-2",
        *(f"e{k}" for k in range(1, (n_points or 0) + 1)),
    ]
    _write(
        "table",
        "Section 4 ablation: step-length rule and distance correction (hexapod, one LS pass)",
        "Errors are |reached - described| at the 12 described points (e1 ... e12), one LS pass per "
        "(sub-)segment, tolerance 1e-2, D1 = 0.25. *Total time* is the prescribed 24 s in every run "
        "(time scaling); *LS iterations* counts the passes over all planned points; the last column "
        "before the errors lists the planned points whose LS pass missed the tolerance, measured "
        "where LS executed the word (from the previous described point without correction): these "
        "make a run `partial` (exit 4). Regenerate: `python benchmarks/section4_ablation.py --only "
        "ablation`.",
        header,
        rows,
        csv_rows,
    )


def far_points() -> None:
    """The far-then-close path, every planned point with D and the rule's branch."""
    rows = []
    summary = []
    for variant in FAR_VARIANTS:
        path = CONFIGS / "ablation" / f"car_far_close_{variant}.yaml"
        outcome, wall = _solve_file(path)
        x = np.asarray(outcome.plan.x0, dtype=float)
        segment_start = x
        previous_index = -1
        for k, p in enumerate(outcome.path.points):
            first = p.described_index != previous_index
            if first:
                segment_start, previous_index = x, p.described_index
                goal = outcome.path.described[p.described_index].desired
                d_rule = f"{float(np.linalg.norm(goal - segment_start)):.4g}"
            rows.append(
                [
                    variant,
                    k + 1,
                    p.kind,
                    p.described_index + 1,
                    d_rule if first else "",
                    f"{float(np.linalg.norm(p.desired - x)):.4g}",
                    "-" if p.critical_distance is None else f"{p.critical_distance:g}",
                    (p.rule_branch or "-") if first else "",
                    len(p.iteration_errors) - 1,
                    p.status,
                    ERROR_FORMAT.format(p.error),
                ]
            )
            x = p.reached
        errors = _described_errors(outcome)
        summary.append(
            f"- `{variant}`: {outcome.plan.status}, max error at the described points "
            f"{max(errors):.3g}, {sum(1 for p in outcome.path.points if p.kind != 'described')} "
            f"inserted, {wall:.1f} s"
        )
        print(f"  far {variant}: {outcome.plan.status}, {wall:.1f} s", flush=True)
    header = [
        "variant",
        "planned point",
        "kind",
        "described point",
        "d_i",
        "sub-segment length",
        "D",
        "branch",
        "LS iterations",
        "LS status",
        "error",
    ]
    _write(
        "far_points",
        "Far points, then close points, then a far point (kinematic car, iterated LS)",
        "configs/ablation/car_far_close_{no_rule,rule,rule_uncapped}.yaml: LS order 3, tolerance "
        "1e-9, at most 10 iterations, no bisection. *d_i* = |q_i - p_i| is what the step-length rule "
        "looks at (first row of each described point: its distance from the point reached before "
        "it); *sub-segment length* is the distance of each planned point from the point reached "
        "before it; *D* and *branch* are the rule's after it looked at d_i (`halve`: D_i = max(D/2, D_min) and points "
        "inserted; `double`: D_i = min(2 D, D_max); `keep`).\n\n" + "\n".join(summary),
        header,
        rows,
    )


def radius() -> None:
    """Iterated LS on the hexapod toward single far goals."""
    rows = []
    for l, gx, gy, gth in RADIUS_GOALS:
        data = {
            "name": "hexapod_radius",
            "problem": str(ROOT / "problems" / "hexapod.yaml"),
            "parameters": {"l": l},
            "start": [0.0] * 7,
            "waypoints": [{"x": gx, "y": gy, "th": gth}],
            "planner": RADIUS_PLANNER,
            "segmenter": {"step_rule": False, "bisection": False},
            "gait": {"avoid_strata": ["S0"]},
        }
        outcome, wall = _solve_data(data)
        p = outcome.path.points[-1]
        rows.append(
            [
                l,
                f"({gx:g}, {gy:g}, {gth:g})",
                f"{p.iteration_errors[0]:.3g}",
                p.status,
                len(p.iteration_errors) - 1,
                " ".join(f"{e:.1e}" for e in p.iteration_errors[1:7]),
                ERROR_FORMAT.format(p.error),
                f"{wall:.1f}",
            ]
        )
    _write(
        "radius",
        "How far apart the hexapod's points can be: iterated LS toward one far goal",
        "From the origin of problems/hexapod.yaml (moment arm l as given) to (x, y, th) with the "
        "leg states back at 0; LS order 2, tolerance 1e-6, at most 30 iterations, no step-length "
        "rule, no bisection.",
        [
            "l",
            "goal (x, y, th)",
            "distance",
            "LS status",
            "iterations",
            "errors after 1..6",
            "error",
            "wall s",
        ],
        rows,
    )


def _hexapod_base(orientation: str) -> dict[str, Any]:
    data = yaml.safe_load(
        (CONFIGS / "ablation" / f"hexapod_{orientation}_correction_only.yaml").read_text()
    )
    data["problem"] = str(ROOT / "problems" / "hexapod.yaml")
    data["timing"] = {"mode": "computed"}  # the walking time of the plan itself
    return data


def _set_heading(data: dict[str, Any], heading: Callable[[int, dict[str, Any]], float]) -> None:
    for k, w in enumerate(data["waypoints"]):
        w["th"] = round(heading(k, w), 4)


def tangent_constant() -> None:
    """Variants that separate path, orientation parametrisation, gait and moment arm."""
    constant, tangent = _hexapod_base("constant"), _hexapod_base("tangent")
    variants: list[tuple[str, str, dict[str, Any]]] = [
        ("reference", "constant, th = 0 (committed)", constant),
        ("reference", "tangent (committed)", tangent),
    ]
    for th in (0.3, 0.7558, math.pi / 2):
        d = copy.deepcopy(constant)
        d["start"]["th"] = round(th, 4)
        _set_heading(d, lambda _k, _w, th=th: th)
        variants.append(("orientation", f"constant, th = {th:.4g}", d))
    d = copy.deepcopy(tangent)
    for w in d["waypoints"]:
        w["x"] = w["y"] = 0.0
    variants.append(("path", "tangent headings, no translation (turn in place)", d))
    d = copy.deepcopy(tangent)
    previous = (0.0, 0.0)
    chords = []
    for w in d["waypoints"]:
        chords.append(math.atan2(w["y"] - previous[1], w["x"] - previous[0]))
        previous = (w["x"], w["y"])
    _set_heading(d, lambda k, _w: chords[k])
    d["start"]["th"] = round(chords[0], 4)
    variants.append(("orientation", "secant (heading of the chord into each point)", d))
    d = copy.deepcopy(tangent)
    _set_heading(d, lambda _k, w: w["th"] + math.pi)
    d["start"]["th"] = round(d["start"]["th"] + math.pi, 4)
    variants.append(("orientation", "tangent + pi (walking backwards)", d))
    for l in (0.25, 1.0):
        for name, base in (("constant", constant), ("tangent", tangent)):
            d = copy.deepcopy(base)
            d["parameters"] = {"l": l}
            variants.append(("moment arm", f"{name}, l = {l:g}", d))
    for name, base in (("constant", constant), ("tangent", tangent)):
        d = copy.deepcopy(base)
        d["gait"] = {"lift_height": 0.1, "lift_duration": 0.2, "avoid_strata": []}
        variants.append(("gait", f"{name}, lift 0.1 in 0.2 s, S0 allowed", d))
    rows = []
    for group, label, data in variants:
        outcome, wall = _solve_data(data)
        errors = _described_errors(outcome)
        start = np.array(outcome.plan.x0)
        states = [np.array(w.state) for w in outcome.plan.waypoints]
        dth = [abs(b[2] - a[2]) for a, b in zip([start, *states[:-1]], states, strict=True)]
        steps = [
            float(np.linalg.norm(b - a)) for a, b in zip([start, *states[:-1]], states, strict=True)
        ]
        rows.append(
            [
                group,
                label,
                ERROR_FORMAT.format(float(np.mean(errors))),
                ERROR_FORMAT.format(max(errors)),
                f"{max(dth):.3g}",
                f"{float(np.mean(steps)):.3g}",
                f"{outcome.plan.duration:.4g}",
                outcome.plan.info["switches"],
                f"{wall:.1f}",
            ]
        )
        print(f"  {label}: mean {np.mean(errors):.3g}", flush=True)
    _write(
        "tangent_constant",
        "Tangent against constant orientation: what makes a one-pass LS step inexact",
        "Hexapod path of configs/hexapod_*_paper_plain.yaml with one LS pass per described point "
        "from the point reached (distance correction, no step-length rule: each error is that one "
        "step's own error, nothing accumulates), timing computed (*walking time* is the plan's own "
        "duration at unit input speed). *max |dth|* is the largest heading change between "
        "consecutive described points, *mean step* the mean distance between them in the 7 states "
        "(what the step-length rule measures).",
        [
            "varies",
            "variant",
            "mean error",
            "max error",
            "max abs dth per step",
            "mean step",
            "walking time s",
            "switches",
            "wall s",
        ],
        rows,
    )


PARTS = {"ablation": ablation, "far": far_points, "radius": radius, "tangent": tangent_constant}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--only", choices=sorted(PARTS), action="append", help="run only this part")
    args = parser.parse_args(argv)
    for name in args.only or list(PARTS):
        print(f"{name}:", flush=True)
        PARTS[name]()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
