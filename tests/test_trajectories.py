"""Trajectories a follower can use and problems built in Python (issue 16 item 5): ``solve --rate``,
sampled trajectories as CSV, NPZ and JSON with the state and input names, problems from a dict or
SymPy expressions checked as files are, ``stratopt --version``."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
import sympy

import stratopt
from stratopt.config import ConfigError, load_problem
from stratopt.config.model_record import model_hash, model_record
from stratopt.errors import StratoptError

from .conftest import CONFIGS, PROBLEMS, ROOT, run_cli

RATE = 20.0
"""Samples per second of the tests (the unicycle plan lasts about 3 s: some 60 rows)."""
EXACT = 1e-9


@pytest.fixture(scope="module")
def unicycle() -> stratopt.PlanResult:
    return stratopt.Planner(stratopt.load_run(CONFIGS / "unicycle.yaml")).plan()


def test_solve_rate_writes_a_sampled_trajectory_with_the_plan(tmp_path: Path) -> None:
    plain, sampled = tmp_path / "plain", tmp_path / "sampled"
    for out, extra in ((plain, ()), (sampled, ("--rate", str(RATE)))):
        proc = run_cli(
            "solve", str(CONFIGS / "unicycle.yaml"), "-o", str(out), "--outputs", "plan", *extra
        )
        assert proc.returncode == 0, proc.stderr
    assert not (plain / "sampled_trajectory.csv").exists()
    assert (plain / "plan.json").read_bytes() == (sampled / "plan.json").read_bytes()
    rows = list(csv.DictReader(io.StringIO((sampled / "sampled_trajectory.csv").read_text())))
    data = json.loads((sampled / "plan.json").read_text())
    header = list(rows[0])
    derivatives = [
        *(f"{u}_dot" for u in data["input_names"]),
        *(f"{x}_dot" for x in data["state_names"]),
        *(f"{x}_ddot" for x in data["state_names"]),
    ]
    assert header == [
        "t",
        "segment",
        "stratum",
        *data["state_names"],
        *data["input_names"],
        *derivatives,
    ]
    t = np.array([float(r["t"]) for r in rows])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(data["duration"], abs=1e-12)
    np.testing.assert_allclose(np.diff(t)[:-1], 1.0 / RATE, rtol=0, atol=1e-12)
    end = np.array([float(rows[-1][n]) for n in data["state_names"]])
    assert np.max(np.abs(end - np.array(data["reached"][-1]))) <= EXACT


@pytest.mark.parametrize("rate", ["0", "-5", "nan", "inf"])
def test_solve_rate_must_be_finite_and_positive(rate: str, tmp_path: Path) -> None:
    proc = run_cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(tmp_path), "--rate", rate)
    assert proc.returncode == 2
    assert "--rate" in proc.stderr


def test_sample_writes_csv_npz_and_json_with_the_names(unicycle, tmp_path: Path) -> None:
    traj = unicycle.sample(RATE)
    assert traj.rate == RATE
    paths = [traj.write(tmp_path / f"traj{suffix}") for suffix in (".csv", ".npz", ".json")]
    assert [p.name for p in paths] == ["traj.csv", "traj.npz", "traj.json"]
    assert (tmp_path / "traj.csv").read_text() == traj.to_csv()
    with np.load(tmp_path / "traj.npz", allow_pickle=False) as npz:
        assert list(npz["state_names"]) == unicycle.state_names
        assert list(npz["input_names"]) == unicycle.input_names
        np.testing.assert_array_equal(npz["t"], traj.t)
        np.testing.assert_array_equal(npz["states"], traj.states)
        np.testing.assert_array_equal(npz["inputs"], traj.inputs)
        np.testing.assert_array_equal(npz["segment"], traj.segment)
        assert list(npz["stratum"]) == traj.stratum and float(npz["rate"]) == RATE
    data = json.loads((tmp_path / "traj.json").read_text())
    assert data["state_names"] == unicycle.state_names
    assert data["input_names"] == unicycle.input_names
    assert data["t"] == traj.t.tolist() and data["states"] == traj.states.tolist()
    # the same trajectory gives the same bytes (no time stamps in the archive)
    again = traj.save_npz(tmp_path / "again.npz")
    assert again.read_bytes() == (tmp_path / "traj.npz").read_bytes()
    with pytest.raises(StratoptError, match="unknown trajectory format"):
        traj.write(tmp_path / "traj.txt")


def test_sample_refuses_an_absurd_number_of_samples(unicycle) -> None:
    with pytest.raises(StratoptError, match="more than"):
        unicycle.sample(1e12)


def test_a_problem_from_a_dict_is_the_problem_of_the_file() -> None:
    import yaml

    data = yaml.safe_load((PROBLEMS / "hexapod.yaml").read_text(encoding="utf-8"))
    from_dict = stratopt.problem_from_dict(data)
    assert model_hash(model_record(from_dict)) == model_hash(
        model_record(load_problem(PROBLEMS / "hexapod.yaml"))
    )
    assert stratopt.Problem.from_dict(data).state_names == from_dict.state_names
    data["strata"]["S1"]["dynamics"]["x"] = "cos(th)*u1*u2"
    with pytest.raises(ConfigError, match=r"<dict>: strata\.S1\.dynamics\.x: not linear"):
        stratopt.problem_from_dict(data)
    with pytest.raises(ConfigError, match=r"<dict>: states: Input should be a valid list"):
        stratopt.problem_from_dict({**data, "states": "x"})


def test_a_problem_from_sympy_is_checked_and_plans() -> None:
    x, y, th, v, w = sympy.symbols("x y th v w")
    file_problem = load_problem(PROBLEMS / "unicycle.yaml")
    problem = stratopt.Problem.from_sympy(
        "unicycle",
        [x, y, th],
        [v, w],
        dynamics=sympy.Matrix([sympy.cos(th) * v, sympy.sin(th) * v, w]),
        description=file_problem.description,
        limits=file_problem.limits,
    )
    assert model_hash(model_record(problem)) == model_hash(model_record(file_problem))
    plan = stratopt.Planner(problem, start=[0.0, 0.0, 0.0]).plan([0.0, 1.0, 0.0])
    assert plan.success and plan.max_error <= EXACT
    with pytest.raises(ConfigError, match=r"<sympy>: dynamics\.x: unknown function 'sign'"):
        stratopt.problem_from_sympy("u", [x, y, th], [v, w], dynamics=[sympy.sign(th) * v, 0, w])
    with pytest.raises(ConfigError, match=r"<sympy>: dynamics\.th: has drift"):
        stratopt.problem_from_sympy("u", [x, y, th], [v, w], dynamics={x: v, th: w + 1})
    with pytest.raises(ConfigError, match=r"<sympy>: dynamics: 2 rates for 3 states"):
        stratopt.problem_from_sympy("u", [x, y, th], [v, w], dynamics=[v, w])


def test_a_stratified_problem_from_sympy() -> None:
    """The hexapod's two-stratum core with contacts, from SymPy, equals the file's strata S12, S1."""
    x, y, th, h1, h2, u1, u2, u4, l = sympy.symbols("x y th h1 h2 u1 u2 u4 l")
    problem = stratopt.problem_from_sympy(
        "two",
        [x, y, th, h1, h2],
        [u1, u2, u4],
        parameters={l: 0.5},
        contacts={"c1": h1, "c2": {"level": h2, "label": "tripod 2"}},
        strata={
            "S12": {
                "contacts": ["c1", "c2"],
                "dynamics": {x: sympy.cos(th) * (u1 + u2), th: l * (u1 - u2)},
            },
            "S1": {"contacts": ["c1"], "dynamics": {x: sympy.cos(th) * u1, h2: u4}},
        },
    )
    assert list(problem.strata) == ["S12", "S1"]
    assert problem.contacts["c2"].label == "tripod 2"
    assert problem.parameters == {"l": 0.5}


def test_version() -> None:
    proc = run_cli("--version")
    assert proc.returncode == 0
    found = re.search(r'^version = "([^"]+)"$', (ROOT / "pyproject.toml").read_text(), re.M)
    assert found is not None
    version = found.group(1)
    assert proc.stdout.strip() == f"stratopt {version}" == f"stratopt {stratopt.__version__}"


def test_save_with_a_rate_writes_the_cli_file(unicycle, tmp_path: Path) -> None:
    out = unicycle.save(tmp_path / "run", outputs="plan", rate=RATE)
    assert (out / "sampled_trajectory.csv").read_text() == unicycle.sample(RATE).to_csv()
