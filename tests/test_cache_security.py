"""The disk cache cannot run code (issue 26, item 4): each reproduction of the issue with the new
behaviour.

* A forged entry with a recomputed header (the SHA-256 of its body, what format 1 checked) does
  not run its payload: entries are authenticated with HMAC-SHA256 under a per-user key and a body
  is decoded only when its MAC matches. The solve exits 0 and rebuilds the model.
* A root that is group- or world-writable, or owned by another user, is not used: one warning,
  the cache off, the results the same.
* A new root is created 0700, its key file 0600.
* An entry that is a symbolic link to ``/dev/zero``, a FIFO or an oversize file is a miss within
  a second (the FIFO in a subprocess with a timeout, so that a regression fails instead of hanging).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import stat
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import pytest

from stratopt import cache
from stratopt.cache import CacheWarning

from .conftest import CONFIGS, ROOT
from .conftest import run_cli_subprocess as run_cli

UNICYCLE = CONFIGS / "unicycle.yaml"
MISS_SECONDS = 30.0
"""A hang guard: a read of a hostile entry (a FIFO, /dev/zero) that blocked would never return;
one that returns at all is the fix (it takes milliseconds; speed is not asserted here)."""
SUBPROCESS_TIMEOUT = 60
"""Seconds a subprocess of these tests may take before the test fails (instead of hanging)."""
OTHER_UID = 65534
"""The uid that owns the "other user's" root (``nobody``), when the tests run as root."""
KIND = "security"
KEY = "5" * 64
IS_POSIX = os.name == "posix"
posix_only = pytest.mark.skipif(not IS_POSIX, reason="POSIX permissions, FIFOs and /dev/zero")


class _Payload:
    """Unpickling it opens (creates) ``marker``: the code a forged entry would run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


@pytest.fixture
def cache_dir(tmp_path, monkeypatch) -> Path:
    """A fresh cache directory (not created yet), with the counters and warn-once memory reset."""
    directory = tmp_path / "cache"
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(directory))
    monkeypatch.delenv(cache.NO_CACHE_ENV, raising=False)
    monkeypatch.setattr(cache, "_refused_roots", {})
    monkeypatch.setattr(cache, "_warned", set())
    cache.BUILD_COUNTS.clear()
    cache.HIT_COUNTS.clear()
    return directory


def _env(directory: Path) -> dict[str, str]:
    env = {**os.environ, cache.CACHE_DIR_ENV: str(directory)}
    env.pop(cache.NO_CACHE_ENV, None)
    return env


def _model_entry(directory: Path) -> Path:
    (entry,) = sorted((directory / cache.MODEL_KIND).glob(f"*{cache.ENTRY_SUFFIX}"))
    return entry


def _cache_warnings(caught) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, CacheWarning)]


@contextlib.contextmanager
def _recorded():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


# --- forged entries --------------------------------------------------------------------------


def _forgeries(entry: Path, marker: Path) -> dict[str, bytes]:
    """Entries an attacker without the key can write at ``entry``'s path, each unpickling to
    code that creates ``marker``."""
    key = entry.name.removesuffix(cache.ENTRY_SUFFIX)
    body = pickle.dumps(_Payload(marker), protocol=cache.PICKLE_PROTOCOL)
    digest = hashlib.sha256(body).hexdigest()
    magic = cache.MAGIC.decode()
    fmt = cache.FORMAT_VERSION
    return {
        # the reproduction: the header's digest recomputed for the new body
        "recomputed_digest": f"{magic} {fmt} {key} pickle {digest}\n".encode() + body,
        # format 1's layout, which was accepted before
        "format_1_header": f"{magic} 1 {key} {digest}\n".encode() + body,
        # a MAC under a key of the attacker's own
        "attacker_key": cache._header(cache.MODEL_KIND, key, "pickle", body, b"\1" * 32) + body,
        # an authentic entry's header in front of the payload
        "spliced_header": entry.read_bytes().partition(b"\n")[0] + b"\n" + body,
    }


def test_the_forged_payload_is_live(tmp_path):
    """Control: the payload does run when unpickled, so its absence below means something."""
    marker = tmp_path / "control-ran"
    pickle.loads(pickle.dumps(_Payload(marker))).close()
    assert marker.exists()


