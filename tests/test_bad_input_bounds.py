"""Bounded work and the documented exit code of every bad input (issue 13, Build items 2 and 3).

Each case runs the command in process (typer's CliRunner), checks its exit code, that it printed
one ``error:`` line and no traceback, and that it finished within :data:`CASE_SECONDS`. The inputs
are those a hostile or careless user tried: small files that made stratopt work for minutes or read
until memory ran out, and inputs that ended in exit 1 ("internal error") instead of exit 2.
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

import stratopt
from stratopt.cli import app
from stratopt.errors import (
    EXIT_BAD_INPUT,
    EXIT_NOT_CONTROLLABLE,
    EXIT_NOT_CONVERGED,
    EXIT_OK,
    EXIT_TERMINATED,
    EXIT_TIME_LIMIT,
)

from .conftest import CONFIGS, PROBLEMS, ROOT

CASE_SECONDS = 10.0
"""Every case must finish within this wall time (the issue's bound)."""

UNICYCLE_TEMPLATE = """name: {name}
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: cos(th)*v
  y: sin(th)*v
  th: "{th}"
"""


def invoke(*args: str) -> tuple[int, str, str, float]:
    """Run ``stratopt ARGS`` in process: exit code, stdout, stderr and wall time."""
    start = time.perf_counter()
    result = CliRunner().invoke(app, [str(a) for a in args])
    elapsed = time.perf_counter() - start
    return result.exit_code, result.stdout, result.stderr, elapsed


def expect(code: int, *args: str, fragments: tuple[str, ...] = ()) -> str:
    """Run a case; assert its exit code, one clean error line (when failing), no traceback, the
    fragments in stderr and the time bound. Returns stderr."""
    got, out, err, elapsed = invoke(*args)
    assert got == code, (got, out[-500:], err[-1500:])
    assert "Traceback" not in out + err
    assert "internal error" not in err
    if code not in (EXIT_OK, EXIT_NOT_CONVERGED):  # a non-converged solve prints its table
        assert len([ln for ln in err.splitlines() if ln.startswith("error:")]) == 1, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert elapsed < CASE_SECONDS, elapsed
    return err


def problem_file(tmp_path: Path, th: str, name: str = "bad") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(UNICYCLE_TEMPLATE.format(name=name, th=th), encoding="utf-8")
    return path


def run_file(tmp_path: Path, problem: Path | str, start, goal, **sections) -> Path:
    data = {"name": "bad_run", "problem": str(problem), "start": start, "waypoints": [goal]}
    data.update(sections)
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# -- bounded symbolic work -------------------------------------------------------------------


@pytest.mark.slow
def test_nested_sine_check_is_bounded(tmp_path):
    """``w*sin^8(x)`` made check run > 120 s (simplify of every bracket); now it prints the
    brackets in their expanded form within the time bound."""
    path = problem_file(tmp_path, "w*sin(sin(sin(sin(sin(sin(sin(sin(x))))))))")
    got, out, err, elapsed = invoke("check", path)
    assert got == EXIT_OK, err
    assert "extended system (LS): 1, [1,2], [1,[1,2]]" in out
    assert elapsed < CASE_SECONDS


def test_brackets_of_tanh_and_a_quotient_print_within_the_time_bound(tmp_path):
    """Found by the 5000-example fuzz run: printing the brackets of ``tanh(1 - x)`` and ``x/y``
    took 117-130 s (``trigsimp`` rewrites tanh as a circular function and factors every
    intermediate); the display form now runs trigsimp only on circular, non-hyperbolic results."""
    path = tmp_path / "fz.yaml"
    path.write_text(
        "name: fz\nstates: [x, y, th]\ninputs: [v, w]\ndynamics:\n"
        "  x: tanh(1 - x)*v + (x / y)*w\n  y: (x / y)*v\n  th: tanh(1)*v\n",
        encoding="utf-8",
    )
    expect(EXIT_BAD_INPUT, "check", path, "-k", "2", fragments=("not finite",))
    got, out, err, elapsed = invoke("check", path, "-k", "3", "--at", "x=0.5,y=1")
    assert got == EXIT_OK, err
    assert "[2,[1,2]] = " in out and elapsed < CASE_SECONDS


def test_a_float_of_extreme_magnitude_keeps_check_within_the_time_bound(tmp_path):
    """Found by the fuzz run: ``sin(1e-300)`` is the float 1e-300, which SymPy's factorisation
    turns into a 300-digit rational: printing the brackets took 8 s of CPU (12 s under load)."""
    path = tmp_path / "fz.yaml"
    path.write_text(
        "name: fz\nstates: [x, y, th]\ninputs: [v, w]\ndynamics:\n"
        "  x: (exp(x) + atan(x))*v + exp(y)*w\n  y: sin(1e-300)*v\n  th: tanh(pi)*v\n",
        encoding="utf-8",
    )
    got, out, err, elapsed = invoke("check", path, "-k", "2")
    assert got == EXIT_NOT_CONTROLLABLE, err  # th and y move together: rank 2 of 3
    assert "[1,2] = " in out and elapsed < CASE_SECONDS


def test_a_tiny_imaginary_part_of_a_parameter_power_is_refused(tmp_path):
    """Found by the fuzz run: ``l**1e-9`` with ``l = -1`` is 1 + 3.1e-9 i; the parameter-only
    check let it pass as real (relative tolerance), and the compiler met ``I`` (exit 1)."""
    path = tmp_path / "fz.yaml"
    path.write_text(
        "name: fz\nstates: [x, y, th]\ninputs: [v, w]\nparameters: {l: -1}\ndynamics:\n"
        "  x: ((l ** 1e-9) - exp(x))*v\n  y: x*w\n",
        encoding="utf-8",
    )
    expect(EXIT_BAD_INPUT, "check", path, fragments=("dynamics.x", "not real"))


def test_abs_of_an_input_in_a_large_rate_is_not_linear(tmp_path):
    """Found by the fuzz run: the linearity test of a rate over the simplify budget is numerical,
    and the second input derivative of ``abs(v)*(...)`` holds ``DiracDelta``, which NumPy cannot
    evaluate (exit 1, NameError). A distribution is not a vanishing smooth function: exit 2."""
    terms = "+".join(f"sin({k}*x)*y" for k in range(1, 14))
    path = tmp_path / "fz.yaml"
    path.write_text(
        f'name: fz\nstates: [x, y, th]\ninputs: [v, w]\ndynamics:\n  x: "abs(v)*({terms})"\n'
        "  y: v\n  th: w\n",
        encoding="utf-8",
    )
    expect(EXIT_BAD_INPUT, "check", path, fragments=("dynamics.x", "not linear in the inputs"))


@pytest.mark.slow
def test_bracket_size_limit_names_the_bracket(tmp_path):
    path = problem_file(tmp_path, "w*sin(sin(sin(sin(sin(sin(sin(sin(x))))))))")
    expect(EXIT_BAD_INPUT, "check", path, "-k", "8", fragments=("nodes", "limit of symbolic work"))


def test_check_order_is_capped():
    expect(EXIT_BAD_INPUT, "check", PROBLEMS / "unicycle.yaml", "-k", "50", fragments=("1..8",))


def test_flat_sum_of_101_terms_is_not_deep_nesting(tmp_path):
    path = problem_file(tmp_path, "w*(" + "+".join(["x"] * 101) + ")")
    got, out, err, _ = invoke("check", path)
    assert got == EXIT_OK, err
    assert "101*x" in out


# -- bounded planning --------------------------------------------------------------------------

NO_BISECTION = {"segmenter": {"bisection": False}, "planner": {"max_iterations": 3}}


@pytest.mark.slow
def test_far_waypoint_stops_at_the_segment_limit(tmp_path):
    """A waypoint at x = 1e12 looped for minutes over ceil(duration / block) RK4 blocks."""
    cfg = run_file(tmp_path, PROBLEMS / "unicycle.yaml", [0, 0, 0], [1e12, 0, 0], **NO_BISECTION)
    expect(EXIT_NOT_CONVERGED, "solve", cfg, "-o", tmp_path / "out", "-q")
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert "limit 100 s" in plan["message"]
    assert plan["status"] == "partial"


def test_rank_drop_on_the_path_stops_at_the_segment_limit(tmp_path):
    """``th' = x w`` loses rank at x = 0: the pseudo-inverse asks for segments of 1e4-1e5 s.

    Two guards stop it, whichever sees it first: the formal ODE, whose inputs are unbounded on the
    line through x = 0, misses its tolerance (the step is not executed), or the step's word would
    run a segment longer than the limit of 100 s."""
    problem = problem_file(tmp_path, "x*w")
    cfg = run_file(tmp_path, problem, [1, 0, 0], [-1, 0.1, 0], **NO_BISECTION)
    expect(EXIT_NOT_CONVERGED, "solve", cfg, "-o", tmp_path / "out", "-q")
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert "limit 100 s" in plan["message"] or "formal ODE did not converge" in plan["message"]


def test_waypoint_beyond_1e100_is_refused(tmp_path):
    """A waypoint at 1e308 overflowed the distance to it (inf in plan.json: exit 1, fuzzer)."""
    cfg = run_file(tmp_path, PROBLEMS / "unicycle.yaml", [0, 0, 0], [1e308, 0, 0])
    expect(EXIT_BAD_INPUT, "solve", cfg, "-o", tmp_path / "o", fragments=("waypoints[0][0]",))


def test_parameter_division_by_zero_and_complex_power(tmp_path):
    """``2/l`` with ``l = 0`` and ``(-1)**tanh(1)`` ended in exit 1 (fuzzer)."""
    path = problem_file(tmp_path, "(2/l)*w")
    path.write_text(path.read_text().replace("dynamics:", "parameters: {l: 0}\ndynamics:"))
    expect(EXIT_BAD_INPUT, "check", path, fragments=("1/l", "not finite"))
    expect(
        EXIT_BAD_INPUT,
        "check",
        problem_file(tmp_path, "((1 - 2) ** tanh(1))*w"),
        fragments=("not real",),
    )


def test_lift_duration_is_capped(tmp_path):
    cfg = run_file(
        tmp_path, PROBLEMS / "unicycle.yaml", [0, 0, 0], [0, 1, 0], gait={"lift_duration": 1e12}
    )
    expect(EXIT_BAD_INPUT, "solve", cfg, "-o", tmp_path / "out", fragments=("gait.lift_duration",))


# -- degenerate and complex dynamics -----------------------------------------------------------


@pytest.mark.parametrize(
    ("th", "fragment"),
    [
        ("w/x", "not finite"),  # singular at the check point x = 0
        ("sqrt(-1)*w", "imaginary part"),
        ("1e308*w", "larger than 1e+100"),
        ("log(-2)*w", "imaginary part"),
    ],
)
def test_degenerate_dynamics_are_bad_input(tmp_path, th, fragment):
    expect(EXIT_BAD_INPUT, "check", problem_file(tmp_path, th), fragments=(fragment,))


def test_function_of_a_huge_parameter_is_refused(tmp_path):
    """``sin(exp(l))`` with ``l = 1e300`` hung in SymPy when the value was substituted (fuzzer)."""
    path = problem_file(tmp_path, "sin(exp(l))*w")
    path.write_text(path.read_text().replace("dynamics:", "parameters: {l: 1e300}\ndynamics:"))
    expect(
        EXIT_BAD_INPUT,
        "check",
        path,
        fragments=("dynamics.th", "sin(exp(l)) with the parameter values", "not finite"),
    )


def test_singular_start_in_solve_is_bad_input(tmp_path):
    problem = problem_file(tmp_path, "w/x")
    cfg = run_file(tmp_path, problem, [0, 0, 0], [0, 1, 0])
    expect(EXIT_BAD_INPUT, "solve", cfg, "-o", tmp_path / "out", fragments=("x = 0",))


# -- files: size, kind, YAML structure ---------------------------------------------------------


def test_device_as_problem_is_refused(tmp_path):
    """``problem: /dev/zero`` read until memory ran out (through the run-kind peek)."""
    cfg = run_file(tmp_path, "/dev/zero", [0, 0, 0], [1, 0, 0])
    expect(EXIT_BAD_INPUT, "solve", cfg, "-o", tmp_path / "o", fragments=("not a regular file",))
    expect(EXIT_BAD_INPUT, "check", "/dev/zero", fragments=("not a regular file",))


def test_oversized_yaml_is_refused(tmp_path):
    from stratopt.inputs import MAX_YAML_BYTES

    path = problem_file(tmp_path, "w")
    path.write_text(path.read_text() + "#" * MAX_YAML_BYTES + "\n")
    expect(EXIT_BAD_INPUT, "check", path, fragments=("larger than the limit",))


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("a: &a [*a]\n", "recursive alias"),
        ("name: deep\nstates: " + "[" * 1500 + "]" * 1500 + "\n", "nested more than 64"),
        ("name: deep\nstates: " + "[" * 70 + "]" * 70 + "\n", "nested more than 64"),
        ("name: big\nstates: [x]\ninputs: [v]\nparameters: {a: " + "9" * 5000 + "}\n", "a:"),
    ],
)
def test_hostile_yaml_structure(tmp_path, text, fragment):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    err = expect(EXIT_BAD_INPUT, "check", path, fragments=(fragment,))
    assert "p.yaml:" in err  # file and line


