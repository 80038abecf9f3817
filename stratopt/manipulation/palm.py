"""Step 1 of the relocation algorithm: palm motion with every finger in contact.

The palm variables ``p`` (foliation ``P_0``) move on the all-contact stratum ``S_I^A`` while the
tips stay fixed; the manipulation variables follow from the no-slip constraint. The palm system is
the projection of that stratum's fields onto the palm coordinates,
``p' = sum_j u_j P g_j(x)``, which must depend on the palm variables only (the foliation
assumption; checked). It is planned by Lafferriere-Sussmann in FORWARD P. Hall coordinates
(the paper's section 5, step 1): ``S = e^{h~_1 B_1} ... e^{h~_s B_s}`` solves
``S' = S (sum_i v_i B_i)``; the forward coordinates ``h~(1)`` are converted to backward coordinates
in the free nilpotent group (``group_from_forward`` then ``backward_from_group``) for the exact word
synthesis. The Lie algebra rank condition is tested first; when it fails the reachable and missing
directions are reported and no motion is planned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from stratopt.errors import ModelError, NotControllableError
from stratopt.plan import Segment
from stratopt.planning.ls import Execution, ForwardHallLS, Word
from stratopt.systems.driftless import DriftlessSystem, describe_directions, numerical_rank
from stratopt.systems.strata import StratifiedSystem

PALM_MAX_ITERATIONS = 8
"""LS iterations of one palm motion."""


@dataclass
class PalmResult:
    """Result of a palm motion (step 1).

    ``status`` is ``"converged"``, ``"not_controllable"``, ``"max_iterations"`` or ``"diverged"``.
    """

    status: str
    message: str
    final: np.ndarray
    segments: list[Segment]
    ranks: list[int] = field(default_factory=list)
    reachable: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    forward_coordinates: list[list[float]] = field(default_factory=list)
    elements: list[str] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.status == "converged"


class _StatefulExecutor:
    """Runs palm words on the full state of the all-contact stratum (the manipulation variables
    follow the palm), exposing only the palm coordinates to LS."""

    def __init__(self, planner: PalmPlanner, x_full: np.ndarray) -> None:
        self.planner = planner
        self.x = np.asarray(x_full, dtype=float).copy()

    def execute(self, p: np.ndarray, word: Word) -> Execution:
        pl = self.planner
        segments = []
        for letter, t in word:
            u = np.zeros(len(pl.system.inputs))
            u[pl.input_indices[letter]] = float(np.sign(t))
            seg = Segment(pl.stratum, abs(float(t)), tuple(float(v) for v in u), "palm")
            self.x = pl.flow(self.x, u, seg.duration)
            segments.append(seg)
        return Execution(segments, self.x[pl.palm_indices].copy())


class PalmPlanner:
    """Palm motion on an all-contact stratum by forward-Hall LS on the palm system.

    Parameters
    ----------
    system : StratifiedSystem
    stratum : str
        The stratum with every finger in contact.
    palm : sequence of sympy.Symbol
        Palm variables.
    order : int
        P. Hall order.
    """

    def __init__(self, system: StratifiedSystem, stratum: str, palm, order: int = 2) -> None:
        self.system = system
        self.stratum = stratum
        self.palm = tuple(palm)
        if not self.palm:
            raise ModelError("the palm planner needs palm variables (manipulation.palm)")
        self.palm_indices = [system.states.index(p) for p in self.palm]
        st = system.strata[stratum]
        fields, names, idx = [], [], []
        for j in st.active_inputs():
            g = st.input_fields[j]
            proj = sp.Matrix([g[i] for i in self.palm_indices])
            if all(sp.simplify(c) == 0 for c in proj):
                continue
            extra = proj.free_symbols - set(self.palm) - set(system.parameters)
            if extra:
                raise ModelError(
                    f"stratum {stratum}: palm field of {system.inputs[j]} depends on "
                    f"{sorted(map(str, extra))}: the palm variables do not form a foliation"
                )
            fields.append(proj)
            names.append(f"{stratum}:{system.inputs[j]}")
            idx.append(j)
        if not fields:
            raise NotControllableError(
                f"stratum {stratum}: no input moves the palm",
                0,
                len(self.palm),
                [f"d/d{p}" for p in self.palm],
            )
        self.input_indices = idx
        self.palm_system = DriftlessSystem(
            self.palm, fields, names, system.parameters, name=f"{system.name}_{stratum}_palm"
        )
        self.order = order
        self.flow = system.stratum_flow(stratum)

    def _larc(self, x: np.ndarray):
        """The LARC report at ``x`` and the reachable directions (order-1 fields' span)."""
        p0 = x[self.palm_indices]
        rep = self.palm_system.larc(p0, self.order)
        names = [str(p) for p in self.palm]
        fields = self.palm_system.evaluate_fields(p0, 1, list(range(self.palm_system.m)))
        u, _, _ = np.linalg.svd(fields, full_matrices=False)
        return rep, describe_directions(u[:, : numerical_rank(fields)], names)

    def controllability(self, x: np.ndarray) -> PalmResult | None:
        """The ``not_controllable`` result (reachable and missing directions) when the palm
        system fails the LARC at ``x`` up to the planner's order, else None (no motion)."""
        x = np.asarray(x, dtype=float)
        rep, reach = self._larc(x)
        return None if rep.controllable else self._not_controllable(x, rep, reach)

    def _not_controllable(self, x: np.ndarray, rep, reach: list[str]) -> PalmResult:
        return PalmResult(
            "not_controllable",
            f"palm system on {self.stratum}: brackets up to order {self.order} reach rank "
            f"{rep.ranks[-1]} of {rep.required} (LARC fails); reachable directions: "
            f"{'; '.join(reach)}; missing: {'; '.join(rep.missing)}",
            x.copy(),
            [],
            rep.ranks,
            reach,
            rep.missing,
        )

    def plan(self, x: np.ndarray, palm_goal: np.ndarray, tolerance: float = 1e-10) -> PalmResult:
        """Move the palm from ``x`` (full state) to ``palm_goal`` with every finger in contact."""
        x = np.asarray(x, dtype=float)
        rep, reach = self._larc(x)
        if not rep.controllable:
            return self._not_controllable(x, rep, reach)
        p0 = x[self.palm_indices]
        ls = ForwardHallLS(self.palm_system, self.order)
        exe = _StatefulExecutor(self, x)
        res = ls.solve(p0, np.asarray(palm_goal, dtype=float), exe, tolerance, PALM_MAX_ITERATIONS)
        # replay the kept segments on the full state (solve may cut back to the best iteration)
        xf = x.copy()
        for seg in res.segments:
            xf = self.flow(xf, np.array(seg.u), seg.duration)
        elements = sorted({ls.basis[i].name for st in res.steps for i in st.elements})
        return PalmResult(
            res.status,
            f"palm (forward P. Hall coordinates, order {self.order}): {res.message}",
            xf,
            res.segments,
            rep.ranks,
            reach,
            [],
            [list(map(float, h)) for h in ls.forward_coordinates],
            elements,
        )