def test_forged_entry_with_recomputed_header_does_not_run_and_solve_rebuilds(cache_dir, tmp_path):
    env = _env(cache_dir)
    first = run_cli("solve", str(UNICYCLE), "-o", str(tmp_path / "cold"), "-q", env=env)
    assert first.returncode == 0, first.stderr
    entry = _model_entry(cache_dir)
    marker = tmp_path / "payload-ran"
    forged = _forgeries(entry, marker)["recomputed_digest"]
    entry.write_bytes(forged)
    proc = run_cli("solve", str(UNICYCLE), "-o", str(tmp_path / "warm"), "-q", env=env)
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists(), "the forged entry's payload ran"
    assert "authentication failed" in proc.stderr and proc.stderr.count("ignored") == 1
    assert entry.read_bytes() != forged, "the model was not rebuilt and stored again"
    assert (tmp_path / "warm" / "plan.json").read_bytes() == (
        tmp_path / "cold" / "plan.json"
    ).read_bytes()
    found, state = cache.load_entry(cache.MODEL_KIND, entry.name.removesuffix(cache.ENTRY_SUFFIX))
    assert found and isinstance(state, dict), "the rebuilt entry does not authenticate"
    assert not marker.exists()


@pytest.mark.parametrize(
    "forgery", ["recomputed_digest", "format_1_header", "attacker_key", "spliced_header"]
)
def test_no_forgery_is_unpickled(cache_dir, tmp_path, forgery):
    key = cache.cache_key(cache.MODEL_KIND, "fingerprint")
    entry = cache.store_entry(cache.MODEL_KIND, key, {"state": ("not", "plain")})
    assert entry is not None
    marker = tmp_path / "payload-ran"
    entry.write_bytes(_forgeries(entry, marker)[forgery])
    with _recorded() as caught:
        assert cache.load_entry(cache.MODEL_KIND, key) == (False, None)
        assert cache.load_entry(cache.MODEL_KIND, key) == (False, None)
    assert not marker.exists(), f"{forgery}: the payload ran"
    assert len(_cache_warnings(caught)) == 1, "an ignored entry is warned once"
    assert cache.cached(cache.MODEL_KIND, "fingerprint", lambda: 42) == 42
    assert cache.load_entry(cache.MODEL_KIND, key) == (True, 42)


def test_an_entry_of_another_users_cache_is_refused(cache_dir, tmp_path):
    """Copied from a cache with another key (another user's), a valid entry does not load."""
    theirs = tmp_path / "theirs"
    entry = cache.store_entry(KIND, KEY, ("a", "tuple"), directory=theirs)
    assert entry is not None and cache.load_entry(KIND, KEY, directory=theirs) == (
        True,
        ("a", "tuple"),
    )
    assert cache.store_entry(KIND, "6" * 64, 1, directory=cache_dir) is not None
    (cache_dir / KIND / entry.name).write_bytes(entry.read_bytes())
    with pytest.warns(CacheWarning, match="authentication failed"):
        assert cache.load_entry(KIND, KEY) == (False, None)


def test_plain_data_is_json_and_the_rest_authenticated_pickle(cache_dir):
    sections = ["## Model", "", "States `(x, y)`", "é"]
    entry = cache.store_entry(KIND, KEY, sections)
    head, _, body = entry.read_bytes().partition(b"\n")
    assert head.split(b" ")[3] == b"json" and json.loads(body) == sections
    assert cache.load_entry(KIND, KEY) == (True, sections)
    for value in [("tuple",), {1: "int key"}, [float("nan")], {"s": {1, 2}}]:
        entry = cache.store_entry(KIND, KEY, value)
        assert entry.read_bytes().split(b" ")[3] == b"pickle"
        found, got = cache.load_entry(KIND, KEY)
        assert found and type(got) is type(value)


# --- the cache root --------------------------------------------------------------------------


def _unusable_root_gives_one_warning_and_no_cache(directory: Path) -> None:
    """Three cached builds, a store and a load: one warning, every build run, nothing written."""
    before = sorted(directory.iterdir())
    builds = []
    with _recorded() as caught:
        for _ in range(3):
            assert cache.cached(KIND, "payload", lambda: builds.append(1) or [1.5, "x"]) == [
                1.5,
                "x",
            ]
        assert cache.store_entry(KIND, KEY, 1) is None
        assert cache.load_entry(KIND, KEY) == (False, None)
    messages = _cache_warnings(caught)
    assert len(messages) == 1, messages
    assert "not used" in messages[0] and "the cache is off" in messages[0]
    assert len(builds) == 3, "the cache was used"
    assert sorted(directory.iterdir()) == before, "something was written into the root"
    info = cache.cache_info()
    assert not info.enabled and info.problem is not None
    assert "not used" in info.lines()[0]