def test_huge_integer_through_the_run_kind_peek(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text("name: x\nproblem: " + "9" * 100_000 + "\n")
    expect(EXIT_BAD_INPUT, "solve", path, "-o", tmp_path / "o", fragments=("run.yaml:2",))


# -- plan files ----------------------------------------------------------------------------------


def plan_file(tmp_path: Path, edit) -> Path:
    data = json.loads((ROOT / "results" / "unicycle" / "plan.json").read_text())
    data["problem"] = str(PROBLEMS / "unicycle.yaml")
    edit(data)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))  # json writes NaN and Infinity as such
    return path


def _set(path: list, value):
    def edit(data):
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (_set(["segments", 0, "duration"], math.inf), "Infinity"),
        (_set(["segments", 0, "duration"], math.nan), "NaN"),
        (_set(["segments", 0, "duration"], 1e12), "segments[0].duration"),
        (_set(["x0", 0], math.nan), "NaN"),
        (_set(["segments", 1, "u"], [1.0]), "segments[1].u"),
        (_set(["waypoints", 0, "segment_end"], 10**6), "segment_end"),
        (_set(["reached"], []), "reached"),
        (_set(["segments", 2, "stratum"], "S9"), "unknown stratum 'S9'"),
        (_set(["segments", 2, "duration"], True), "segments[2].duration"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "retime", "animate"])
