"""A third relocation model, written against the contract alone, runs on the one driver.

Two fingers on a flat table ``Z = 0`` cut into two faces, ``L`` (``X < 0``) and ``R`` (``X > 0``);
state ``(x_1, z_1, x_2, z_2)`` (the tips), inputs ``(w_i, v_i)`` move a free tip; a finger in
contact stays put. The relocation hook lifts, carries and lowers the finger by the driver's guarded
motion until it touches: a new object costs a model, not a planner. The plan is re-simulated
independently (DOP853, domain-aware contacts).
"""

from __future__ import annotations

from functools import cached_property
from itertools import product
from types import SimpleNamespace

import numpy as np
import sympy as sp

from stratopt.manipulation.check import check_plan
from stratopt.manipulation.contract import RelocationModel, free_segments
from stratopt.manipulation.driver import RelocationSteps, plan_relocation
from stratopt.plan import Segment
from stratopt.refine import PathConstraint

FINGERS, FACES = ("1", "2"), ("L", "R")
LIFT, GAP, REACH = 0.05, 0.05, 1.0  # lift height, smallest finger distance, largest |X| of a tip


class TableModel(RelocationModel):
    """Items 1-14 of the contract for the flat table (module docstring)."""

    name, kind, source, parameters = "table", "table", None, {}
    finger_names, surface_names = FINGERS, FACES

    def __init__(self) -> None:
        self.sym = {n: sp.Symbol(n, real=True) for f in FINGERS for n in (f"x_{f}", f"z_{f}")}
        self.states = tuple(self.sym.values())
        self.inputs = tuple(sp.Symbol(n, real=True) for f in FINGERS for n in (f"w_{f}", f"v_{f}"))
        self.palm, self.manipulation = (), self.states

    def assignments(self) -> list[dict[str, str]]:
        both = [dict(zip(FINGERS, a, strict=True)) for a in product(FACES, repeat=2)]
        return both + [{f: a} for f in FINGERS for a in FACES]

    def contact_level(self, finger: str, surface: str) -> sp.Expr:
        return self.sym[f"z_{finger}"]

    def domain(self, finger: str, surface: str) -> list[sp.Expr]:
        x = self.sym[f"x_{finger}"]
        return [-x if surface == "L" else x]

    def stratum_dynamics(self, assignment) -> sp.Matrix:
        u = iter(self.inputs)
        rates = [r if f not in assignment else 0 for f in FINGERS for r in (next(u), next(u))]
        return sp.Matrix(rates)

    @cached_property
    def system(self):
        return self.build_system(checked=False)

    def tip(self, x, finger):
        i = self.state_index(f"x_{finger}")
        return np.array(x[i : i + 2], dtype=float)

    contact_point = tip

    def clearance(self, x, finger) -> float:
        return float(self.tip(x, finger)[1])

    def limit_values(self, x) -> dict[str, float]:
        p = {f: self.tip(x, f) for f in FINGERS}
        out = {"no_collision": float(np.linalg.norm(p["1"] - p["2"]) - GAP)}
        return out | {f"reach_{f}": REACH - abs(float(p[f][0])) for f in FINGERS}

    def on_surface(self, x, finger, surface, tol=1e-9) -> bool:
        X, Z = self.tip(x, finger)
        return abs(Z) <= tol and (X < 0 if surface == "L" else X > 0)

    def path_constraints(self, segments):
        return [
            PathConstraint(f"clearance finger {f}", (self.sym[f"z_{f}"],), free)
            for f in FINGERS
            if (free := free_segments(self, segments, f))
        ]

    def relocation_steps(self, driver):
        return TableSteps(driver)


class TableSteps(RelocationSteps):
    """Steps 3 and 5 of the table: lift, carry, guarded lowering; the defaults for the rest."""

    def _move(self, stratum: str, finger: str, dx: float, dz: float, label: str) -> None:
        u = np.zeros(len(self.model.inputs))
        i = self.model.input_index(f"w_{finger}")
        u[i : i + 2] = np.sign([dx, dz])
        seg = Segment(stratum, max(abs(dx), abs(dz)), tuple(u.tolist()), label)
        short, hit = self.drv.guard(self.x, seg)
        self._run([short])
        if hit is not None:
            self._decide(3, "touch", f"finger {hit} touched the table", hit)

    def relocate(self, k: int, finger: str) -> None:
        here = self.assignment()
        surface, target = self.task.goal[finger], self.task.targets[finger]
        common = self.model.stratum_name({f: a for f, a in here.items() if f != finger})
        self._decide(3, "target", f"finger {finger} to X = {target} on {surface}", finger)
        X = self.model.tip(self.x, finger)[0]
        self._move(common, finger, 0.0, LIFT, "relocation: lift")
        self._move(common, finger, target - X, 0.0, "relocation: carry")
        self._move(common, finger, 0.0, -2 * LIFT, "relocation: lower")
        bottom = self.model.check_system.bottom_stratum(self.x)
        self._run([Segment(bottom, 0.0, (0.0,) * len(self.model.inputs), "contact")])
        self.drv.record_contact(finger, "surface", self.model.tip(self.x, finger), surface)
        self._decide(3, "relocated", f"finger {finger} now on {bottom}", finger)


def _run(targets: dict[str, float]) -> SimpleNamespace:
    """Both fingers on face L, both to face R, finger 2 first, to the tip positions ``targets``."""
    start, goal = np.array([-0.3, 0.0, -0.1, 0.0]), {"1": "R", "2": "R"}
    return SimpleNamespace(
        model=TableModel(), start=start, goal=goal, relocation_order=["2", "1"], targets=targets
    )


def test_third_model_reaches_its_goal_on_the_one_driver():
    run = _run({"2": 0.3, "1": 0.1})
    model, res = run.model, plan_relocation(run)
    assert res.success, res.message
    assert res.bottom_sequence == ["S12_LL", "S12_LR", "S12_RR"]
    assert res.final_assignment == {"1": "R", "2": "R"}
    assert [d.kind for d in res.decisions].count("loop") == 2
    assert res.decisions[-1].kind == "stop" and res.decisions[-1].step == 6
    chk = check_plan(model, run.start, res.segments)
    assert chk.ok, chk.violations[:3]
    assert np.max(np.abs(chk.simulation.final - res.final)) < 1e-9
    assert np.allclose(model.tip(chk.simulation.final, "1"), [0.1, 0.0], atol=1e-9)
    assert chk.max_slip < 1e-9 and chk.min_clearance > -1e-9


def test_third_model_stops_at_the_loop_limit():
    """A relocation that lands back on the wrong face: the driver stops at its loop limit."""
    res = plan_relocation(_run({"2": -0.2, "1": 0.1}))
    assert res.status == "failed" and res.message.startswith("loop limit reached (max_loops = ")
    assert res.decisions[-1].message == f"failed: {res.message}"