@posix_only
@pytest.mark.parametrize("mode", [0o777, 0o770, 0o1777, 0o722])
def test_group_or_world_writable_root_is_not_used(cache_dir, mode):
    cache_dir.mkdir()
    os.chmod(cache_dir, mode)
    _unusable_root_gives_one_warning_and_no_cache(cache_dir)
    assert "group- or world-writable" in cache.root_problem()


@posix_only
def test_root_owned_by_another_user_is_not_used(cache_dir, monkeypatch):
    cache_dir.mkdir(mode=0o700)
    if os.geteuid() == 0:
        os.chown(cache_dir, OTHER_UID, OTHER_UID)
    else:  # cannot give a folder away: the ownership check sees another user instead
        monkeypatch.setattr(cache, "_current_uid", lambda: os.geteuid() + 1)
    _unusable_root_gives_one_warning_and_no_cache(cache_dir)
    assert "owned by uid" in cache.root_problem()


@posix_only
def test_solve_in_a_world_writable_root_succeeds_uncached_with_one_warning(cache_dir, tmp_path):
    cache_dir.mkdir()
    os.chmod(cache_dir, 0o777)
    proc = run_cli("solve", str(UNICYCLE), "-o", str(tmp_path / "out"), env=_env(cache_dir))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "plan.json").is_file()
    assert proc.stderr.count("not used") == 1, proc.stderr
    assert list(cache_dir.iterdir()) == []


@posix_only
@pytest.mark.parametrize("umask", [0o000, 0o022, 0o077])
def test_new_root_is_created_0700_and_its_key_0600(tmp_path, monkeypatch, umask):
    directory = tmp_path / "deep" / "er" / "cache"
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(directory))
    monkeypatch.delenv(cache.NO_CACHE_ENV, raising=False)
    saved = os.umask(umask)
    try:
        assert cache.store_entry(KIND, KEY, ["x"]) is not None
    finally:
        os.umask(saved)

    def mode(p: Path) -> int:
        return stat.S_IMODE(os.lstat(p).st_mode)

    assert mode(directory) == cache.ROOT_MODE == 0o700
    key = directory / cache.KEY_FILE
    assert stat.S_ISREG(os.lstat(key).st_mode) and mode(key) == cache.KEY_MODE == 0o600
    assert key.stat().st_size == cache.KEY_BYTES
    assert mode(directory / KIND) & 0o077 == 0
    assert mode(directory / cache.CACHE_MARKER) & 0o077 == 0
    assert cache.load_entry(KIND, KEY) == (True, ["x"])
    assert cache.clear_cache() == 1 and key.is_file(), "clear keeps the key"


@posix_only
@pytest.mark.parametrize("damage", ["mode_0644", "symlink", "short", "other_owner", "fifo"])
def test_a_key_file_that_is_not_private_is_not_used(cache_dir, tmp_path, monkeypatch, damage):
    assert cache.store_entry(KIND, KEY, 1) is not None
    key = cache_dir / cache.KEY_FILE
    if damage == "mode_0644":
        os.chmod(key, 0o644)
    elif damage == "symlink":
        elsewhere = tmp_path / "elsewhere"
        elsewhere.write_bytes(key.read_bytes())
        os.chmod(elsewhere, 0o600)
        key.unlink()
        key.symlink_to(elsewhere)
    elif damage == "short":
        key.write_bytes(b"short")
    elif damage == "fifo":
        key.unlink()
        os.mkfifo(key, 0o600)
    elif os.geteuid() == 0:
        os.chown(key, OTHER_UID, OTHER_UID)
    else:
        real = cache._check_owner_and_mode

        def other(st, what, forbidden, why):
            if "key file" in what:
                raise cache._UnusableRootError(f"{what} is owned by uid {os.geteuid() + 1}")
            real(st, what, forbidden, why)

        monkeypatch.setattr(cache, "_check_owner_and_mode", other)
    start = time.perf_counter()
    with _recorded() as caught:
        assert cache.load_entry(KIND, KEY) == (False, None)
        assert cache.store_entry(KIND, KEY, 2) is None
        assert cache.cached(KIND, "p", lambda: 3) == 3
    assert time.perf_counter() - start < MISS_SECONDS
    messages = _cache_warnings(caught)
    assert len(messages) == 1 and "key file" in messages[0], messages


def test_a_root_that_is_a_file_is_not_used(cache_dir):
    cache_dir.write_text("not a folder")
    with pytest.warns(CacheWarning, match="not a directory"):
        assert cache.cached(KIND, "p", lambda: 7) == 7
    assert cache_dir.read_text() == "not a folder"


# --- hostile entries -------------------------------------------------------------------------


