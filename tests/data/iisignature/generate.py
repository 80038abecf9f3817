"""Regenerate ``reference.json``: iisignature's Hall basis and log-signatures, stored as test data.

The stored values let ``tests/test_lie_iisignature.py`` cross-check stratopt's P. Hall basis
order and its tensor-algebra logarithm against an independent implementation on every machine,
whether or not iisignature is installed. iisignature is published only as a source archive whose
build imports NumPy, so it is an optional extra; to run this script, install it with::

    pip install numpy setuptools wheel && pip install --no-build-isolation "iisignature>=0.24"
    python tests/data/iisignature/generate.py

What is stored
--------------
``bases``
    For each ``(m, k)`` in :data:`BASIS_CASES`: ``iisignature.basis(prepare(m, k, "H"))``, the
    bracket strings of the standard Hall basis (letters ``1..m``) in iisignature's order.
``logsigs``
    For each ``(m, k, seed)`` in :data:`LOGSIG_CASES`: a piecewise-linear path of
    :data:`PATH_POINTS` points (increments drawn from ``numpy.random.default_rng(seed)``, scaled by
    :data:`INCREMENT_SCALE`, stored as given) and ``iisignature.logsig(path, prepare(m, k, "H"))``:
    the coordinates ``c`` of ``log S(path) = sum_i c_i B_i`` in that Hall basis, where ``S(path)``
    is the path's signature (the product of ``exp`` of its increments, first increment first).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

BASIS_CASES = [(2, 5), (3, 4), (4, 3), (2, 7), (5, 3), (3, 5)]
LOGSIG_CASES = [(2, 4, 0), (2, 6, 1), (3, 4, 2), (4, 3, 3), (3, 3, 4), (2, 5, 5)]
PATH_POINTS = 7
INCREMENT_SCALE = 0.6
OUTPUT = Path(__file__).with_name("reference.json")


def main() -> None:
    import iisignature

    bases = []
    for m, k in BASIS_CASES:
        names = list(iisignature.basis(iisignature.prepare(m, k, "H")))
        bases.append({"m": m, "k": k, "names": names})
    logsigs = []
    for m, k, seed in LOGSIG_CASES:
        rng = np.random.default_rng(seed)
        steps = INCREMENT_SCALE * rng.standard_normal((PATH_POINTS - 1, m))
        path = np.vstack([np.zeros((1, m)), np.cumsum(steps, axis=0)])
        coords = iisignature.logsig(path, iisignature.prepare(m, k, "H"))
        logsigs.append(
            {"m": m, "k": k, "seed": seed, "path": path.tolist(), "logsig": coords.tolist()}
        )
    data = {
        "generator": "tests/data/iisignature/generate.py",
        "iisignature_version": iisignature.version(),
        "bases": bases,
        "logsigs": logsigs,
    }
    OUTPUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUTPUT} ({len(bases)} bases, {len(logsigs)} log-signatures)")


if __name__ == "__main__":
    main()
