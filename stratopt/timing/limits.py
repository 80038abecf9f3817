"""Actuator limits: bounds on the physical inputs and on the rates of actuated coordinates.

A :class:`Limits` holds four maps from a name to a positive finite bound; a name that is missing
is unbounded:

* ``velocity[u_j]``: ``|u_j(t)| <= vmax_j`` (an input is a velocity of the driftless system);
* ``acceleration[u_j]``: ``|du_j/dt| <= amax_j``;
* ``state_velocity[x_i]``: ``|x_i'(t)| <= vmax_i``, with ``x_i' = G_i(x) u`` the row of the
  stratum's dynamics (for the hexapod, the swing rate ``phi1' = u1`` or a lift rate ``h1' = u3``);
* ``state_acceleration[x_i]``: ``|x_i''(t)| <= amax_i``, supported only where ``G_i(x) u`` is a
  constant combination of the inputs along the segment (actuated coordinates), see
  :mod:`stratopt.timing.geometry`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from stratopt.timing.errors import LimitsError

LIMIT_KINDS = ("velocity", "acceleration", "state_velocity", "state_acceleration")
LIMIT_RANGE = (1e-6, 1e6)
"""The range of an actuator limit in SI units (the committed problems use 0.5 to 4)."""
"""The sections of a limits mapping (and of the ``limits:`` block of a problem file)."""


def _checked(kind: str, values: Mapping[str, Any] | None, source: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, value in (values or {}).items():
        if isinstance(value, bool):
            raise LimitsError(f"{source}.{kind}.{name} = {value!r}: expected a number")
        try:
            v = float(value)
        except (TypeError, ValueError) as exc:
            raise LimitsError(f"{source}.{kind}.{name} = {value!r}: expected a number") from exc
        if not (math.isfinite(v) and v > 0):
            raise LimitsError(
                f"{source}.{kind}.{name} = {value!r}: a limit must be positive and finite "
                f"(leave a name out to leave it unbounded)"
            )
        if not LIMIT_RANGE[0] <= v <= LIMIT_RANGE[1]:
            raise LimitsError(
                f"{source}.{kind}.{name} = {value!r}: outside [{LIMIT_RANGE[0]:g}, "
                f"{LIMIT_RANGE[1]:g}] (a bound of 1e-300 would retime to 1e300 s; leave a name "
                "out to leave it unbounded)"
            )
        out[str(name)] = v
    return out


@dataclass(frozen=True)
class Limits:
    """Bounds on physical inputs and on state rates; a missing name is unbounded.

    Parameters
    ----------
    velocity, acceleration : mapping input name -> bound
        ``|u_j| <= velocity[u_j]`` and ``|du_j/dt| <= acceleration[u_j]``.
    state_velocity, state_acceleration : mapping state name -> bound
        ``|x_i'| <= state_velocity[x_i]`` and ``|x_i''| <= state_acceleration[x_i]``.
    source : str
        Where the limits come from (a file and section), named in error messages.

    Raises
    ------
    LimitsError
        (also a ``ValueError``) when a bound is not a positive finite number.
    """

    velocity: Mapping[str, float] = field(default_factory=dict)
    acceleration: Mapping[str, float] = field(default_factory=dict)
    state_velocity: Mapping[str, float] = field(default_factory=dict)
    state_acceleration: Mapping[str, float] = field(default_factory=dict)
    source: str = "limits"

    def __post_init__(self) -> None:
        for kind in LIMIT_KINDS:
            object.__setattr__(self, kind, _checked(kind, getattr(self, kind), self.source))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, source: str = "limits") -> Limits:
        """Limits from ``{velocity: {...}, acceleration: {...}, state_velocity: ..., ...}``."""
        data = dict(data or {})
        unknown = sorted(set(data) - set(LIMIT_KINDS))
        if unknown:
            raise LimitsError(
                f"{source}: unknown section(s) {', '.join(unknown)}; expected "
                f"{', '.join(LIMIT_KINDS)}"
            )
        for kind, values in data.items():
            if values is not None and not isinstance(values, Mapping):
                raise LimitsError(f"{source}.{kind}: expected a mapping name -> bound")
        return cls(**{k: data.get(k) or {} for k in LIMIT_KINDS}, source=source)

    def to_dict(self) -> dict[str, dict[str, float]]:
        return {kind: dict(getattr(self, kind)) for kind in LIMIT_KINDS if getattr(self, kind)}

    @property
    def empty(self) -> bool:
        return not any(getattr(self, kind) for kind in LIMIT_KINDS)

    @property
    def has_acceleration(self) -> bool:
        return bool(self.acceleration or self.state_acceleration)

    def check_names(self, input_names: tuple[str, ...], state_names: tuple[str, ...]) -> None:
        """Raise :class:`LimitsError` when a bound names no input (or no state)."""
        for kind, known, what in (
            ("velocity", input_names, "input"),
            ("acceleration", input_names, "input"),
            ("state_velocity", state_names, "state"),
            ("state_acceleration", state_names, "state"),
        ):
            for name in getattr(self, kind):
                if name not in known:
                    hint = ""
                    if what == "input" and name in state_names:
                        hint = f" ({name} is a state: put it under state_{kind})"
                    raise LimitsError(
                        f"{self.source}.{kind}.{name}: no {what} is called {name!r} (the "
                        f"{what}s are {', '.join(known)}){hint}"
                    )