def _entry_path(directory: Path) -> Path:
    assert cache.store_entry(KIND, KEY, ["valid"]) is not None
    path = directory / KIND / f"{KEY}{cache.ENTRY_SUFFIX}"
    path.unlink()
    return path


def _quick_miss(path: Path) -> str:
    """Load the entry at ``path``: a miss, within :data:`MISS_SECONDS`, one warning; then
    :func:`cache.cached` replaces it with a valid entry."""
    start = time.perf_counter()
    with _recorded() as caught:
        assert cache.load_entry(KIND, KEY) == (False, None)
    assert time.perf_counter() - start < MISS_SECONDS
    messages = _cache_warnings(caught)
    assert len(messages) == 1 and "ignored" in messages[0], messages
    return messages[0]


@posix_only
def test_entry_symlink_to_dev_zero_is_a_quick_miss(cache_dir):
    path = _entry_path(cache_dir)
    path.symlink_to("/dev/zero")
    assert "not a regular file" in _quick_miss(path)
    assert cache.store_entry(KIND, KEY, ["rebuilt"]) == path
    assert not path.is_symlink() and cache.load_entry(KIND, KEY) == (True, ["rebuilt"])


def test_oversize_entry_is_a_quick_miss(cache_dir):
    path = _entry_path(cache_dir)
    with path.open("wb") as fh:
        fh.write(cache.MAGIC)
        fh.truncate(cache.MAX_ENTRY_BYTES + 1)  # sparse: no disk used
    assert "more than" in _quick_miss(path)


def test_entry_that_is_a_directory_or_a_dangling_link_is_a_miss(cache_dir):
    path = _entry_path(cache_dir)
    path.mkdir()
    _quick_miss(path)
    path.rmdir()
    if IS_POSIX:
        path.symlink_to(cache_dir / "nowhere")
        cache._warned.clear()
        _quick_miss(path)


FIFO_SCRIPT = textwrap.dedent(
    """
    import sys, time, warnings
    from stratopt import cache
    warnings.simplefilter("ignore")
    start = time.perf_counter()
    found, value = cache.load_entry(sys.argv[1], sys.argv[2])
    print(found, value, time.perf_counter() - start)
    """
)


@posix_only
def test_entry_that_is_a_fifo_is_a_quick_miss(cache_dir):
    path = _entry_path(cache_dir)
    os.mkfifo(path, 0o600)
    proc = subprocess.run(
        [sys.executable, "-c", FIFO_SCRIPT, KIND, KEY],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=_env(cache_dir),
        timeout=SUBPROCESS_TIMEOUT,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    found, value, seconds = proc.stdout.split()
    assert (found, value) == ("False", "None") and float(seconds) < MISS_SECONDS
    assert stat.S_ISFIFO(os.lstat(path).st_mode), "a read must not replace anything"


@posix_only
@pytest.mark.parametrize("hostile", ["fifo", "dev_zero"])
def test_solve_with_a_hostile_model_entry_succeeds(cache_dir, tmp_path, hostile):
    env = _env(cache_dir)
    cold = run_cli("solve", str(UNICYCLE), "-o", str(tmp_path / "cold"), "-q", env=env)
    assert cold.returncode == 0, cold.stderr
    entry = _model_entry(cache_dir)
    entry.unlink()
    if hostile == "fifo":
        os.mkfifo(entry, 0o600)
    else:
        entry.symlink_to("/dev/zero")
    proc = subprocess.run(
        [sys.executable, "-m", "stratopt", "solve", str(UNICYCLE)]
        + ["-o", str(tmp_path / "warm"), "-q"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=SUBPROCESS_TIMEOUT,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "not a regular file" in proc.stderr
    assert stat.S_ISREG(os.lstat(entry).st_mode), "the entry was not rebuilt"


def test_a_cache_warning_is_one_line_without_a_source_path(tmp_path):
    """The CLI prints Python warnings as ``warning: ... (Category)``: no site-packages or
    stratopt source path and line (issue 26, item 9)."""
    import subprocess
    import sys

    root = tmp_path / "shared"
    root.mkdir()
    root.chmod(0o777)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "stratopt",
            "solve",
            str(CONFIGS / "unicycle.yaml"),
            "-o",
            str(tmp_path / "out"),
            "-q",
        ],
        env={**os.environ, "STRATOPT_CACHE_DIR": str(root)},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert any(line.startswith("warning: ") and "(CacheWarning)" in line for line in lines)
    assert not any(".py:" in line or "warnings.warn" in line for line in lines), lines
