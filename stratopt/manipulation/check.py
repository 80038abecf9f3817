"""Independent re-simulation of a relocation plan and the manipulation checks.

The plan is re-simulated by :class:`stratopt.simulate.HybridSimulator` (SciPy DOP853) on the model's
*check system*, whose contact levels are domain-aware (a contact can only hold inside its surface's
domain), so its hybrid checks (contacts of each stratum hold, free contacts do not penetrate, every
switch is a contact event) also establish that contacts are made only on valid surface points.
On the samples of that simulation this module adds:

* **no slip**: while finger i stays in contact, its tip ``p_i(x)`` is constant (largest drift);
* **obstacles**: the clearance of every tip (``min_k -o^_k``, see
  :meth:`ManipulationModel.clearance`) is never below ``-tolerance``; the smallest clearance of the
  free tips during the relocation transfer (the reach over the obstacle) is reported separately from touches by design
  (landing on a surface, probing an obstacle face);
* **limits**: every limit ``g(x) >= 0`` (reach, length, no crossing) at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stratopt.manipulation.model import ManipulationModel
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation, HybridSimulator

CHECK_SAMPLES = 40
"""Samples per segment of the re-simulation."""
NO_SLIP_TOLERANCE = 1e-9
"""Largest allowed drift of a tip in contact."""
CLEARANCE_TOLERANCE = 1e-9
"""A clearance below minus this is a penetration."""
RELOCATION_LABELS = ("relocation: reach", "relocation (direct)")
"""Segment labels whose clearance is the reported relocation clearance: the transfer over the
obstacle (a lift starts on a surface, where the clearance is 0 by definition)."""


@dataclass
class PlanCheck:
    """Result of re-simulating a relocation plan.

    ``status`` is ``"ok"`` or ``"violations"``; ``violations`` lists every failed check.
    """

    status: str
    message: str
    simulation: HybridSimulation
    max_slip: float
    min_clearance: float
    min_relocation_clearance: float
    worst_limit: tuple[str, float]
    invalid_contacts: list[str] = field(default_factory=list)
    violations: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def check_plan(model: ManipulationModel, x0: np.ndarray, segments: list[Segment]) -> PlanCheck:
    """Re-simulate ``segments`` from ``x0`` and run every manipulation check (module docstring)."""
    system = model.check_system
    sim = HybridSimulator(system).run(x0, segments, samples_per_segment=CHECK_SAMPLES)
    violations = list(sim.violations)
    max_slip = 0.0
    min_clear = float("inf")
    min_reloc = float("inf")
    worst = ("", float("inf"))
    anchors: dict[str, np.ndarray] = {}
    for i, (seg, (_, ys)) in enumerate(zip(segments, sim.samples, strict=True)):
        assignment = model.assignment_of(seg.stratum)
        for f in list(anchors):
            if f not in assignment:
                del anchors[f]
        for y in ys:
            tips = model.tips(y)
            for k, f in enumerate(model.finger_names):
                c = model.point_clearance(tips[k])
                min_clear = min(min_clear, c)
                if c < -CLEARANCE_TOLERANCE:
                    violations.append(
                        f"segment {i} ({seg.stratum}): finger {f} penetrates an obstacle "
                        f"(clearance {c:.3g})"
                    )
                if f in assignment:
                    if f not in anchors:
                        anchors[f] = tips[k].copy()
                    max_slip = max(max_slip, float(np.max(np.abs(tips[k] - anchors[f]))))
                elif seg.label in RELOCATION_LABELS:
                    min_reloc = min(min_reloc, c)
            for name, v in model.limit_values(y).items():
                if v < worst[1]:
                    worst = (name, v)
                if v < -CLEARANCE_TOLERANCE:
                    violations.append(f"segment {i} ({seg.stratum}): limit {name} = {v:.3g} < 0")
    if max_slip > NO_SLIP_TOLERANCE:
        violations.append(f"a tip in contact slipped by {max_slip:.3g}")
    invalid = [v for v in sim.violations if "should hold" in v or "not a contact event" in v]
    # deduplicate while keeping order
    violations = list(dict.fromkeys(violations))
    status = "ok" if not violations else "violations"
    msg = (
        f"re-simulated {len(segments)} segments (DOP853): no slip to {max_slip:.2g}, min clearance "
        f"{min_clear:.4g} (relocation flows {min_reloc:.4g}), worst limit {worst[0]} = "
        f"{worst[1]:.4g}"
        if not violations
        else f"{len(violations)} violation(s); first: {violations[0]}"
    )
    return PlanCheck(status, msg, sim, max_slip, min_clear, min_reloc, worst, invalid, violations)