def test_malformed_plan(tmp_path, edit, fragment, command):
    """An infinite duration hung simulate; NaN durations passed retime and animate."""
    plan = plan_file(tmp_path, edit)
    extra = {"retime": ["-o", tmp_path / "r"], "animate": ["-o", tmp_path / "a.gif"]}
    expect(EXIT_BAD_INPUT, command, plan, *extra.get(command, []), fragments=(fragment,))


# -- numeric options -----------------------------------------------------------------------------


@pytest.mark.parametrize("value", [".inf", ".nan", "-.inf", "1e400"])
def test_non_finite_config_numbers(tmp_path, value):
    """``planner.tolerance: .inf`` was accepted and "converged" with 0 segments."""
    cfg = run_file(tmp_path, PROBLEMS / "unicycle.yaml", [0, 0, 0], [0, 1, 0])
    cfg.write_text(cfg.read_text() + f"planner: {{tolerance: {value}}}\n")
    expect(EXIT_BAD_INPUT, "solve", cfg, "-o", tmp_path / "o", fragments=("planner.tolerance",))


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "PLAN", "--tolerance", "nan"],
        ["simulate", "PLAN", "--tolerance", "inf"],
        ["simulate", "PLAN", "--tolerance", "-1"],
        ["retime", "PLAN", "--mode", "duration", "--duration", "inf"],
        ["retime", "PLAN", "--mode", "duration", "--duration", "nan"],
        ["solve", str(CONFIGS / "unicycle.yaml"), "--max-time", "nan"],
        ["solve", str(CONFIGS / "unicycle.yaml"), "--max-time", "0"],
    ],
)
def test_non_finite_cli_numbers(args):
    plan = ROOT / "results" / "unicycle" / "plan.json"
    args = [str(plan) if a == "PLAN" else a for a in args]
    got, _, err, _ = invoke(*args)
    assert got == EXIT_BAD_INPUT, err
    assert "Invalid value" in err


