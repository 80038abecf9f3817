"""The ROS 2 JointTrajectory-shaped export (stratopt.report.joint_trajectory).

Checked on a unicycle plan (the states) and a hexapod plan (the states and the six legs' angles and
lifts): the documents validate against the packaged JSON Schema, the velocities and accelerations
agree with finite differences of the positions inside segments, the times are the samples' to
1 ns and strictly increase, and the YAML and JSON files read back to the same data.
"""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from types import SimpleNamespace

import jsonschema
import numpy as np
import pytest
import sympy as sp
import yaml

import stratopt
from stratopt.config.drawing import DrawingSpec, LegGroupSpec, LegSpec
from stratopt.errors import StratoptError
from stratopt.expr import evaluate_numeric
from stratopt.report.joint_trajectory import (
    JointColumns,
    check_joint_trajectory,
    export_joint_trajectory,
    joint_trajectory,
    joint_trajectory_schema,
    leg_coordinates,
    save_joint_trajectory,
    state_columns,
    time_from_start,
)
from stratopt.simulate import SampledTrajectory
from tests.conftest import CONFIGS, ROOT

RATE = 100.0
FD_RELATIVE = 1e-3
"""Finite differences of the positions at 100 Hz against the exported derivatives, relative to
the largest value of the joint's derivative (inside segments, where the motion is smooth)."""
ROUNDOFF = 16 * np.finfo(float).eps
"""Rounding of a difference of positions of size ``|q|``: ``ROUNDOFF |q| / h^order`` is added to
the tolerance (a derivative that is 0 throughout, e.g. the unicycle's accelerations on segments
that drive or turn, is compared with its finite difference to that rounding)."""
NS = 10**9
HEXAPOD_GOAL = {"x": 0.25, "y": 0.23}
HEXAPOD_TIME = 2.0
LEGS = 6


@pytest.fixture(scope="module")
def unicycle_traj() -> SampledTrajectory:
    planner = stratopt.Planner(stratopt.load_run(CONFIGS / "unicycle.yaml"))
    plan = planner.plan([0.0, 1.0, 0.0])
    assert plan.success
    return plan.sample(RATE)


@pytest.fixture(scope="module")
def hexapod():
    planner = stratopt.Planner(stratopt.load_run(CONFIGS / "hexapod_constant.yaml"))
    plan = planner.plan(HEXAPOD_GOAL, times=[HEXAPOD_TIME])
    assert plan.success
    return planner, plan.sample(RATE)


def _validate(data) -> None:
    jsonschema.Draft202012Validator.check_schema(joint_trajectory_schema())
    jsonschema.validate(data, joint_trajectory_schema(), cls=jsonschema.Draft202012Validator)
    check_joint_trajectory(data)


def _table(data, field: str) -> np.ndarray:
    return np.array([p[field] for p in data["points"]], dtype=float)


def _check_finite_differences(data, traj: SampledTrajectory) -> int:
    """Central differences of the positions against velocities and accelerations; the number of
    samples checked (those whose neighbours are on the same segment, a uniform step apart)."""
    q, v, a = (_table(data, f) for f in ("positions", "velocities", "accelerations"))
    kept = _kept(traj.t)
    assert q.shape[0] == kept.size
    h = 1.0 / RATE
    seg, t = traj.segment[kept], traj.t[kept]
    inner = [
        k
        for k in range(1, t.size - 1)
        if seg[k - 1] == seg[k] == seg[k + 1]
        and math.isclose(t[k + 1] - t[k], h, rel_tol=1e-9)
        and math.isclose(t[k] - t[k - 1], h, rel_tol=1e-9)
    ]
    assert len(inner) > t.size // 2
    rows = np.array(inner)
    v_fd = (q[rows + 1] - q[rows - 1]) / (2 * h)
    a_fd = (q[rows + 1] - 2 * q[rows] + q[rows - 1]) / h**2
    size = np.maximum(np.max(np.abs(q), axis=0), 1.0)
    for fd, exact, order, what in (
        (v_fd, v[rows], 1, "velocities"),
        (a_fd, a[rows], 2, "accelerations"),
    ):
        scale = np.max(np.abs(exact), axis=0)
        tolerance = FD_RELATIVE * scale + ROUNDOFF * size / h**order
        worst = np.max(np.abs(fd - exact) - tolerance, axis=0)
        assert np.all(worst <= 0), (what, worst, scale)
    return len(inner)


