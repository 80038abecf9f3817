"""Model B on the geometry of issue 28, item 4: thin objects, a third finger passing a holding
finger, start tips snapped onto their faces; the suite's new case kinds.

Every solved case is re-simulated independently against the world (:func:`check_plan`, the
same check ``stratopt simulate`` runs) and its finger gap checked on every re-simulated sample.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from stratopt.config import ConfigError
from stratopt.config.relocation import load_regrasp_run
from stratopt.manipulation.check import check_plan
from stratopt.manipulation.driver import plan_relocation
from stratopt.manipulation.model import START_SNAP_TOLERANCE
from stratopt.manipulation.regrasp import Polygon, best_face_closure, force_closure_margin

from .manipulation_fixtures import REGRASP_GROUP, invoke_cli

pytestmark = pytest.mark.xdist_group(REGRASP_GROUP)
ROOT = Path(__file__).resolve().parents[1]


def _write(tmp_path: Path, case) -> Path:
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(case.problem))
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump({**case.run, "problem": "problem.yaml"}))
    return path


def _min_gap(run, res, chk) -> float:
    """The smallest distance of two tips over every re-simulated sample, minus finger_gap."""
    worst = np.inf
    for _, ys in chk.simulation.samples:
        for y in ys:
            worst = min(worst, run.truth.limit_values(y)["no_collision"])
    return float(worst)


def _solve(path: Path):
    run = load_regrasp_run(path)
    res = plan_relocation(run)
    chk = check_plan(run.truth, run.true_start, res.segments)
    return run, res, chk


def _thin_cases(predicate, count: int = 1):
    """The first feasible thin cases of the suite's generator (seeds 0, 1, ...) that satisfy
    ``predicate(case, polygon)``."""
    from benchmarks.relocation_suite.top import draw_kind

    out = []
    for seed in range(8):
        for case in draw_kind("thin", seed, 12):
            poly = Polygon(tuple(map(tuple, case.problem["manipulation"]["vertices"])))
            if predicate(case, poly):
                out.append(case)
                if len(out) == count:
                    return out
    raise AssertionError("the generator drew no such thin case")


def _width(poly: Polygon) -> float:
    return poly.offset("2") + poly.offset("4")


# ---------------------------------------------------------------------- 1. thin objects
def test_best_face_closure_keeps_the_distance():
    """On a plate 0.03 wide the best pair straight across is 0.03 apart; with a minimum distance
    of 0.04 the best pair is offset along the faces by ``dx``, at least ``sqrt(0.04^2 - w^2)``
    and at most one sample spacing more, with the margin ``atan(mu) - atan(dx / w)``."""
    P = Polygon.rectangle(0.08, 0.015)
    mu, count, cm = 0.9, 81, 0.006
    spacing = (0.16 - 2 * cm) / (count - 1)
    free, pair = best_face_closure(P, "2", "4", mu, cm, count)
    kept, kpair = best_face_closure(P, "2", "4", mu, cm, count, min_distance=0.04)
    assert np.linalg.norm(pair[0] - pair[1]) == pytest.approx(0.03)
    assert free == pytest.approx(np.arctan(mu))
    dx = abs(float(kpair[0][0] - kpair[1][0]))
    assert np.sqrt(0.04**2 - 0.03**2) <= dx <= np.sqrt(0.04**2 - 0.03**2) + spacing
    assert kept == pytest.approx(np.arctan(mu) - np.arctan(dx / 0.03), abs=1e-12)
    none, _ = best_face_closure(P, "2", "4", mu, cm, count, min_distance=1.0)
    assert none == -np.pi


@pytest.mark.parametrize("which", [0, 1])
def test_thin_plate_thinner_than_the_gap_converges(tmp_path, which):
    """Generated thin plates narrower than finger_gap + collision_margin (0.035), fingers from
    the ends onto the two long sides: the point of largest margin straight across would break
    the gap, so the repair chooses among the closure points those keeping it; the plan passes
    the independent check and keeps finger_gap on every sample."""
    case = _thin_cases(
        lambda c, p: (
            c.feasible and c.run["start_faces"] == {"1": "1", "2": "3"} and _width(p) < 0.035
        ),
        2,
    )[which]
    run, res, chk = _solve(_write(tmp_path, case))
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    assert _min_gap(run, res, chk) >= -1e-9
    repair = next(d for d in res.decisions if d.kind == "force_closure_repair")
    assert "keeping finger_gap" in repair.message
    # the best-margin point would have been within the gap of finger 1
    holder = run.truth.contact_point(res.final, "1")
    assert np.linalg.norm(np.array(repair.data["target"]) - holder) >= 0.035 - 1e-9
    assert "collision_alternate" not in res.kinds()
    assert run.truth.grasp_margin(res.final, res.final_assignment) > 0


def test_thin_plate_from_the_sides_to_the_ends_converges(tmp_path):
    """A generated thin plate held on its long sides at points offset to keep the gap, regrasped
    onto its ends."""
    case = _thin_cases(lambda c, p: c.feasible and c.run["start_faces"] == {"1": "2", "2": "4"})[0]
    run, res, chk = _solve(_write(tmp_path, case))
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    assert _min_gap(run, res, chk) >= -1e-9


def test_plate_too_thin_to_close_keeping_the_gap_is_refused(tmp_path):
    """Generated plates 0.014-0.02 wide: every pair of points of the long sides 0.03 apart is out
    of force closure, so the goal is refused before any motion naming the gap (the runner's
    reason key), and the written plan passes ``stratopt simulate``."""
    from benchmarks.relocation_suite.__main__ import run_case

    case = _thin_cases(lambda c, p: not c.feasible)[0]
    row = run_case(case, "top", tmp_path, 120.0)
    assert row.outcome == "refused", row.message
    assert row.reason == "no force closure keeping finger_gap"
    assert "finger_gap 0.03" in row.message
    assert row.simulate_exit == 0 and row.segments == 0


# ---------------------------------------------------------------------- 2. passing a finger
def _passing_case(seed: int):
    from benchmarks.relocation_suite.top import draw_kind

    return draw_kind("passing", seed, 1)[0]


@pytest.mark.parametrize("seed", [0, 3])
def test_third_finger_passes_a_holding_finger(tmp_path, seed):
    """Generated three-finger cases: finger 3 crosses two corners, the face between held by
    finger 1 or 2 at its midpoint. Going around the corner at the standoff and lifting over the
    object come within the (planar) gap of the holding finger; the passing route keeps
    ``finger_gap + collision_margin`` from it. Converges, the two holders keep force closure,
    every sample keeps finger_gap, and the plan passes the independent check."""
    case = _passing_case(seed)
    run, res, chk = _solve(_write(tmp_path, case))
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    kinds = res.kinds()
    assert "obstacle_pass_finger" in kinds
    passing = next(d for d in res.decisions if d.kind == "obstacle_pass_finger")
    assert passing.finger == "3"
    assert "obstacle_go_around_rejected" in kinds or "collision_pass" in kinds
    # the route runs D from the faces of the relocation: every point of it keeps the gap from
    # the fingers standing on them
    route = np.array([p[:2] for p in passing.data["route"]])
    for f in ("1", "2"):
        q = run.model.contact_point(run.start, f)  # the holders do not move
        gaps = [np.linalg.norm(route[k] - q) for k in range(len(route))]
        assert min(gaps) >= run.model.geometry.finger_gap
    assert _min_gap(run, res, chk) >= -1e-9
    assert res.final_assignment == dict(sorted(case.run["goal"].items()))
    assert [d.finger for d in res.decisions if d.kind == "relocated"] == ["3", "3"]


def test_passing_route_runs_at_the_offset_from_both_faces(tmp_path):
    """The passing route's corner point lies D from both face lines (on the bisector), its legs
    along the faces D from them (object frame of the estimate)."""
    from stratopt.manipulation.driver import RelocationDriver

    case = _passing_case(0)
    run = load_regrasp_run(_write(tmp_path, case))
    drv = RelocationDriver(run.model, run)
    steps = drv.steps
    steps.start()
    f3, a = "3", run.start_faces["3"]
    P = steps.belief
    b = P.next_face(a)
    target = P.point(b, P.interval(b)[0] + 0.02)
    steps.corners[P.corner_name(a, b)] = {"estimate": P.corner(P.corner_name(a, b)).tolist()}
    route = steps._passing_route(f3, a, b, target)
    D = steps._pass_offset()
    assert run.model.geometry.finger_gap + steps.opts.collision_margin <= D
    q0, q1, q2, q3 = (np.asarray(route[k][0]) for k in (0, 1, 2, 3))
    assert np.allclose(q1 - q0, P.normal(a) * D)  # out from the finger's point on face a
    assert float(P.normal(a) @ q2) - P.offset(a) == pytest.approx(D, abs=1e-12)
    for q in (q2, q3):
        assert float(P.normal(b) @ q) - P.offset(b) == pytest.approx(D, abs=1e-12)


# ---------------------------------------------------------------------- 3. start snap
def _demo_run(tmp_path: Path, dx: float) -> Path:
    run = yaml.safe_load((ROOT / "configs" / "regrasp.yaml").read_text())
    run["problem"] = str((ROOT / "configs" / run["problem"]).resolve())
    run["start"]["x_1"] += dx  # finger 1 on face 1 (x = A): off along its normal
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(run))
    return path


@pytest.mark.parametrize("seed", range(3))
def test_start_tip_within_the_tolerance_is_snapped(tmp_path, seed):
    """A start tip 0.5 mm off its face (outside or inside, a random direction mixed in) is moved
    onto the face along its normal; the rest of the state is kept."""
    rng = np.random.default_rng(seed)
    exact = load_regrasp_run(_demo_run(tmp_path, 0.0))
    off = 5e-4 * (1 if rng.uniform() < 0.5 else -1)
    path = _demo_run(tmp_path, off)
    doc = yaml.safe_load(path.read_text())
    dy = float(rng.uniform(-0.005, 0.005))
    doc["start"]["y_1"] += dy  # along the face: kept
    path.write_text(yaml.safe_dump(doc))
    run = load_regrasp_run(path)
    m = run.truth  # the demo's run gives a belief: the problem's object is the world
    assert abs(m.face_level(run.start, "1", "1")) <= 1e-12
    assert m.tip(run.start, "1") == pytest.approx(m.tip(exact.start, "1") + [0.0, dy], abs=1e-12)
    assert np.array_equal(m.tip(run.start, "2"), m.tip(exact.start, "2"))


def test_start_tip_farther_than_the_tolerance_is_refused_exit_2(tmp_path):
    """5 mm off its face: exit 2, the message names the distance, the face and the tolerance."""
    path = _demo_run(tmp_path, 5e-3)
    with pytest.raises(ConfigError) as exc:
        load_regrasp_run(path)
    msg = str(exc.value)
    assert "run.yaml:" in msg and "0.005 from its start face 1" in msg
    assert f"START_SNAP_TOLERANCE = {START_SNAP_TOLERANCE}" in msg
    out = invoke_cli("solve", str(path), "-o", str(tmp_path / "out"))
    assert out.returncode == 2
    assert "START_SNAP_TOLERANCE" in out.stdout + out.stderr


def test_snapped_start_solves_and_simulates(tmp_path):
    """The 0.5 mm case solves, and ``stratopt simulate`` of its plan exits 0."""
    path = _demo_run(tmp_path, -5e-4)
    out = invoke_cli("solve", str(path), "-o", str(tmp_path / "out"))
    assert out.returncode == 0, out.stdout + out.stderr
    sim = invoke_cli("simulate", str(tmp_path / "out" / "plan.json"))
    assert sim.returncode == 0, sim.stdout


# ---------------------------------------------------------------------- 4. the suite's kinds
def test_suite_kinds_are_seeded_with_their_own_streams():
    """Each kind draws from its own stream: a kind's cases do not depend on how many cases of the
    other kinds are drawn, and a longer draw starts with the shorter one."""
    from benchmarks.relocation_suite.top import draw_kind, generate_cases, kind_counts

    n = kind_counts(24)
    assert n["thin"] >= 4 and n["passing"] >= 4 and sum(n.values()) == 24
    cases = generate_cases(5, 24)
    assert [c.name for c in cases] == [f"top-{i:03d}" for i in range(24)]
    start = 0
    for kind, k in n.items():
        alone = draw_kind(kind, 5, k, start)
        assert [c.problem for c in alone] == [c.problem for c in cases[start : start + k]]
        longer = draw_kind(kind, 5, k + 2, start)
        assert [c.run for c in longer[:k]] == [c.run for c in alone]
        start += k


def test_thin_and_passing_cases_follow_their_rules():
    """The construction rules of top.py's docstring, checked on the drawn geometry."""
    from benchmarks.relocation_suite.top import (
        CLOSURE_MARGIN,
        PARAMETERS,
        THIN_ASPECT_RANGE,
        THIN_INFEASIBLE_WIDTH,
        draw_kind,
    )

    gap, cm = PARAMETERS["finger_gap"], PARAMETERS["corner_margin"]
    for seed in range(3):
        for c in draw_kind("thin", seed, 8):
            P = Polygon(tuple(map(tuple, c.problem["manipulation"]["vertices"])))
            w, length = _width(P), 2 * P.half_length("2")
            mu = c.problem["parameters"]["mu"]
            assert w / length < THIN_ASPECT_RANGE[1] * 1.3
            if c.feasible:
                continue
            assert THIN_INFEASIBLE_WIDTH[0] * 0.8 < w < THIN_INFEASIBLE_WIDTH[1] * 1.2
            assert best_face_closure(P, "2", "4", mu, cm, 41, gap)[0] < 0
        for c in draw_kind("passing", seed, 4):
            assert c.feasible and c.problem["manipulation"]["fingers"] == 3
            P = Polygon(tuple(map(tuple, c.problem["manipulation"]["vertices"])))
            sf, goal = c.run["start_faces"], c.run["goal"]
            assert goal["1"] == sf["1"] and goal["2"] == sf["2"]
            a, g = sf["3"], goal["3"]
            assert not P.adjacent(a, g) and a != g
            via = {P.next_face(a), P.previous_face(a)} & {P.next_face(g), P.previous_face(g)}
            assert via & {sf["1"], sf["2"]}
            mid = [P.point(sf[f], P.centre(sf[f])) for f in ("1", "2")]
            fc = force_closure_margin(
                mid[0],
                -P.normal(sf["1"]),
                mid[1],
                -P.normal(sf["2"]),
                c.problem["parameters"]["mu"],
            )
            assert fc >= CLOSURE_MARGIN