def test_check_validates_limits(tmp_path):
    path = problem_file(tmp_path, "w")
    text = path.read_text() + "limits:\n  velocity: {v: 1, zz: 2}\n"
    path.write_text(text)
    expect(EXIT_BAD_INPUT, "check", path, fragments=("limits.velocity.zz",))
    path.write_text(text.replace("{v: 1, zz: 2}", "{v: -1}"))
    expect(EXIT_BAD_INPUT, "check", path, fragments=("positive and finite",))
    path.write_text(text.replace("velocity", "speed"))
    expect(EXIT_BAD_INPUT, "check", path, fragments=("unknown section",))


# -- outputs and addresses -----------------------------------------------------------------------


def test_unwritable_output_is_found_before_the_solve(tmp_path):
    started = time.perf_counter()
    expect(
        EXIT_BAD_INPUT,
        "solve",
        CONFIGS / "hexapod_constant.yaml",
        "-o",
        "/sys/stratopt-out",
        fragments=("cannot be created",),
    )
    assert time.perf_counter() - started < 3.0  # the 5 s hexapod solve did not run


def test_full_disk_is_found_before_the_solve(tmp_path, monkeypatch):
    from stratopt import inputs

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(inputs.shutil, "disk_usage", lambda p: usage._replace(free=1000))
    expect(
        EXIT_BAD_INPUT,
        "solve",
        CONFIGS / "unicycle.yaml",
        "-o",
        tmp_path / "o",
        fragments=("bytes free",),
    )


