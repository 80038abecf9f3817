"""Chebyshev (Gauss-Lobatto) collocation on ``[0, T]``: nodes, spectral integration, coefficients.

With ``x_j = -cos(pi j / (N - 1))`` (ascending, ``x_0 = -1``, ``x_{N-1} = 1``) and
``t_j = T (x_j + 1) / 2``, a function sampled at the nodes is interpolated by
``p(x) = sum_n a_n T_n(x)``. :func:`chebyshev_rule` returns the matrices that map samples to the
coefficients ``a`` and to the values ``int_{-1}^{x_j} p``; on ``[0, T]`` multiply the latter by
``T / 2``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as cheb

__all__ = ["ChebyshevRule", "chebyshev_rule"]

#: Smallest admissible number of nodes (a line needs two).
MIN_NODES = 2


@dataclass(frozen=True)
class ChebyshevRule:
    """Precomputed Chebyshev-Lobatto rule with ``n`` nodes on ``[-1, 1]``.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Ascending nodes.
    to_coefficients : ndarray, shape (n, n)
        ``a = to_coefficients @ f`` gives the Chebyshev coefficients of the interpolant.
    integration : ndarray, shape (n, n)
        ``(integration @ f)_j = int_{-1}^{x_j} p(x) dx``.
    """

    x: np.ndarray
    to_coefficients: np.ndarray
    integration: np.ndarray

    @property
    def n(self) -> int:
        """Number of nodes."""
        return self.x.size


@lru_cache(maxsize=32)
def chebyshev_rule(n: int) -> ChebyshevRule:
    """Chebyshev-Lobatto rule with ``n >= 2`` nodes (cached)."""
    if n < MIN_NODES:
        raise ValueError(f"Chebyshev rule needs at least {MIN_NODES} nodes, got {n}")
    x = -np.cos(np.pi * np.arange(n) / (n - 1))
    vander = cheb.chebvander(x, n - 1)
    to_coef = np.linalg.inv(vander)
    # integrate each basis polynomial T_j from -1 (columns of the identity), then evaluate
    int_coef = cheb.chebint(np.eye(n), lbnd=-1.0, axis=0)  # (n + 1, n)
    integration = cheb.chebvander(x, n) @ int_coef @ to_coef
    for arr in (x, to_coef, integration):
        arr.setflags(write=False)
    return ChebyshevRule(x=x, to_coefficients=to_coef, integration=integration)
