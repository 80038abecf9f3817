"""Benchmark of the free Lie algebra layer: build times, integrate, synthesize_word.

Run: ``python benchmarks/bench_lie.py`` from the repository root.
"""

from __future__ import annotations

import platform
import sys
import time

import casadi
import numpy as np
import sympy

from stratopt.lie import FormalODE, HallBasis, TensorAlgebra, synthesize_word

SIZES = [(2, k) for k in range(2, 7)] + [(3, k) for k in range(2, 5)] + [(4, 2), (4, 3), (6, 2)]
#: synthesize_word is only timed where the word stays short enough to be useful.
SYNTH_MAX_SIZE = 40
REPEATS = 20
#: synthesize_word is timed as the best of this many calls (after one warm-up call).
SYNTH_REPEATS = 50
T_FINAL = 1.0


def _best(fn, repeats: int = REPEATS) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    print(f"machine: {platform.platform()} ({platform.machine()}, {platform.processor() or '?'})")
    print(
        f"python {sys.version.split()[0]}, numpy {np.__version__}, sympy {sympy.__version__}, "
        f"casadi {casadi.__version__}"
    )
    header = (
        f"{'m':>2} {'k':>2} {'s':>4} {'terms':>6} {'build ms':>9} {'sym ms':>8} {'casadi ms':>9} "
        f"{'integ us':>9} {'nodes':>5} {'synth ms':>9} {'segments':>8}"
    )
    print(header)
    print("-" * len(header))
    rng = np.random.default_rng(0)
    for m, k in SIZES:
        t0 = time.perf_counter()
        basis = HallBasis(m, k)
        ode = FormalODE(basis)
        t1 = time.perf_counter()
        ode.rhs_symbolic()
        t2 = time.perf_counter()
        _ = ode.casadi_function
        t3 = time.perf_counter()
        s = len(basis)
        a = rng.normal(size=(s, 2))

        def v_of_t(t, a=a):
            return a[:, [0]] + a[:, [1]] * np.sin(t)

        sol = ode.integrate(v_of_t, T_FINAL)
        t_int = _best(lambda ode=ode, v_of_t=v_of_t: ode.integrate(v_of_t, T_FINAL))
        if s <= SYNTH_MAX_SIZE:
            algebra = TensorAlgebra(m, k)
            h = rng.normal(size=s)
            word = synthesize_word(basis, h, algebra=algebra)
            t_syn = _best(
                lambda basis=basis, h=h, algebra=algebra: synthesize_word(
                    basis, h, algebra=algebra
                ),
                repeats=SYNTH_REPEATS,
            )
            syn = f"{t_syn * 1e3:9.2f} {len(word):8d}"
        else:
            syn = f"{'-':>9} {'-':>8}"
        print(
            f"{m:2d} {k:2d} {s:4d} {ode.term_count():6d} {(t1 - t0) * 1e3:9.1f} "
            f"{(t2 - t1) * 1e3:8.1f} {(t3 - t2) * 1e3:9.1f} {t_int * 1e6:9.1f} {sol.nodes:5d} {syn}"
        )


if __name__ == "__main__":
    main()