@pytest.mark.parametrize(
    "name", ["a" * 300, "/".join(["abcdefgh"] * 600)], ids=["component", "total"]
)
def test_over_long_output_path(tmp_path, name):
    expect(EXIT_BAD_INPUT, "solve", CONFIGS / "unicycle.yaml", "-o", tmp_path / name)


def test_output_that_is_a_file(tmp_path):
    target = tmp_path / "file"
    target.write_text("mine\n")
    expect(EXIT_BAD_INPUT, "solve", CONFIGS / "unicycle.yaml", "-o", target)
    assert target.read_text() == "mine\n"


# -- sweeps --------------------------------------------------------------------------------------


def sweep_file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(f"name: big\nbase: {CONFIGS / 'unicycle.yaml'}\n{body}")
    return path


def test_sweep_of_1e8_goals_is_refused(tmp_path):
    path = sweep_file(tmp_path, "goals: {count: 100000000, seed: 1, radius: 0.5, states: [x, y]}\n")
    expect(EXIT_BAD_INPUT, "sweep", path, "-o", tmp_path / "o", fragments=("goals.count",))


def test_sweep_grid_size_is_capped(tmp_path):
    values = ", ".join(f"{0.001 * i:.3f}" for i in range(1, 102))
    body = f"parameters:\n  waypoints[0].x: [{values}]\n  waypoints[0].th: [{values}]\n"
    expect(
        EXIT_BAD_INPUT,
        "sweep",
        sweep_file(tmp_path, body),
        "-o",
        tmp_path / "o",
        fragments=("101 x 101 = 10201 cases",),
    )


def test_bad_scheduler_address(tmp_path):
    pytest.importorskip("distributed")
    path = sweep_file(tmp_path, "parameters:\n  planner.order: [2]\n")
    expect(
        EXIT_BAD_INPUT,
        "sweep",
        path,
        "-o",
        tmp_path / "o",
        "--scheduler",
        "garbage",
        fragments=("cannot connect to the Dask scheduler",),
    )


# -- time limit and signals ------------------------------------------------------------------------


def test_max_time_stops_a_solve(tmp_path):
    """The refined hexapod (about 3 s even in a warm process with a warm cache; the plain one can
    now finish within the 0.5 s bound in a warm test process)."""
    out = tmp_path / "out"
    err = expect(
        EXIT_TIME_LIMIT,
        "solve",
        CONFIGS / "hexapod_constant_refined.yaml",
        "-o",
        out,
        "--max-time",
        "0.5",
        fragments=("--max-time",),
    )
    assert "0.5 s" in err
    assert not out.exists()


def test_stop_during_an_import_is_held_back(tmp_path, monkeypatch):
    """A SIGTERM that arrives while a module is being imported does not break the import: the
    module finishes initialising, then the command stops with exit code 143 (CI once saw
    "ImportError: initialization failed" and an abort when the stop hit NumPy's import)."""
    from stratopt.cli import _stop_signals
    from stratopt.errors import Interrupted

    module = tmp_path / "stratopt_slow_import_probe.py"
    module.write_text(
        "import os, signal, time\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "time.sleep(0.2)  # the handler runs here, inside the import\n"
        "COMPLETE = True\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop(module.stem, None)
    from stratopt.stopping import check_stop

    with pytest.raises(Interrupted) as stop, _stop_signals(None):
        import stratopt_slow_import_probe

        assert stratopt_slow_import_probe.COMPLETE
        for _ in range(100):  # the held-back stop is taken at the next check point
            time.sleep(0.05)
            check_stop()
    assert stop.value.exit_code == EXIT_TERMINATED
    assert sys.modules[module.stem].COMPLETE
    sys.modules.pop(module.stem, None)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [1.0, 3.0], ids=lambda d: f"after_{d}s")
