"""Cross-checks of the P. Hall basis and the tensor logarithm against iisignature.

iisignature (an independent C++ implementation of signatures and log-signatures) is an optional
extra that needs a build step, so its values are stored in ``tests/data/iisignature/reference.json``
by ``tests/data/iisignature/generate.py``. The stored data is checked on every machine; the live
package is checked too when it is installed.

The log-signature check is a statement about two independent computations: for a piecewise-linear
path with increments ``d_1, ..., d_N`` the signature is ``S = exp(d_1) ... exp(d_N)`` in the
truncated tensor algebra, and ``log S`` is a Lie element whose coordinates in the Hall basis
``B_i`` (``E([A,B]) = E(A)E(B) - E(B)E(A)``) are iisignature's ``logsig`` in its ``'H'`` basis.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from stratopt.lie import HallBasis, TensorAlgebra

REFERENCE = json.loads(
    (Path(__file__).parent / "data" / "iisignature" / "reference.json").read_text()
)
LOGSIG_TOLERANCE = 1e-12
"""Absolute agreement of the Hall coordinates of log S (double rounding of a few products)."""


def parse_brackets(s: str):
    """Parse a bracket string such as ``'[1,[1,2]]'`` into nested tuples of 1-based letters."""
    tokens = re.findall(r"\[|\]|\d+|,", s.replace(" ", ""))
    pos = 0

    def expect(token: str) -> None:
        nonlocal pos
        if tokens[pos] != token:
            raise ValueError(f"expected {token!r} at token {pos} of {s!r}")
        pos += 1

    def parse():
        nonlocal pos
        tok = tokens[pos]
        pos += 1
        if tok == "[":
            a = parse()
            expect(",")
            b = parse()
            expect("]")
            return (a, b)
        return int(tok)

    return parse()


def ours(m: int, k: int) -> list:
    return [parse_brackets(n) if n.startswith("[") else int(n) for n in HallBasis(m, k).names()]


def log_signature(path: np.ndarray, m: int, k: int) -> np.ndarray:
    """Hall coordinates of ``log(exp(d_1) ... exp(d_N))`` computed with stratopt's tensor algebra."""
    algebra = TensorAlgebra(m, k)
    basis = HallBasis(m, k)
    signature = algebra.one()
    for d in np.diff(path, axis=0):
        increment = algebra.zero()
        for a in range(m):
            increment = algebra.add(increment, algebra.scale(algebra.letter(a), float(d[a])))
        signature = algebra.mul(signature, algebra.exp(increment))
    return algebra.project_lie(basis, algebra.log(signature))


BASES = [pytest.param(c, id=f"m{c['m']}k{c['k']}") for c in REFERENCE["bases"]]
LOGSIGS = [pytest.param(c, id=f"m{c['m']}k{c['k']}s{c['seed']}") for c in REFERENCE["logsigs"]]


@pytest.mark.parametrize("case", BASES)
def test_hall_order_equals_stored_iisignature_basis(case):
    theirs = [parse_brackets(s) for s in case["names"]]
    assert ours(case["m"], case["k"]) == theirs


@pytest.mark.parametrize("case", LOGSIGS)
def test_log_signature_equals_stored_iisignature_logsig(case):
    path = np.asarray(case["path"])
    expected = np.asarray(case["logsig"])
    got = log_signature(path, case["m"], case["k"])
    assert got.shape == expected.shape
    np.testing.assert_allclose(got, expected, rtol=0, atol=LOGSIG_TOLERANCE)


def test_stored_data_is_not_trivial():
    """The stored log-signatures have nonzero coordinates of every degree (a real cross-check)."""
    for case in REFERENCE["logsigs"]:
        basis = HallBasis(case["m"], case["k"])
        c = np.abs(np.asarray(case["logsig"]))
        for d in range(1, case["k"] + 1):
            idx = basis.indices_of_degree(d)
            assert c[idx.start : idx.stop].max() > 1e-6, (case["m"], case["k"], d)


@pytest.mark.parametrize(("m", "k"), [(2, 5), (3, 4), (4, 3), (2, 7)])
def test_hall_order_equals_live_iisignature(m, k):
    iisignature = pytest.importorskip("iisignature")
    theirs = [parse_brackets(s) for s in iisignature.basis(iisignature.prepare(m, k, "H"))]
    assert ours(m, k) == theirs


@pytest.mark.parametrize("seed", range(4))
def test_log_signature_equals_live_iisignature(seed):
    iisignature = pytest.importorskip("iisignature")
    rng = np.random.default_rng(100 + seed)
    m, k = 2 + seed % 3, 5 - seed % 3
    path = np.vstack([np.zeros((1, m)), np.cumsum(0.5 * rng.standard_normal((6, m)), axis=0)])
    expected = iisignature.logsig(path, iisignature.prepare(m, k, "H"))
    np.testing.assert_allclose(log_signature(path, m, k), expected, rtol=0, atol=LOGSIG_TOLERANCE)
