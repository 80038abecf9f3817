"""The last bad inputs of issue 26 that exited 1 or wrote where they should not: each exit 2
with a message naming the file and field, nothing written.

* ``stratopt compare`` with a ``compare.peer`` for another model (``flatsys_car`` on the
  unicycle, ``ocp_unicycle`` on the kinematic car): a ``StopIteration`` or a python-control
  ``ValueError`` after the whole comparison ran (exit 1); now refused before any work.
* a recorded plan model with dynamics that cannot be evaluated where the plan goes
  (``th: "w/x"`` at ``x = 0``, ``w*log(x)``) in ``simulate``, ``retime`` and ``animate``: a
  ``ZeroDivisionError`` or an integrator failure (exit 1); now the plan file, the model, the
  segment and the point are named, as the same dynamics in a problem file name the point.
* ``-o ''`` (and ``--summary ''``): ``Path("")`` is the current directory, so the command wrote
  into the folder it ran in; now a usage error.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from stratopt.plan import record_hash

from .conftest import CONFIGS, PROBLEMS, ROOT, run_cli


def _edited_plan(tmp_path: Path, rate: str) -> Path:
    """The committed unicycle plan with its recorded ``th`` rate replaced and the model hash
    recomputed (a careful forger: the hash check passes)."""
    folder = tmp_path / "plan"
    shutil.copytree(ROOT / "results" / "unicycle", folder)
    plan = folder / "plan.json"
    data = json.loads(plan.read_text(encoding="utf-8"))
    data["model"]["strata"][0]["dynamics"]["th"] = rate
    data["model_hash"] = record_hash(data["model"])
    plan.write_text(json.dumps(data), encoding="utf-8")
    return plan


PLAN_COMMANDS = [
    ["simulate", "{plan}"],
    ["retime", "{plan}", "-o", "{out}"],
    ["animate", "{plan}", "-o", "{out}/a.gif"],
]


@pytest.mark.parametrize("rate", ["w/x", "w/th", "w*x**-2", "w*log(x)", "w*sqrt(x - 1)"])
@pytest.mark.parametrize("command", PLAN_COMMANDS, ids=lambda c: c[0])
def test_a_recorded_model_singular_on_the_plan_is_bad_input(tmp_path, rate, command):
    plan = _edited_plan(tmp_path, rate)
    out = tmp_path / "out"
    done = run_cli(*[a.format(plan=plan, out=out) for a in command], "-q")
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr
    assert str(plan) in done.stderr
    assert "x = 0, y = 0, th = 0" in done.stderr  # the point, as a problem file's check names it
    assert not out.exists()


def test_dynamics_singular_along_a_segment_name_the_segment_and_the_point(tmp_path):
    """Finite at the start, singular where the segment goes (``log(x)`` once x < 0): the
    re-simulation names the segment, its stratum and the state (ModelError, exit 2)."""
    from stratopt.errors import ModelError
    from stratopt.pipeline import load_system
    from stratopt.plan import Segment
    from stratopt.simulate import HybridSimulator

    problem = tmp_path / "p.yaml"
    problem.write_text(
        "name: crossing\nstates: [x, y]\ninputs: [v, w]\ndynamics: {x: v, y: w*log(x)}\n",
        encoding="utf-8",
    )
    system, _ = load_system(problem)
    segments = [Segment("S0", 0.5, (-1.0, 0.0)), Segment("S0", 2.0, (-1.0, 1.0))]
    with pytest.raises(ModelError) as raised:
        HybridSimulator(system).run([1.0, 0.0], segments)
    message = str(raised.value)
    assert "segment 1 (stratum S0)" in message
    assert "the dynamics cannot be evaluated at x = " in message


def test_the_same_dynamics_in_a_problem_file_name_the_point(tmp_path):
    """The behaviour the plan commands now match: ``check`` of the problem file exits 2 naming
    the start."""
    problem = tmp_path / "p.yaml"
    text = (PROBLEMS / "unicycle.yaml").read_text(encoding="utf-8")
    problem.write_text(text.replace("th: w", "th: w/x"), encoding="utf-8")
    done = run_cli("check", str(problem), "-q")
    assert done.returncode == 2, done.stderr
    assert "x = 0, y = 0, th = 0" in done.stderr


def test_a_regular_recorded_model_still_simulates(tmp_path):
    """The rate check does not refuse a model that is finite on the plan (a rate multiplied by
    a term that is singular elsewhere only: ``log(x + 10)``)."""
    plan = _edited_plan(tmp_path, "w + 0*log(x + 10)")
    done = run_cli("simulate", str(plan), "-q")
    assert done.returncode == 0, done.stderr


def _peer_config(tmp_path: Path, config: str, peer: str) -> Path:
    data = yaml.safe_load((CONFIGS / "compare" / f"{config}.yaml").read_text(encoding="utf-8"))
    data["problem"] = str((CONFIGS / "compare" / data["problem"]).resolve())
    data["compare"].update(goals=1, peer=peer)
    path = tmp_path / "cmp.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("config", "peer", "reason"),
    [
        ("unicycle", "flatsys_car", "3 states and 2 inputs"),
        ("kinematic_car", "ocp_unicycle", "4 states and 2 inputs"),
    ],
)
def test_a_compare_peer_for_another_model_is_refused_before_any_work(
    tmp_path, config, peer, reason
):
    path = _peer_config(tmp_path, config, peer)
    out = tmp_path / "out"
    done = run_cli("compare", str(path), "-o", str(out), "-q")
    assert done.returncode == 2, done.stderr
    assert f"{path}: compare.peer: {peer} solves" in done.stderr
    assert reason in done.stderr
    assert not out.exists()


def test_a_peer_of_the_right_size_but_other_dynamics_is_refused(tmp_path):
    """Three states and two inputs are not enough: the rates are compared at seeded points."""
    problem = tmp_path / "p.yaml"
    text = (PROBLEMS / "unicycle.yaml").read_text(encoding="utf-8")
    problem.write_text(text.replace("th: w", "th: 2*w"), encoding="utf-8")
    path = _peer_config(tmp_path, "unicycle", "ocp_unicycle")
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    data["problem"] = str(problem)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    done = run_cli("compare", str(path), "-o", str(tmp_path / "out"), "-q")
    assert done.returncode == 2, done.stderr
    assert "rates differ from it at" in done.stderr


def test_the_committed_peers_fit_their_models():
    from stratopt.compare.peers import check_peer_model
    from stratopt.config import load_run
    from stratopt.pipeline import build_system

    for name in ("unicycle", "kinematic_car"):
        run = load_run(CONFIGS / "compare" / f"{name}.yaml")
        system, _ = build_system(run.problem)
        check_peer_model(run.compare.peer, system, name)  # raises when it does not fit


@pytest.mark.parametrize(
    "command",
    [
        ["solve", "unicycle", "--outputs", "plan", "-o", ""],
        ["solve", "unicycle", "--outputs", "plan", "-o", "{tmp}/s", "--summary", ""],
        ["solve", "unicycle", "--outputs", "plan", "-o", "  "],
        ["retime", "{plan}", "-o", ""],
        ["animate", "{plan}", "-o", ""],
        ["compare", "compare/unicycle", "--goals", "1", "-o", ""],
        ["sweep", "{tmp}/missing.yaml", "-o", ""],
    ],
    ids=["solve", "summary", "blank", "retime", "animate", "compare", "sweep"],
)
def test_an_empty_output_path_is_a_usage_error(tmp_path, command):
    work = tmp_path / "cwd"
    work.mkdir()
    plan = tmp_path / "plan.json"
    shutil.copy(ROOT / "results" / "unicycle" / "plan.json", plan)
    args = [a.format(tmp=tmp_path, plan=plan) for a in command]
    done = run_cli(*args, cwd=work)
    assert done.returncode == 2, done.stderr
    assert "an empty path names no file or folder" in " ".join(done.stderr.split())
    assert list(work.iterdir()) == []
    assert not (tmp_path / "s").exists()