def test_sigterm_stops_like_sigint(tmp_path, delay):
    """SIGTERM: exit 143, one line, no traceback, nothing half-written (a subprocess).

    The stop lands in the imports or in planning (nothing written) or, on a fast machine, after
    the plan-first commit while the figures are drawn: then the directory is complete at the
    plan level (its marker lists exactly the files present) and the message names it."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "stratopt", "solve", str(CONFIGS / "hexapod_constant.yaml")]
        + ["-o", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    if proc.returncode == 0:
        pytest.skip("the solve finished before the signal")
    assert proc.returncode == EXIT_TERMINATED, err
    assert "Traceback" not in err
    assert "terminated (SIGTERM)" in err
    if out.exists():
        marker = json.loads((out / ".stratopt-results").read_text())
        assert sorted(marker["files"]) == sorted(p.name for p in out.iterdir() if p.name[0] != ".")
        assert "plan.json" in marker["files"]
        assert str(out) in err and "complete and kept" in err
    else:
        assert "wrote nothing" in err


def test_stop_swallowed_by_casadi_during_ipopt_still_ends_the_command(monkeypatch):
    """CasADi turns the exception of a signal handler raised during an IPOPT solve into the
    status NonIpopt_Exception_Thrown and returns normally (measured: the command went on and
    needed a second SIGTERM). The refinement raises the recorded stop right after the solver
    returns. The solver here stands in for CasADi: it receives the signal and swallows the
    stop, then solves."""
    import os

    from stratopt.api import Planner, load_run
    from stratopt.cli import _stop_signals
    from stratopt.errors import Interrupted
    from stratopt.refine import nlp

    instance = nlp.ShootingNLP._ipopt_instance

    def a_swallowing_solver(self, zero_multipliers):
        solve = instance(self, zero_multipliers)

        def swallowing(**kw):
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(1.0)  # the handler records the stop (it raises only in stratopt)
            except Interrupted:
                pass  # what CasADi did with a stop raised into it
            return solve(**kw)

        swallowing.stats = solve.stats
        return swallowing

    monkeypatch.setattr(nlp.ShootingNLP, "_ipopt_instance", a_swallowing_solver)
    planner = Planner(load_run(CONFIGS / "unicycle.yaml"), refine={"enabled": True})
    with pytest.raises(Interrupted) as stop, _stop_signals(None):
        planner.plan()
        time.sleep(0.5)  # no second chance: the stop must have ended plan() already
        pytest.fail("the stop was swallowed")
    assert stop.value.exit_code == EXIT_TERMINATED


@pytest.mark.parametrize("where", ["solve", "build"])
def test_stop_that_casadi_turns_into_its_own_error_still_ends_the_command(monkeypatch, where):
    """CasADi may also turn the stop into a RuntimeError of its own, during an IPOPT solve (the
    refinement would report a failed solve and go on) or while an NLP is built. The recorded stop
    is raised again in both places. The stand-in receives the signal, swallows the stop and
    raises a RuntimeError, as CasADi does."""
    import os

    from stratopt.api import Planner, load_run
    from stratopt.cli import _stop_signals
    from stratopt.errors import Interrupted
    from stratopt.refine import nlp

    def casadi_error() -> None:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler records the stop (it raises only in stratopt)
        except Interrupted:
            pass  # CasADi caught a stop raised into it ...
        raise RuntimeError("Error in Function::call: KeyboardInterrupt")  # ... and throws

    if where == "solve":

        def failing_instance(self, zero_multipliers):
            def fail(**kw):
                casadi_error()

            return fail

        monkeypatch.setattr(nlp.ShootingNLP, "_ipopt_instance", failing_instance)
    else:
        built = nlp.ShootingNLP.__init__

        def failing_build(self, *args, **kwargs):
            built(self, *args, **kwargs)
            casadi_error()

        monkeypatch.setattr(nlp.ShootingNLP, "__init__", failing_build)
    planner = Planner(load_run(CONFIGS / "unicycle.yaml"), refine={"enabled": True})
    with pytest.raises(Interrupted) as stop, _stop_signals(None):
        planner.plan()
        time.sleep(0.5)
        pytest.fail("the stop was swallowed")
    assert stop.value.exit_code == EXIT_TERMINATED


def test_a_sigterm_while_the_program_exits_ends_it_with_143_and_one_line():
    """After the command: the exit handlers run with a SIGTERM handler of the program's own (the
    interpreter's teardown, which met SIGTERM with its default action, is skipped)."""
    code = (
        "import atexit, os, signal, sys\n"
        "from stratopt.cli import run\n"
        "atexit.register(lambda: os.kill(os.getpid(), signal.SIGTERM))\n"
        "sys.argv = ['stratopt', '--version']\n"
        "run()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == EXIT_TERMINATED, proc.stderr
    assert proc.stdout.strip() == f"stratopt {stratopt.__version__}"
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "stopped (SIGTERM) while exiting: the command had finished, its outputs are complete"
    ]


