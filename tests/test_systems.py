"""Brackets of real fields, rank tests and nilpotency detection on the bundled problems."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from stratopt.config import load_problem
from stratopt.pipeline import build_system
from stratopt.systems.fields import is_zero_field, lie_bracket

from .conftest import PROBLEMS


def smooth_system(name: str):
    system, _ = build_system(load_problem(PROBLEMS / f"{name}.yaml"))
    bottom, _ = system.bottom_system("S0")
    return system, bottom


@pytest.mark.parametrize(
    ("problem", "step"),
    [
        ("brockett", 2),
        ("chained4", 3),
        ("chained5", 4),
        ("unicycle", None),
        ("kinematic_car", None),
    ],
)
def test_nilpotency_step(problem, step):
    _, sys_ = smooth_system(problem)
    assert sys_.nilpotency_step(5) == step


@pytest.mark.parametrize(
    ("problem", "order"),
    [("brockett", 2), ("chained4", 3), ("chained5", 4), ("unicycle", 2), ("kinematic_car", 3)],
)
def test_larc_spanning_order(problem, order):
    _, sys_ = smooth_system(problem)
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.3, 0.3, sys_.n)
    rep = sys_.larc(x, 5)
    assert rep.spanning_order == order
    assert rep.ranks[-1] == sys_.n


def test_brockett_bracket_matches_math_md():
    system, sys_ = smooth_system("brockett")
    fields = sys_.bracket_fields(2)
    assert sp.simplify(fields[2] - sp.Matrix([0, 0, 2])) == sp.zeros(3, 1)


def test_chained4_not_free():
    _, sys_ = smooth_system("chained4")
    basis = sys_.hall_basis(3)
    fields = sys_.bracket_fields(3)
    i = basis.index_of_name("[2,[1,2]]")
    assert is_zero_field(fields[i], sys_.states)
    j = basis.index_of_name("[1,[1,2]]")
    assert not is_zero_field(fields[j], sys_.states)


@pytest.mark.parametrize("seed", range(3))
def test_bracket_sign_is_operator_commutator(seed):
    """[f,g] applied to a function equals f(g(phi)) - g(f(phi)) (MATH.md convention)."""
    x, y = sp.symbols("x y", real=True)
    rng = np.random.default_rng(seed)
    a, b, c = (int(v) for v in rng.integers(1, 4, 3))
    f = sp.Matrix([sp.sin(y) * a, x**b])
    g = sp.Matrix([y * c, sp.cos(x)])
    phi = x**2 * y + sp.exp(y)

    def apply(field, fn):
        return field[0] * sp.diff(fn, x) + field[1] * sp.diff(fn, y)

    br = lie_bracket(f, g, [x, y])
    lhs = apply(br, phi)
    rhs = apply(f, apply(g, phi)) - apply(g, apply(f, phi))
    assert sp.simplify(lhs - rhs) == 0


def test_missing_directions_reported():
    x, y, z, u = sp.symbols("x y z u", real=True)
    from stratopt.systems.driftless import DriftlessSystem

    sys_ = DriftlessSystem([x, y, z], [sp.Matrix([1, 0, 0]), sp.Matrix([0, 1, 0])], name="flat")
    rep = sys_.larc(np.zeros(3), 4)
    assert not rep.controllable
    assert rep.ranks == [2, 2, 2, 2]
    assert rep.missing == ["1*d/dz"]


def test_lower_order_planner_after_higher_order_analysis():
    """A planner of order 2 on a system already analysed to order 4 uses a basis of order 2."""
    from stratopt.planning.ls import LafferriereSussmann

    _, sys_ = smooth_system("unicycle")
    sys_.nilpotency_step(3)
    planner = LafferriereSussmann(sys_, 2)
    assert planner.basis.k == 2
    step = planner.step(np.zeros(3), np.array([0.0, 0.3, 0.0]))
    assert step.elements == [0, 1, 2]


def _rotating_grasp(break_contact: bool = False):
    """Two fingers on the opposite faces x = +-A of a rotating object (trigonometric levels).

    Solving the first level for ``x_o`` leaves the second with a ``y_o`` coefficient
    ``cos(th) tan(th) - sin(th)`` that is identically zero but not structurally zero: the old
    restriction divided by it (``zoo``) and ``validate`` crashed in the numeric zero test.
    """
    from stratopt.systems.strata import Contact, StratifiedSystem, Stratum

    xo, yo, th, x1, y1, x2, y2 = sp.symbols("x_o y_o th x_1 y_1 x_2 y_2", real=True)
    vx, vy, om = sp.symbols("v_x v_y omega", real=True)
    half = sp.Rational(1, 20)
    c, s = sp.cos(th), sp.sin(th)
    levels = {
        "f1": c * (x1 - xo) + s * (y1 - yo) - half,
        "f2": -c * (x2 - xo) - s * (y2 - yo) - half,
    }
    rigid = [vx, vy, om, vx - om * (y1 - yo), vy + om * (x1 - xo), vx - om * (y2 - yo)]
    rigid.append(vy + om * (x2 - xo) + (vx if break_contact else 0))
    dyn = sp.Matrix(rigid)
    inputs = (vx, vy, om)
    stratum = Stratum("S12", frozenset(levels), dyn, [dyn.diff(u) for u in inputs])
    contacts = {k: Contact(k, v) for k, v in levels.items()}
    return StratifiedSystem((xo, yo, th, x1, y1, x2, y2), inputs, contacts, {"S12": stratum})


def test_validate_trigonometric_levels():
    """Regression: validate on trig contact levels (a sympy division by zero before the fix)."""
    system = _rotating_grasp()
    subs = system.restriction(["f1", "f2"])
    assert subs and not any(v.has(sp.zoo) or v.has(sp.nan) for v in subs.values())
    # the restriction is explicit (no solved state on a right-hand side) and puts x on S12
    assert not any(v.has(k) for k in subs for v in subs.values())
    for c in ("f1", "f2"):
        assert sp.simplify(system.contacts[c].level.subs(subs)) == 0
    assert system.validate() == []


def test_validate_trigonometric_levels_rejects_leaving_field():
    """The same system with a field that moves finger 2 off its face is still rejected."""
    from stratopt.errors import ModelError

    with pytest.raises(ModelError, match="changes the level of contact f2"):
        _rotating_grasp(break_contact=True).validate()


_X, _Y = sp.symbols("x y")
_CONDITIONS = {
    "and": sp.And(_X > -0.5, _X < 0.5),
    "and_of_three": sp.And(_X >= -1, _X <= 1, _Y > 0),
    "or": sp.Or(_X < -0.5, _Y >= 0.25),
    "not_and": sp.Not(sp.And(_X > 0, _Y > 0)),
    "nested": sp.Or(sp.And(_X > 0, _Y < 0), sp.And(_X < 0, _Y > 0)),
}


@pytest.mark.parametrize("name", sorted(_CONDITIONS))
def test_compiled_conditions_agree_between_back_ends(name):
    """A Piecewise whose condition combines inequalities (a surface domain with several bounds)
    compiles to CasADi and gives the same values as the independent NumPy back end on seeded
    points, including points on the bounds."""
    import casadi as ca

    from stratopt.systems.compile import to_casadi, to_numpy

    expr = sp.Piecewise((_X**2 + _Y, _CONDITIONS[name]), (-_Y, True))
    xs, ys = ca.SX.sym("x"), ca.SX.sym("y")
    f_ca = ca.Function("f", [xs, ys], [to_casadi(expr, {_X: xs, _Y: ys})])
    f_np = to_numpy([expr], [_X, _Y])
    rng = np.random.default_rng(7)
    points = list(rng.uniform(-1.5, 1.5, size=(200, 2))) + [
        (a, b) for a in (-1.0, -0.5, 0.0, 0.5, 1.0) for b in (-0.25, 0.0, 0.25)
    ]
    for a, b in points:
        assert float(f_ca(a, b)) == pytest.approx(float(f_np(a, b)[0]), abs=1e-15)


@pytest.mark.parametrize(
    "component",
    [sp.zoo * sp.Symbol("x"), sp.Function("f")(sp.Symbol("x"))],
    ids=["complex-infinity", "undefined-function"],
)
def test_zero_test_of_a_field_numpy_cannot_evaluate_is_a_model_error(component):
    """A field NumPy has no value for (found by the fuzzer: exit 1, "Cannot convert expression
    to float") is a model error (exit 2) naming the field, not an internal error."""
    from stratopt.errors import ModelError

    x, y = sp.symbols("x y")
    with pytest.raises(ModelError, match="cannot be evaluated numerically"):
        is_zero_field(sp.Matrix([component, y]), [x, y])


def test_zero_test_skips_points_where_a_field_is_complex():
    """Points where a component is complex decide nothing: the value is not cast to float (which
    dropped the imaginary part with a ComplexWarning, or raised TypeError for a list); the
    symbolic test then decides."""
    import warnings

    x, y = sp.symbols("x y")
    vanishing = sp.I * (sp.cos(y) ** 2 + sp.sin(y) ** 2 - 1)  # not cancelled on construction
    assert vanishing != 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert is_zero_field(sp.Matrix([vanishing, 0]), [x, y])
        assert not is_zero_field(sp.Matrix([sp.I * x + 1, 0]), [x, y])
