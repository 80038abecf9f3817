"""The on-disk cache of symbolic artefacts (stratopt.cache): hits skip the symbolic build, keys
follow the model, options and versions, corrupted entries are rebuilt with a warning, concurrent
writers are safe, and a warm solve writes the same plan.json byte for byte as a cold one; a warm
``stratopt check`` builds nothing and prints the same bytes as a cold one.

Builds are counted with :data:`stratopt.cache.BUILD_COUNTS` (never with timings). Every test runs
with its own cache directory (``STRATOPT_CACHE_DIR``); conftest keeps the suite off the user's.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from stratopt import cache
from stratopt.cache import CacheWarning
from stratopt.config import load_run
from stratopt.io import dumps_json
from stratopt.pipeline import build_system, solve_run

from .conftest import CONFIGS, ROOT
from .conftest import run_cli_subprocess as run_cli

HEXAPOD = CONFIGS / "hexapod_constant.yaml"
UNICYCLE = CONFIGS / "unicycle.yaml"
HEXAPOD_PROBLEM = ROOT / "problems" / "hexapod.yaml"
NOT_CONTROLLABLE = Path(__file__).parent / "data" / "models" / "hexapod_no_air.yaml"
"""A hexapod without the air stratum: ``stratopt check`` exits 3 (Theorem 1 fails)."""
CONCURRENT_WRITERS = 2
WRITES_PER_WORKER = 25
PAYLOAD_FLOATS = 20_000


@pytest.fixture
def cache_dir(tmp_path, monkeypatch) -> Path:
    """A fresh, empty cache directory for this test, with the counters reset."""
    directory = tmp_path / "cache"
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(directory))
    monkeypatch.delenv(cache.NO_CACHE_ENV, raising=False)
    cache.BUILD_COUNTS.clear()
    cache.HIT_COUNTS.clear()
    return directory


def _solve(config: Path, out: Path, **planner) -> str:
    """plan.json text of a solve from a freshly loaded run (new system objects, empty memos)."""
    run = load_run(config)
    if planner:
        run = dataclasses.replace(run, planner=run.planner.model_copy(update=planner))
    return dumps_json(solve_run(run, out).plan.to_dict())


def _model_entries(directory: Path) -> list[Path]:
    return sorted((directory / cache.MODEL_KIND).glob(f"*{cache.ENTRY_SUFFIX}"))


@pytest.mark.parametrize("config", [HEXAPOD, UNICYCLE], ids=["hexapod", "unicycle"])
def test_hit_skips_symbolic_build_and_gives_the_same_plan(cache_dir, tmp_path, config):
    cold = _solve(config, tmp_path / "cold")
    built = dict(cache.BUILD_COUNTS)
    assert built.get("bracket_field", 0) > 0 and built.get("formal_ode", 0) == 1
    assert built.get("casadi_function", 0) > 0 and built.get("flow", 0) > 0
    assert len(_model_entries(cache_dir)) == 1
    cache.BUILD_COUNTS.clear()
    warm = _solve(config, tmp_path / "warm")
    assert dict(cache.BUILD_COUNTS) == {}, "a warm solve built symbolic artefacts"
    assert cache.HIT_COUNTS[cache.MODEL_KIND] == 1
    assert warm == cold


def test_disabled_cache_builds_and_writes_nothing(cache_dir, tmp_path, monkeypatch):
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    first = _solve(UNICYCLE, tmp_path / "a")
    n = sum(cache.BUILD_COUNTS.values())
    second = _solve(UNICYCLE, tmp_path / "b")
    assert sum(cache.BUILD_COUNTS.values()) == 2 * n > 0
    assert not cache_dir.exists()
    assert first == second
    with cache.disabled():
        assert not cache.cache_enabled()


def test_new_order_extends_the_entry(cache_dir, tmp_path):
    _solve(UNICYCLE, tmp_path / "k3")
    cache.BUILD_COUNTS.clear()
    _solve(UNICYCLE, tmp_path / "k4", order=4)
    assert cache.BUILD_COUNTS["bracket_field"] > 0, "order 4 needs brackets of degree 4"
    assert cache.BUILD_COUNTS["formal_ode"] == 1
    cache.BUILD_COUNTS.clear()
    _solve(UNICYCLE, tmp_path / "k4b", order=4)
    _solve(UNICYCLE, tmp_path / "k3b")
    assert dict(cache.BUILD_COUNTS) == {}
    assert len(_model_entries(cache_dir)) == 1


def _system(config: Path, parameter: float | None = None):
    spec = load_run(config).problem
    if parameter is not None:
        spec = dataclasses.replace(spec, parameters={**spec.parameters, "l": parameter})
    return build_system(spec)[0]


def test_key_follows_model_options_and_versions(cache_dir, monkeypatch):
    base = _system(HEXAPOD)
    assert base.fingerprint() == _system(HEXAPOD).fingerprint()
    assert base.fingerprint() != _system(HEXAPOD, parameter=0.6).fingerprint()
    assert base.fingerprint() != _system(UNICYCLE).fingerprint()
    changed = _system(HEXAPOD)
    first = next(iter(changed.strata.values()))
    first.dynamics = first.dynamics * 2
    assert base.fingerprint() != changed.fingerprint()
    key = cache.cache_key(cache.MODEL_KIND, base.fingerprint())
    assert key != cache.cache_key("other_kind", base.fingerprint())
    for name in ("sympy", "casadi", "numpy", "python", "stratopt", "stratopt-code"):
        assert name in cache.versions()
        bumped = {**cache.versions(), name: "0.0.0-test"}
        monkeypatch.setattr(cache, "versions", lambda bumped=bumped: bumped)
        assert cache.cache_key(cache.MODEL_KIND, base.fingerprint()) != key
        monkeypatch.undo()
        monkeypatch.setenv(cache.CACHE_DIR_ENV, str(cache_dir))


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty", "other_key"])
def test_corrupted_entry_is_rebuilt_with_a_warning(cache_dir, tmp_path, damage):
    cold = _solve(UNICYCLE, tmp_path / "cold")
    (entry,) = _model_entries(cache_dir)
    data = entry.read_bytes()
    if damage == "truncate":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "flip":
        entry.write_bytes(data[:-10] + bytes(b ^ 0xFF for b in data[-10:]))
    elif damage == "garbage":
        entry.write_bytes(b"not a cache entry at all")
    elif damage == "empty":
        entry.write_bytes(b"")
    else:
        head, _, body = data.partition(b"\n")
        entry.write_bytes(head.replace(head.split(b" ")[2], b"0" * 64) + b"\n" + body)
    cache.BUILD_COUNTS.clear()
    with pytest.warns(CacheWarning, match="ignored"):
        warm = _solve(UNICYCLE, tmp_path / "warm")
    assert cache.BUILD_COUNTS["bracket_field"] > 0, "the damaged entry must be rebuilt"
    assert warm == cold
    cache.BUILD_COUNTS.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        again = _solve(UNICYCLE, tmp_path / "again")
    assert dict(cache.BUILD_COUNTS) == {}, "the rebuilt entry was not stored"
    assert again == cold


def test_unpicklable_state_is_not_cached(cache_dir):
    with pytest.warns(CacheWarning, match="cannot cache"):
        assert cache.store_entry("test", "k" * 64, lambda: None) is None
    assert cache.load_entry("test", "k" * 64) == (False, None)


def _writer(directory: str, seed: int) -> int:
    """Write and read one key many times; returns the number of bad reads seen."""
    os.environ[cache.CACHE_DIR_ENV] = directory
    value = {"payload": np.arange(PAYLOAD_FLOATS, dtype=float)}
    bad = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        for i in range(WRITES_PER_WORKER):
            cache.store_entry("concurrent", "c" * 64, value)
            try:
                found, got = cache.load_entry("concurrent", "c" * 64)
            except CacheWarning:
                bad += 1
                continue
            if not found or not np.array_equal(got["payload"], value["payload"]):
                bad += 1
            if (i + seed) % 5 == 0:
                cache.cached("concurrent_cached", "p", lambda: value)
    return bad


def test_concurrent_writers_never_expose_a_partial_entry(cache_dir):
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(CONCURRENT_WRITERS) as pool:
        bad = pool.starmap(_writer, [(str(cache_dir), s) for s in range(CONCURRENT_WRITERS)])
    assert bad == [0] * CONCURRENT_WRITERS
    assert not list(cache_dir.rglob("*.tmp")), "temporary files left behind"
    found, got = cache.load_entry("concurrent", "c" * 64)
    assert found and got["payload"].shape == (PAYLOAD_FLOATS,)


def test_info_and_clear(cache_dir, tmp_path):
    assert cache.cache_info().entries == {}
    _solve(UNICYCLE, tmp_path / "a")
    info = cache.cache_info()
    assert info.directory == cache_dir and info.entries == {cache.MODEL_KIND: 1}
    assert any("model: 1 entries" in line for line in info.lines())
    assert cache.clear_cache() == 1
    assert cache.cache_info().entries == {}


def test_pickled_flow_integrates_bit_for_bit(cache_dir):
    import pickle

    system = _system(HEXAPOD)
    flow = system.stratum_flow("S1")
    copy = pickle.loads(pickle.dumps(flow))
    x0 = np.linspace(0.1, 0.7, system.n)
    u = np.array([0.3, -0.2, 0.0, 0.4])
    assert np.array_equal(flow(x0, u, 1.3), copy(x0, u, 1.3))


def _cli_solve(config: Path, out: Path, env: dict[str, str]) -> bytes:
    subprocess.run(
        [sys.executable, "-m", "stratopt", "solve", str(config), "-o", str(out), "-q"],
        cwd=ROOT,
        env=env,
        check=True,
        capture_output=True,
    )
    return (out / "plan.json").read_bytes()


def test_cli_cold_and_warm_plan_json_byte_identical(cache_dir, tmp_path):
    """Fresh processes: an empty cache, then the populated one; the same plan.json bytes."""
    env = {**os.environ, cache.CACHE_DIR_ENV: str(cache_dir)}
    cold = _cli_solve(HEXAPOD, tmp_path / "cold", env)
    assert len(_model_entries(cache_dir)) == 1
    mtime = _model_entries(cache_dir)[0].stat().st_mtime_ns
    warm = _cli_solve(HEXAPOD, tmp_path / "warm", env)
    assert warm == cold
    assert _model_entries(cache_dir)[0].stat().st_mtime_ns == mtime, "warm run rewrote the entry"


def test_cli_no_cache_flag_and_cache_command(cache_dir, tmp_path):
    import json

    env = {**os.environ, cache.CACHE_DIR_ENV: str(cache_dir)}
    proc = run_cli("solve", str(UNICYCLE), "-o", str(tmp_path / "a"), "-q", "--no-cache", env=env)
    assert proc.returncode == 0, proc.stderr
    assert not _model_entries(cache_dir), "--no-cache wrote an entry"
    proc = run_cli("solve", str(UNICYCLE), "-o", str(tmp_path / "b"), "-q", env=env)
    assert proc.returncode == 0, proc.stderr
    info = json.loads(run_cli("cache", "info", "--json", env=env).stdout)
    assert info["summary"]["directory"] == str(cache_dir)
    assert info["summary"]["entries"][cache.MODEL_KIND] == 1
    cleared = json.loads(run_cli("cache", "clear", "--json", env=env).stdout)
    assert cleared["summary"]["removed"] >= 1 and not _model_entries(cache_dir)
    bad = run_cli("cache", "bogus", env=env)
    assert bad.returncode != 0 and "expected info or clear" in bad.stderr


def _check(problem: Path, *options: str) -> tuple[int, str]:
    """Exit code and stdout of ``stratopt check PROBLEM OPTIONS`` run in this process (the problem
    is loaded afresh: new system objects with empty memos, so only the disk cache can help)."""
    from typer.testing import CliRunner

    from stratopt.cli import app

    result = CliRunner().invoke(app, ["check", str(problem), *options])
    return result.exit_code, result.stdout


@pytest.mark.parametrize(
    ("problem", "code"),
    [(HEXAPOD_PROBLEM, 0), (NOT_CONTROLLABLE, 3)],
    ids=["hexapod", "not_controllable"],
)
def test_warm_check_builds_nothing_and_prints_the_same(cache_dir, problem, code):
    cold = _check(problem)
    assert cold[0] == code, cold[1]
    built = dict(cache.BUILD_COUNTS)
    for kind in ("bracket_field", "casadi_function", "descriptions", "closure_system"):
        assert built.get(kind, 0) > 0, f"a cold check built no {kind}"
    assert len(_model_entries(cache_dir)) == 1, "the check's artefacts were not stored"
    cache.BUILD_COUNTS.clear()
    warm = _check(problem)
    assert dict(cache.BUILD_COUNTS) == {}, "a warm check built symbolic artefacts"
    assert cache.HIT_COUNTS[cache.MODEL_KIND] == 1
    assert warm == cold


def test_check_new_order_extends_the_entry_and_reuses_the_model(cache_dir):
    _check(HEXAPOD_PROBLEM, "-k", "2")
    cache.BUILD_COUNTS.clear()
    _check(HEXAPOD_PROBLEM, "-k", "3")
    assert cache.BUILD_COUNTS["bracket_field"] > 0, "order 3 needs brackets of degree 3"
    for kind in ("validate", "bottom_generators", "moving_off", "assumption1"):
        assert kind not in cache.BUILD_COUNTS, f"{kind} does not depend on the order"
    cache.BUILD_COUNTS.clear()
    _check(HEXAPOD_PROBLEM, "-k", "3")
    _check(HEXAPOD_PROBLEM, "-k", "2")
    assert dict(cache.BUILD_COUNTS) == {}
    assert len(_model_entries(cache_dir)) == 1


def test_check_no_cache_builds_everything_and_reads_nothing(cache_dir):
    code, bypassed = _check(HEXAPOD_PROBLEM, "--no-cache")
    assert code == 0, bypassed
    n = cache.builds_total()
    assert n > 0 and not cache_dir.exists(), "--no-cache wrote an entry"
    assert cache.NO_CACHE_ENV not in os.environ, "--no-cache outlived the command"
    assert _check(HEXAPOD_PROBLEM) == (0, bypassed)
    (entry,) = _model_entries(cache_dir)
    mtime = entry.stat().st_mtime_ns
    cache.BUILD_COUNTS.clear()
    assert _check(HEXAPOD_PROBLEM, "--no-cache") == (0, bypassed)
    assert cache.builds_total() == n, "--no-cache read the populated cache"
    assert entry.stat().st_mtime_ns == mtime, "--no-cache rewrote the entry"


def test_cli_check_cold_and_warm_byte_identical(cache_dir):
    """Fresh processes: --no-cache (writes nothing), an empty cache, then the populated one; the
    same stdout and stderr bytes, human and --json."""
    env = {**os.environ, cache.CACHE_DIR_ENV: str(cache_dir)}
    bypassed = run_cli("check", str(HEXAPOD_PROBLEM), "--json", "--no-cache", env=env)
    assert bypassed.returncode == 0, bypassed.stderr
    assert not _model_entries(cache_dir), "--no-cache wrote an entry"
    cold = run_cli("check", str(HEXAPOD_PROBLEM), env=env)
    assert cold.returncode == 0, cold.stderr
    (entry,) = _model_entries(cache_dir)
    mtime = entry.stat().st_mtime_ns
    warm = run_cli("check", str(HEXAPOD_PROBLEM), env=env)
    assert (warm.returncode, warm.stdout, warm.stderr) == (0, cold.stdout, cold.stderr)
    warm_json = run_cli("check", str(HEXAPOD_PROBLEM), "--json", env=env)
    assert warm_json.stdout == bypassed.stdout
    assert entry.stat().st_mtime_ns == mtime, "a warm check rewrote the entry"