def test_the_program_exits_with_the_commands_code():
    for args, expected in ((["--version"], 0), (["solve", "no-such-config.yaml", "-q"], 2)):
        proc = subprocess.run(
            [sys.executable, "-m", "stratopt", *args], cwd=ROOT, capture_output=True, timeout=120
        )
        assert proc.returncode == expected, proc.stderr


def test_a_stop_is_raised_only_in_stratopt_code_and_at_check_points():
    """The cooperative contract of :mod:`stratopt.stopping`: a requested stop is raised by the
    first check point, once; a signal that interrupts foreign code (here this test's own frame
    and a SciPy call) only records it; stratopt's frames count as its own."""
    import inspect

    from stratopt import stopping
    from stratopt.errors import Interrupted

    stopping.reset()
    try:
        assert not stopping.in_own_code(inspect.currentframe())
        assert stopping.in_own_code(_own_frame())
        stopping.request_stop(Interrupted("terminated (SIGTERM)", EXIT_TERMINATED))
        stopping.request_stop(Interrupted("second", EXIT_TIME_LIMIT))  # the first one wins
        assert stopping.stop_requested()
        with pytest.raises(Interrupted) as stop:
            stopping.check_stop()
        assert stop.value.exit_code == EXIT_TERMINATED
        stopping.check_stop()  # delivered once: cleanup passes check points freely
        assert not stopping.stop_requested()
        stopping.reset()
        stopping.set_deadline(0.0)
        assert stopping.remaining_time() == 0.0
        with pytest.raises(Interrupted) as late:
            stopping.check_stop()
        assert late.value.exit_code == EXIT_TIME_LIMIT and "--max-time" in str(late.value)
    finally:
        stopping.reset()
    assert stopping.remaining_time() is None


def _own_frame():
    """A stand-in for a frame running stratopt's code (``in_own_code`` reads its file name)."""
    import types

    from stratopt import stopping

    return types.SimpleNamespace(f_code=stopping.check_stop.__code__)


def test_every_ipopt_solve_under_a_deadline_gets_the_time_left(monkeypatch):
    """With a deadline, the refinement's IPOPT instances are created with ``max_wall_time`` no
    larger than the time left (IPOPT ends its solve at the deadline itself); without one, none
    has it."""
    from stratopt import stopping
    from stratopt.api import Planner, load_run
    from stratopt.refine import nlp

    created: list[dict] = []
    nlpsol = nlp.ca.nlpsol

    def recording(name, plugin, problem, options):
        created.append(dict(options))
        return nlpsol(name, plugin, problem, options)

    monkeypatch.setattr(nlp.ca, "nlpsol", recording)
    nlp.clear_cache()
    planner = Planner(load_run(CONFIGS / "unicycle.yaml"), refine={"enabled": True})
    limit = 600.0
    stopping.reset()
    stopping.set_deadline(limit)
    try:
        planner.plan()
    finally:
        stopping.reset()
    timed = [o["ipopt.max_wall_time"] for o in created if "ipopt.max_wall_time" in o]
    assert timed, created
    assert all(0 < t <= limit for t in timed)
    created.clear()
    planner.plan()
    assert all("ipopt.max_wall_time" not in o for o in created)


@pytest.mark.parametrize("config", ["hexapod_constant_refined.yaml", "stair_climb.yaml"])
def test_max_time_stops_refinement_and_relocation(tmp_path, config):
    """The loops of planning, refinement and relocation have check points: a refined solve and a
    finger relocation stopped at 0.3 s end with exit 7 and one line, nothing written."""
    out = tmp_path / "out"
    err = expect(
        EXIT_TIME_LIMIT,
        "solve",
        CONFIGS / config,
        "-o",
        out,
        "--max-time",
        "0.3",
        fragments=("--max-time",),
    )
    assert "Traceback" not in err
    assert not out.exists()
