"""From a word on the bottom stratified system to a gait on the true strata.

A word (generator, signed duration) found by LS on the bottom stratified extended system is run on the
real system (MATH.md section 5, the paper's Fig. 1):

* every generator is assigned one of the strata that realise it, by dynamic programming so that the
  number of contact changes is minimal (a field available on several strata runs on the one that
  saves a switch; ties go to the stratum with more contacts);
* between segments on different strata the moving-off flows are inserted: first the contacts to be
  made are lowered (the moving-off field of the current stratum run backwards until the level is 0),
  then the contacts to be broken are lifted to ``lift_height`` in ``lift_duration``;
* every segment is integrated with its stratum's dynamics, so the reached state is that of the true
  hybrid model;
* letters shorter than ``min_segment_duration`` (run configs: ``gait.min_segment_duration``, default
  :data:`stratopt.config.schema.DEFAULT_MIN_SEGMENT_DURATION` = 1e-9 s) are dropped
  *before* the strata are assigned, and neighbouring letters of one generator are merged
  (``exp(a X) exp(b X) = exp((a + b) X)``, exact), so no segment of negligible length is run and no
  contact is lifted and lowered around a motion that does not happen. Dropping a letter of duration
  ``|t|`` moves the end point by at most ``|t| max |X|``; the executed segments are what is
  integrated, so the reached state (and LS's error, measured after execution) stay exact. The last
  LS iterations of a converged plan typically carry letters of 1e-14 s: rounding noise in the Hall
  coordinates of directions that need no motion.

For a smooth problem (one stratum, no contacts) this reduces to running each generator's input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from stratopt.errors import ModelError
from stratopt.plan import Segment
from stratopt.planning.ls import Execution, Word
from stratopt.systems.flow import StratumFlow
from stratopt.systems.strata import BottomGenerator, MovingOff, StratifiedSystem

LOWERING_NEWTON_STEPS = 3
"""Newton corrections of a lowering duration when the moving-off rate is not constant."""
SWITCH_COST = 1.0
"""Cost of one contact change in the stratum assignment."""
CONTACT_PREFERENCE = 1e-3
"""Small cost per missing contact: among equal switch counts, prefer lower strata."""


@dataclass(frozen=True)
class GaitOptions:
    """Lift height (in the level function's units) and duration of every lift or lowering flow,
    strata the gait must not use (for example a legged robot with every leg in the air), and the
    shortest letter it runs (``min_segment_duration``, s; 0 runs every letter, as written)."""

    lift_height: float = 0.05
    lift_duration: float = 0.1
    avoid_strata: tuple[str, ...] = ()
    min_segment_duration: float = 0.0


class GaitExecutor:
    """Runs words of bottom-system generators on the true stratified system.

    Parameters
    ----------
    system : StratifiedSystem
    bottom : str
        The bottom stratum where the word was planned; gaits start and end there.
    generators : list of BottomGenerator
        The bottom system's generators, in letter order.
    options : GaitOptions
    """

    def __init__(
        self,
        system: StratifiedSystem,
        bottom: str,
        generators: list[BottomGenerator],
        options: GaitOptions | None = None,
    ):
        self.system = system
        self.bottom = bottom
        self.generators = generators
        self.options = options or GaitOptions()
        self.flows: dict[str, StratumFlow] = {
            name: system.stratum_flow(name) for name in system.strata
        }
        self._moving_off: dict[tuple[str, str], MovingOff] = {}
        for name in system.strata:
            for mo in system.moving_off(name):
                self._moving_off.setdefault((name, mo.contact), mo)
        self._rates = {
            key: sp.lambdify(list(system.states), system.substituted(mo.rate), modules="numpy")
            for key, mo in self._moving_off.items()
        }
        unknown = [s for s in self.options.avoid_strata if s not in system.strata]
        if unknown:
            raise ModelError(
                f"gait.avoid_strata: unknown strata {unknown}; the problem has {list(system.strata)}"
            )
        if bottom in self.options.avoid_strata:
            raise ModelError(f"gait.avoid_strata: cannot avoid the bottom stratum {bottom}")
        threshold = self.options.min_segment_duration
        if not (math.isfinite(threshold) and threshold >= 0.0):
            raise ModelError(
                f"gait.min_segment_duration = {threshold!r}: expected a finite duration >= 0 s"
            )
        self.stratum_names = [s for s in system.strata if s not in self.options.avoid_strata]

    # ------------------------------------------------------------------ assignment
    def _cost(self, a: str, b: str) -> float:
        ca_, cb = self.system.strata[a].contacts, self.system.strata[b].contacts
        return SWITCH_COST * len(ca_ ^ cb)

    def assign_strata(self, word: Word) -> list[str]:
        """Stratum for every word segment, minimising contact changes from and back to the bottom."""
        if not word:
            return []
        names = self.stratum_names
        ncontacts = len(self.system.strata[self.bottom].contacts)

        def pref(s: str) -> float:
            return CONTACT_PREFERENCE * (ncontacts - len(self.system.strata[s].contacts))

        allowed = [
            {r.stratum for r in self.generators[letter].realisations} & set(names)
            for letter, _ in word
        ]
        inf = float("inf")
        cost = {
            s: (self._cost(self.bottom, s) + pref(s) if s in allowed[0] else inf) for s in names
        }
        back: list[dict[str, str]] = []
        for i in range(1, len(word)):
            new, bp = {}, {}
            for s in names:
                if s not in allowed[i]:
                    new[s] = inf
                    continue
                prev = min(names, key=lambda p: (cost[p] + self._cost(p, s), p))
                new[s] = cost[prev] + self._cost(prev, s) + pref(s)
                bp[s] = prev
            back.append(bp)
            cost = new
        last = min(names, key=lambda s: (cost[s] + self._cost(s, self.bottom), s))
        if cost[last] == inf:
            raise ModelError("no stratum sequence realises the word")
        seq = [last]
        for bp in reversed(back):
            seq.append(bp[seq[-1]])
        return list(reversed(seq))

    # ------------------------------------------------------------------ execution
    def _run(self, x: np.ndarray, seg: Segment, out: list[Segment]) -> np.ndarray:
        out.append(seg)
        return self.flows[seg.stratum](x, np.array(seg.u), seg.duration)

    def _moving_off_for(self, stratum: str, contact: str) -> MovingOff:
        key = (stratum, contact)
        if key not in self._moving_off:
            raise ModelError(
                f"stratum {stratum} has no moving-off field for contact {contact}: cannot "
                f"lift or lower it there"
            )
        return self._moving_off[key]

    def _transition(
        self, x: np.ndarray, current: frozenset[str], target: frozenset[str], out: list[Segment]
    ) -> np.ndarray:
        """Lower the contacts in ``target - current``, then lift those in ``current - target``."""
        contacts = set(current)
        for c in sorted(target - current):
            stratum = self._stratum(frozenset(contacts))
            x = self._lower(x, stratum, c, out)
            contacts.add(c)
        for c in sorted(current - target):
            contacts.discard(c)
            stratum = self._stratum(frozenset(contacts))
            x = self._lift(x, stratum, c, out)
        return x

    def _stratum(self, contacts: frozenset[str]) -> str:
        name = self.system.stratum_of_contacts(contacts)
        if name is None or name in self.options.avoid_strata:
            raise ModelError(
                f"the gait needs a stratum with contacts {sorted(contacts) or 'none'}, which the "
                f"problem does not declare (or gait.avoid_strata excludes)"
            )
        return name

    def _input(self, mo: MovingOff, magnitude: float) -> tuple[float, ...]:
        u = np.zeros(len(self.system.inputs))
        u[mo.input_index] = magnitude
        return tuple(float(v) for v in u)

    def _lift(self, x: np.ndarray, stratum: str, contact: str, out: list[Segment]) -> np.ndarray:
        mo = self._moving_off_for(stratum, contact)
        rate = float(self._rates[(stratum, contact)](*x))
        if rate == 0:
            raise ModelError(f"the moving-off field of {contact} on {stratum} vanishes at x")
        dur = self.options.lift_duration
        u = self.options.lift_height / (rate * dur)
        return self._run(x, Segment(stratum, dur, self._input(mo, u), f"lift {contact}"), out)

    def _lower(self, x: np.ndarray, stratum: str, contact: str, out: list[Segment]) -> np.ndarray:
        mo = self._moving_off_for(stratum, contact)
        dur = self.options.lift_duration
        level = self.system.levels(x)[contact]
        rate = float(self._rates[(stratum, contact)](*x))
        if rate == 0:
            raise ModelError(f"the moving-off field of {contact} on {stratum} vanishes at x")
        u = -level / (rate * dur)
        x_end = self.flows[stratum](x, self._input(mo, u), dur)
        for _ in range(LOWERING_NEWTON_STEPS):
            residual = self.system.levels(x_end)[contact]
            if abs(residual) < 1e-13:
                break
            rate_end = float(self._rates[(stratum, contact)](*x_end))
            u -= residual / (rate_end * dur)
            x_end = self.flows[stratum](x, self._input(mo, u), dur)
        return self._run(x, Segment(stratum, dur, self._input(mo, u), f"lower {contact}"), out)

    def prune(self, word: Word) -> Word:
        """``word`` without letters shorter than ``options.min_segment_duration``, neighbouring
        letters of one generator merged (their durations added; a merged letter that is too short
        is dropped in turn, and its neighbours may merge). A threshold of 0 returns the word as
        written (no merging either)."""
        threshold = self.options.min_segment_duration
        if threshold == 0.0:
            return list(word)
        out: Word = []
        for letter, t in word:
            if abs(t) < threshold:
                continue
            while out and out[-1][0] == letter:
                t += out.pop()[1]
            if abs(t) >= threshold:
                out.append((letter, t))
        return out

    def execute(self, x: np.ndarray, word: Word) -> Execution:
        """Run ``word`` from x (on the bottom stratum) and come back to the bottom stratum.

        The word is first :meth:`pruned <prune>`; the segments returned are those run.
        """
        x = np.asarray(x, dtype=float).copy()
        word = self.prune(word)
        strata = self.assign_strata(word)
        out: list[Segment] = []
        current = self.system.strata[self.bottom].contacts
        for (letter, t), stratum in zip(word, strata, strict=True):
            target = self.system.strata[stratum].contacts
            if target != current:
                x = self._transition(x, current, target, out)
                current = target
            gen = self.generators[letter]
            real = next(r for r in gen.realisations if r.stratum == stratum)
            u = np.zeros(len(self.system.inputs))
            u[real.input_index] = np.sign(t) / real.scale
            x = self._run(
                x,
                Segment(stratum, abs(t), tuple(float(v) for v in u), gen.name),
                out,
            )
        bottom_contacts = self.system.strata[self.bottom].contacts
        if current != bottom_contacts:
            x = self._transition(x, current, bottom_contacts, out)
        return Execution(out, x)