def _kept(t: np.ndarray) -> np.ndarray:
    """The samples an export keeps: all but one less than 1 ns before the next (at most one, the
    grid sample next to the plan's end when the end falls within 1 ns of it)."""
    keep = np.array([k for k in range(t.size) if k == t.size - 1 or t[k + 1] - t[k] >= 1e-9])
    assert t.size - keep.size <= 1 and (keep.size == t.size or keep[-2] == t.size - 3)
    return keep


def _check_times(data, t: np.ndarray) -> None:
    t = t[_kept(t)]
    stamps = [
        p["time_from_start"]["sec"] * NS + p["time_from_start"]["nanosec"] for p in data["points"]
    ]
    assert all(b > a for a, b in zip(stamps[:-1], stamps[1:], strict=True))
    for stamp, tk in zip(stamps, t, strict=True):
        assert abs(Fraction(stamp) - Fraction(float(tk)) * NS) <= Fraction(1, 2)  # to 1 ns
    assert all(0 <= p["time_from_start"]["nanosec"] < NS for p in data["points"])


# -- the unicycle ---------------------------------------------------------------------------------


def test_unicycle_export_validates_and_matches_its_samples(unicycle_traj) -> None:
    data = joint_trajectory(unicycle_traj)
    _validate(data)
    assert data["joint_names"] == ["x", "y", "th"]
    assert data["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    assert len(data["points"]) == unicycle_traj.t.size
    np.testing.assert_array_equal(_table(data, "positions"), unicycle_traj.states)
    np.testing.assert_array_equal(_table(data, "velocities"), unicycle_traj.state_rates)
    np.testing.assert_array_equal(
        _table(data, "accelerations"), unicycle_traj.state_accelerations + 0.0
    )
    assert all(p["effort"] == [] for p in data["points"])
    _check_times(data, unicycle_traj.t)
    assert _check_finite_differences(data, unicycle_traj) > 0


def test_unicycle_export_a_subset_in_order_with_a_frame(unicycle_traj) -> None:
    data = joint_trajectory(unicycle_traj, ["th", "x"], frame_id="odom")
    _validate(data)
    assert data["joint_names"] == ["th", "x"]
    assert data["header"]["frame_id"] == "odom"
    np.testing.assert_array_equal(_table(data, "positions"), unicycle_traj.states[:, [2, 0]])


def test_yaml_and_json_files_read_back_to_the_same_data(unicycle_traj, tmp_path) -> None:
    data = joint_trajectory(unicycle_traj)
    yaml_path = save_joint_trajectory(tmp_path / "motion.yaml", data)
    json_path = save_joint_trajectory(tmp_path / "motion.json", data)
    loaded = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    assert loaded == data  # the same floats, bit for bit, and the same integers
    assert json.loads(json_path.read_text(encoding="utf-8")) == data
    _validate(loaded)
    assert list(loaded) == ["header", "joint_names", "points"]  # the message's field order
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_the_yaml_is_what_safe_dump_writes_and_keeps_every_float(tmp_path) -> None:
    """The points are written line by line (fast); the text is yaml.safe_dump's, byte for byte,
    including floats that YAML 1.1 would read as strings without a point (1e-05)."""
    values = [1e-05, 1e17, -2.5e-300, 5e-324, 1.7976931348623157e308, -0.0, 123456789.123, 0.1]
    names = ["x", "a b: c", "ü'\"x", "- y", "true", "1.5", "#z"]
    rows = np.array([values[: len(names)], values[1 : len(names) + 1]])
    traj = _synthetic([0.0, 0.5], rows, names=names)
    data = joint_trajectory(traj)
    data["points"][0]["positions"][0] = -0.0  # a -0.0 given by hand is kept
    data["points"][1]["velocities"][2] = 3  # an integer too
    path = save_joint_trajectory(tmp_path / "motion.yml", data)
    text = path.read_text(encoding="utf-8")
    assert text == yaml.safe_dump(
        data, sort_keys=False, default_flow_style=None, allow_unicode=True, width=1 << 16
    )
    loaded = yaml.safe_load(text)
    assert loaded == data
    assert math.copysign(1.0, loaded["points"][0]["positions"][0]) == -1.0


# -- the hexapod and its legs ---------------------------------------------------------------------


def test_hexapod_legs_are_the_drawings_angles_and_the_groups_levels(hexapod) -> None:
    planner, traj = hexapod
    drawing, system = planner.run.problem.drawing, planner.system
    legs = leg_coordinates(traj, system, drawing)
    groups = ("tripod_1", "tripod_2")
    assert legs.names == tuple(
        f"{g}/leg_{k}/{c}" for g in groups for k in range(3) for c in ("angle", "lift")
    )
    assert legs.positions.shape == (traj.t.size, 2 * LEGS)
    values = dict(system.parameters)
    h = [traj.state_names.index(n) for n in ("h1", "h2")]
    for k in range(0, traj.t.size, 17):
        at = {**values, **dict(zip(drawing.states, traj.states[k], strict=True))}
        angles = [
            float(evaluate_numeric(leg.angle, at).real) for g in drawing.groups for leg in g.legs
        ]
        np.testing.assert_allclose(legs.positions[k, 0::2], angles, atol=1e-14)
        lifts = np.repeat(traj.states[k, h], 3)
        np.testing.assert_array_equal(legs.positions[k, 1::2], lifts)
    assert np.ptp(legs.positions[:, 0::2], axis=0).min() > 0  # every leg swings


def test_hexapod_export_with_legs_validates_and_matches_finite_differences(hexapod) -> None:
    planner, traj = hexapod
    data = export_joint_trajectory(traj, planner.system, planner.run.problem.drawing)
    _validate(data)
    names = data["joint_names"]
    assert names[:7] == ["x", "y", "th", "phi1", "phi2", "h1", "h2"]
    assert len(names) == 7 + 2 * LEGS
    _check_times(data, traj.t)
    assert _check_finite_differences(data, traj) > 0


def test_hexapod_legs_instead_of_the_states(hexapod, tmp_path) -> None:
    planner, traj = hexapod
    legs = leg_coordinates(traj, planner.system, planner.run.problem.drawing)
    data = joint_trajectory(traj, legs.names, legs)
    _validate(data)
    assert data["joint_names"] == list(legs.names)
    np.testing.assert_array_equal(_table(data, "positions"), legs.positions[_kept(traj.t)] + 0.0)
    same = export_joint_trajectory(traj, planner.system, planner.run.problem.drawing, states=False)
    assert same == data
    path = save_joint_trajectory(tmp_path / "legs.yaml", data)
    assert yaml.safe_load(path.read_text(encoding="utf-8")) == data


def test_leg_coordinates_from_the_problem_spec_too(hexapod) -> None:
    planner, traj = hexapod
    problem = planner.run.problem
    from_problem = leg_coordinates(traj, problem, problem.drawing)
    from_system = leg_coordinates(traj, planner.system, problem.drawing)
    assert from_problem.names == from_system.names
    for a, b in zip(from_problem[1:], from_system[1:], strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)


# -- the chain rule on a nonlinear leg ------------------------------------------------------------


def test_leg_chain_rule_with_curvature_matches_the_exact_derivatives() -> None:
    """angle = sin(a) b + l a^2 and lift = b^2 along a = t^2, b = cos(t): the Hessian terms count."""
    a, b, l, tau = sp.symbols("a b l tau", real=True)
    motion = {a: tau**2, b: sp.cos(tau)}
    angle_expr, level_expr = sp.sin(a) * b + l * a**2, b**2
    l_value = 0.5
    t = np.arange(0, 201) / RATE
    x = np.column_stack([t**2, np.cos(t)])
    xd = np.column_stack([2 * t, -np.sin(t)])
    xdd = np.column_stack([2 + 0 * t, -np.cos(t)])
    traj = _synthetic(t, x, xd, xdd, names=["a", "b"])
    leg = LegSpec((sp.Float(0), sp.Float(0)), angle_expr, sp.Float(0.2))
    groups = (
        LegGroupSpec("front pair!", "c", None, (leg, leg)),
        LegGroupSpec("always down", None, None, (leg,)),
    )
    drawing = DrawingSpec((a, b, sp.Integer(0)), (), groups, sp.Float(0.3), (a, b))
    system = SimpleNamespace(
        contacts={"c": SimpleNamespace(level=level_expr)}, parameters={l: l_value}
    )
    legs = leg_coordinates(traj, system, drawing)
    assert legs.names[:2] == ("front_pair/leg_0/angle", "front_pair/leg_0/lift")
    assert legs.names[-2:] == ("always_down/leg_0/angle", "always_down/leg_0/lift")
    for j, expr in ((0, angle_expr), (1, level_expr)):
        along = expr.subs(l, l_value).subs(motion)
        exact = [sp.lambdify(tau, sp.diff(along, tau, order))(t) for order in range(3)]
        for column, reference in zip(legs[1:], exact, strict=True):
            np.testing.assert_allclose(column[:, j], reference, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(legs.positions[:, -1], 0.0)  # no contact: on the ground
    data = joint_trajectory(traj, legs.names, legs)
    _validate(data)
    assert _check_finite_differences(data, traj) > 0


# -- time_from_start ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("t", "sec", "nanosec"),
    [
        (0.0, 0, 0),
        (0.9999999999, 1, 0),  # 999999999.9 ns rounds up: the carry goes into sec
        (1.9999999996, 2, 0),
        (0.9999999994, 0, 999999999),
        (1.5, 1, 500000000),
        (0.01, 0, 10000000),
        (2.000000001, 2, 1),
        (3, 3, 0),
    ],
)
def test_time_from_start_splits_exactly_and_carries(t, sec, nanosec) -> None:
    assert time_from_start(t) == {"sec": sec, "nanosec": nanosec}


def test_the_carry_case_in_an_export_keeps_the_times_increasing() -> None:
    t = [0.0, 0.9999999999, 1.25]
    data = joint_trajectory(_synthetic(t, np.zeros((3, 1))))
    _validate(data)
    assert [p["time_from_start"] for p in data["points"]] == [
        {"sec": 0, "nanosec": 0},
        {"sec": 1, "nanosec": 0},
        {"sec": 1, "nanosec": 250000000},
    ]


def test_an_end_within_a_nanosecond_of_the_grid_replaces_the_grid_sample() -> None:
    t = [0.0, 0.01, 0.0100000000001]
    states = np.array([[0.0], [1.0], [2.0]])
    data = joint_trajectory(_synthetic(t, states))
    _validate(data)
    assert [p["positions"] for p in data["points"]] == [[0.0], [2.0]]  # the plan's end is kept


@pytest.mark.parametrize("t", [-1e-3, math.nan, math.inf, "1", True, 2.0**31])
def test_time_from_start_refuses_bad_times(t) -> None:
    with pytest.raises(StratoptError, match="time_from_start"):
        time_from_start(t)


# -- clear errors ---------------------------------------------------------------------------------


def test_bad_inputs_are_refused_with_clear_messages(unicycle_traj, tmp_path) -> None:
    with pytest.raises(StratoptError, match="unknown joint name.*'z'.*known: x, y, th"):
        joint_trajectory(unicycle_traj, ["x", "z"])
    with pytest.raises(StratoptError, match="twice"):
        joint_trajectory(unicycle_traj, ["x", "x"])
    with pytest.raises(StratoptError, match="not a string"):
        joint_trajectory(unicycle_traj, "x")
    with pytest.raises(StratoptError, match="no joint"):
        joint_trajectory(unicycle_traj, [])
    n = unicycle_traj.t.size
    extra = JointColumns(("x",), np.zeros((n, 1)), np.zeros((n, 1)), np.zeros((n, 1)))
    with pytest.raises(StratoptError, match="'x' is repeated"):
        joint_trajectory(unicycle_traj, columns=extra)
    short = JointColumns(("q",), np.zeros((n - 1, 1)), np.zeros((n - 1, 1)), np.zeros((n - 1, 1)))
    with pytest.raises(StratoptError, match=rf"positions of shape \({n - 1}, 1\)"):
        joint_trajectory(unicycle_traj, columns=short)
    with pytest.raises(StratoptError, match="no drawing"):
        leg_coordinates(unicycle_traj, SimpleNamespace(contacts={}, parameters={}), None)
    data = joint_trajectory(unicycle_traj)
    with pytest.raises(StratoptError, match="suffix"):
        save_joint_trajectory(tmp_path / "motion.csv", data)
    assert not (tmp_path / "motion.csv").exists()


def test_a_trajectory_without_derivatives_or_with_bad_values_is_refused() -> None:
    bare = SampledTrajectory(
        t=np.array([0.0, 1.0]),
        states=np.zeros((2, 1)),
        inputs=np.zeros((2, 0)),
        segment=np.zeros(2, dtype=int),
        stratum=["S0", "S0"],
        state_names=["q"],
        input_names=[],
    )
    with pytest.raises(StratoptError, match="no state_rates"):
        joint_trajectory(bare)
    with pytest.raises(StratoptError, match="not finite at t = 1 s"):
        joint_trajectory(_synthetic([0.0, 1.0], np.array([[0.0], [math.nan]])))
    with pytest.raises(StratoptError, match="times decrease"):
        joint_trajectory(_synthetic([0.0, 2.0, 1.0], np.zeros((3, 1))))
    with pytest.raises(StratoptError, match="expected a SampledTrajectory"):
        joint_trajectory(object())


def test_the_schema_and_the_check_refuse_a_wrong_document(unicycle_traj) -> None:
    schema = joint_trajectory_schema()
    good = joint_trajectory(unicycle_traj)
    wrong = json.loads(json.dumps(good))
    wrong["points"][1]["time_from_start"]["nanosec"] = NS
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(wrong, schema)
    with pytest.raises(StratoptError, match=r"points\[1\]\.time_from_start: nanosec"):
        check_joint_trajectory(wrong)
    missing = json.loads(json.dumps(good))
    del missing["points"][0]["effort"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(missing, schema)
    with pytest.raises(StratoptError, match=r"points\[0\]"):
        check_joint_trajectory(missing)
    uneven = json.loads(json.dumps(good))
    uneven["points"][2]["positions"].append(0.0)  # the schema cannot see this
    with pytest.raises(StratoptError, match=r"points\[2\]\.positions: must be 3 finite numbers"):
        check_joint_trajectory(uneven)
    backwards = json.loads(json.dumps(good))
    backwards["points"][3]["time_from_start"] = backwards["points"][2]["time_from_start"]
    with pytest.raises(StratoptError, match="strictly increase"):
        check_joint_trajectory(backwards)


def test_state_columns_are_the_states_and_their_derivatives(unicycle_traj) -> None:
    columns = state_columns(unicycle_traj)
    assert columns.names == ("x", "y", "th")
    np.testing.assert_array_equal(columns.velocities, unicycle_traj.state_rates)


# -- helpers --------------------------------------------------------------------------------------


def _synthetic(t, x, xd=None, xdd=None, names=None) -> SampledTrajectory:
    """A SampledTrajectory of given samples (one segment, no inputs)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    return SampledTrajectory(
        t=t,
        states=x,
        inputs=np.zeros((t.size, 0)),
        segment=np.zeros(t.size, dtype=int),
        stratum=["S0"] * t.size,
        state_names=list(names or [f"q{i}" for i in range(x.shape[1])]),
        input_names=[],
        rate=RATE,
        input_rates=np.zeros((t.size, 0)),
        state_rates=np.zeros_like(x) if xd is None else xd,
        state_accelerations=np.zeros_like(x) if xdd is None else xdd,
    )


def test_the_python_api_page_example_runs(tmp_path, monkeypatch) -> None:
    """The block of docs/python_api.md's export section runs and writes a valid document."""
    page = (ROOT / "docs" / "python_api.md").read_text(encoding="utf-8")
    section = page.split("## Exporting a joint trajectory (ROS 2)")[1].split("\n## ")[0]
    block = re.search(r"```python\n(.*?)```", section, flags=re.S)
    assert block is not None
    monkeypatch.chdir(ROOT)
    scope = {"stratopt": stratopt, "out": tmp_path}
    exec(compile(block.group(1), "docs/python_api.md", "exec"), scope)  # the page's own code
    loaded = yaml.safe_load((tmp_path / "hexapod.yaml").read_text(encoding="utf-8"))
    assert loaded == scope["data"]
    _validate(loaded)
    _validate(scope["legs_only"])
    assert scope["legs_only"]["joint_names"] == list(scope["legs"].names)
