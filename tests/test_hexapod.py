"""The hexapod (MATH.md section 6) and the three-group tetrapod: analysis, commutator, gaits."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from stratopt.config import load_problem, load_run
from stratopt.pipeline import build_system, solve_run
from stratopt.simulate import HybridSimulator, Segment
from stratopt.systems.analysis import assumption1, theorem1
from stratopt.systems.fields import is_zero_field

from .conftest import PROBLEMS, write_run


@pytest.fixture(scope="module")
def hexapod():
    system, warnings = build_system(load_problem(PROBLEMS / "hexapod.yaml"))
    assert warnings == []
    return system


def test_theorem1_ranks(hexapod):
    rep = theorem1(hexapod, np.zeros(7), 3)
    assert [c.stratum for c in rep.chain] in (["S12", "S1", "S0"], ["S12", "S2", "S0"])
    assert [c.cumulative_rank for c in rep.chain] == [4, 6, 7]
    assert rep.chain[0].own_rank == 4
    assert rep.controllable


@pytest.mark.parametrize("th", [0.0, 0.4, -1.1])
def test_theorem1_at_other_points(hexapod, th):
    x0 = np.array([0.3, -0.2, th, 0.1, -0.1, 0, 0])
    rep = theorem1(hexapod, x0, 3)
    assert [c.cumulative_rank for c in rep.chain] == [4, 6, 7]


def test_assumption1_holds(hexapod):
    assert assumption1(hexapod, "S12") == []


def test_brackets_match_math_md(hexapod):
    bsys, gens = hexapod.bottom_system("S12")
    assert [g.name for g in gens][:2] == ["S12:u1", "S12:u2"]
    basis = bsys.hall_basis(3)
    fields = bsys.bracket_fields(3)
    x, y, th = hexapod.states[:3]
    l = sp.Symbol("l", real=True)
    zeros4 = [0, 0, 0, 0]
    expected = {
        "[1,2]": sp.Matrix([-2 * l * sp.sin(th), 2 * l * sp.cos(th), 0, *zeros4]),
        "[1,[1,2]]": sp.Matrix([-2 * l**2 * sp.cos(th), -2 * l**2 * sp.sin(th), 0, *zeros4]),
        "[2,[1,2]]": sp.Matrix([2 * l**2 * sp.cos(th), 2 * l**2 * sp.sin(th), 0, *zeros4]),
    }
    for name, field in expected.items():
        got = fields[basis.index_of_name(name)]
        assert is_zero_field(got - field, hexapod.states, {l: 0.5}), name


@pytest.mark.parametrize("th", [0.0, 0.7])
def test_commutator_moves_sideways_2la2(hexapod, th):
    """f1 a, f2 a, f1 -a, f2 -a on S12 moves the body by a^2 [f1, f2] = 2 l a^2 sideways + O(a^3)."""
    l = hexapod.parameters[sp.Symbol("l", real=True)]
    sim = HybridSimulator(hexapod)
    amplitudes = np.array([0.02, 0.04, 0.08, 0.16])
    residuals, sideways = [], []
    for a in amplitudes:
        segs = [
            Segment("S12", a, (1, 0, 0, 0)),
            Segment("S12", a, (0, 1, 0, 0)),
            Segment("S12", a, (-1, 0, 0, 0)),
            Segment("S12", a, (0, -1, 0, 0)),
        ]
        x0 = np.array([0, 0, th, 0, 0, 0, 0.0])
        end = sim.run(x0, segs).final
        normal = np.array([-np.sin(th), np.cos(th)])
        side = float(end[:2] @ normal)
        sideways.append(side)
        predicted = 2 * l * a**2
        residuals.append(abs(side - predicted) + np.linalg.norm(end[:2] - side * normal))
    slope = np.polyfit(np.log(amplitudes), np.log(np.abs(sideways)), 1)[0]
    assert abs(slope - 2) < 0.05
    # the residual is O(a^3): its log-log slope is at least 3 (up to rounding)
    rslope = np.polyfit(np.log(amplitudes), np.log(residuals), 1)[0]
    assert rslope > 2.8
    assert all(r < 4 * a**3 for r, a in zip(residuals, amplitudes, strict=True))


def test_single_goal_gait_is_valid(tmp_path, hexapod):
    cfg = write_run(
        tmp_path,
        "hexapod",
        np.zeros(7),
        [[0.3, 0.2, 0.1, 0, 0, 0, 0]],
        planner={"order": 2, "tolerance": 1e-9, "max_iterations": 20},
    )
    out = solve_run(load_run(cfg), tmp_path / "out")
    assert out.plan.status == "converged"
    assert out.simulation.violations == []
    assert out.plan.errors[-1] < 1e-9
    strata = {s.stratum for s in out.plan.segments}
    assert "S12" in strata and strata <= {"S12", "S1", "S2", "S0"}
    # every lift is followed by the lowering of the same contact before the gait ends
    labels = [s.label for s in out.plan.segments if s.label.startswith(("lift", "lower"))]
    assert labels.count("lift c1") == labels.count("lower c1")
    assert labels.count("lift c2") == labels.count("lower c2")


def test_tetrapod_passes_theorem1():
    system, _ = build_system(load_problem(PROBLEMS / "tetrapod.yaml"))
    rep = theorem1(system, np.zeros(9), 3)
    assert rep.controllable
    assert rep.chain[0].stratum == "S123"
    assert rep.chain[-1].cumulative_rank == 9
