"""Time laws ``sigma(t)`` of one segment: piecewise constant path acceleration, and the closed form
of the time-optimal rest-to-rest motion on a line.

A :class:`PathProfile` has pieces ``k = 0..K-1`` on ``[t_k, t_{k+1}]`` with

    sigma''(t) = a_k,   sigma'(t) = v_k + a_k (t - t_k),   sigma(t) = s_k + v_k (t - t_k) + a_k (t - t_k)^2 / 2.

This is the form of TOPPRA's ``ParametrizeConstAccel`` (constant ``sigma''`` between gridpoints), of
the closed-form bang-bang profile, and of the plan's own constant-speed timing (one piece with
``a_0 = 0``, whose speed jumps from 0 to ``|u|`` at the segment's start and back at its end).

Closed form (rest to rest, ``sigma' <= V``, ``|sigma''| <= A``): accelerate at ``A``, cruise at
``V`` if it is reached, decelerate at ``A``. With ``L`` the distance,

* triangle when ``L <= V^2 / A``: peak speed ``sqrt(L A)``, minimum time ``T* = 2 sqrt(L / A)``;
* trapezoid otherwise: ``T* = L / V + V / A`` (acceleration phases ``V / A``, cruise
  ``L / V - V / A``);
* ``A = inf`` (no acceleration limit): ``T* = L / V`` at constant speed ``V``, with velocity jumps
  at both ends (infinite acceleration, allowed since nothing bounds it);
* ``V = inf``: the triangle.

Time stretching by ``k >= 1`` (``t -> k t``) keeps the path and scales ``sigma'`` by ``1/k`` and
``sigma''`` by ``1/k^2``, so a profile that meets the limits still meets them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stratopt.timing.lazy import BuiltOnRead

SHAPE_TRIANGLE = "triangle"
SHAPE_TRAPEZOID = "trapezoid"
SHAPE_CRUISE = "cruise"
"""Constant speed with velocity jumps at the ends (no acceleration limit, or the plan's timing)."""
SHAPE_REST = "rest"
"""Nothing moves (``u = 0`` or zero duration): the segment passes through in zero time, or dwells."""


JUMP_RTOL = 1e-12
"""A speed change at a breakpoint above this fraction of ``max(peak speed, 1)`` is a jump."""
FEW_PIECES = 8
"""Profiles with at most this many pieces have their peaks computed on floats (closed-form
profiles have 1 to 3 pieces, TOPPRA's merged ones a handful)."""


@dataclass(frozen=True)
class PathProfile:
    """A piecewise-constant-acceleration time law ``sigma(t)`` on ``[0, duration]``.

    Attributes
    ----------
    times : ndarray (K+1,)
        Breakpoints ``t_0 = 0 < ... < t_K = duration``.
    sigma0, speed0, accel : ndarray (K,)
        ``s_k``, ``v_k`` and ``a_k`` of each piece (module docstring).
    """

    times: np.ndarray
    sigma0: np.ndarray
    speed0: np.ndarray
    accel: np.ndarray

    @classmethod
    def rest(cls, duration: float = 0.0) -> PathProfile:
        """Standing still for ``duration`` (zero pieces when the duration is 0)."""
        if duration > 0:
            z = np.zeros(1)
            return cls(np.array([0.0, float(duration)]), z, z.copy(), z.copy())
        return cls(np.zeros(1), np.zeros(0), np.zeros(0), np.zeros(0))

    @classmethod
    def from_gridpoints(cls, sigma: np.ndarray, speed: np.ndarray) -> PathProfile:
        """The constant-acceleration profile through ``(sigma_i, sigma'_i)`` (ParametrizeConstAccel).

        Between gridpoints ``a_i = (v_{i+1}^2 - v_i^2) / (2 (sigma_{i+1} - sigma_i))`` and
        ``dt_i = 2 (sigma_{i+1} - sigma_i) / (v_i + v_{i+1})``.
        """
        sigma = np.asarray(sigma, dtype=float)
        speed = np.asarray(speed, dtype=float)
        ds = np.diff(sigma)
        dt = 2.0 * ds / (speed[:-1] + speed[1:])
        accel = (speed[1:] ** 2 - speed[:-1] ** 2) / (2.0 * ds)
        times = np.concatenate([[0.0], np.cumsum(dt)])
        return cls(times, sigma[:-1].copy(), speed[:-1].copy(), accel)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def pieces(self) -> int:
        return int(self.accel.size)

    @property
    def length(self) -> float:
        """``sigma(duration)``."""
        if not self.pieces:
            return 0.0
        dt = self.times[-1] - self.times[-2]
        return float(self.sigma0[-1] + self.speed0[-1] * dt + 0.5 * self.accel[-1] * dt**2)

    @property
    def speeds_at_breakpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Speeds just after each ``t_k`` (k < K) and just before each ``t_{k+1}``."""
        return self.speed0, self.speed0 + self.accel * np.diff(self.times)

    def _one_piece_speeds(self) -> tuple[float, float]:
        """``speeds_at_breakpoints`` of a one-piece profile as floats (the same arithmetic,
        without NumPy's per-call cost on arrays of one value: plans have thousands of them)."""
        v0, a0 = float(self.speed0[0]), float(self.accel[0])
        return v0, v0 + a0 * (float(self.times[1]) - float(self.times[0]))

    def _few_piece_speeds(self) -> tuple[list[float], list[float]]:
        """``speeds_at_breakpoints`` as lists of floats (the same arithmetic per piece, without
        NumPy's per-call cost: a closed-form profile has at most three pieces)."""
        v0 = self.speed0.tolist()
        a = self.accel.tolist()
        t = self.times.tolist()
        return v0, [v + ak * (t1 - t0) for v, ak, t0, t1 in zip(v0, a, t[:-1], t[1:], strict=True)]

    @property
    def peak_speed(self) -> float:
        if not self.pieces:
            return 0.0
        if self.pieces == 1:
            v0, v1 = self._one_piece_speeds()
            return max(abs(v0), abs(v1))
        if self.pieces <= FEW_PIECES:
            start, end = self._few_piece_speeds()
            return max(max(abs(v) for v in start), max(abs(v) for v in end))
        start, end = self.speeds_at_breakpoints
        return float(max(np.max(np.abs(start)), np.max(np.abs(end))))

    @property
    def peak_accel(self) -> float:
        if self.pieces == 1:
            return abs(float(self.accel[0]))
        if 1 < self.pieces <= FEW_PIECES:
            return max(abs(a) for a in self.accel.tolist())
        return float(np.max(np.abs(self.accel))) if self.pieces else 0.0

    @property
    def jumps(self) -> bool:
        """True when the speed is discontinuous (at the ends, which must be at rest, or inside)."""
        if not self.pieces:
            return False
        scale = max(self.peak_speed, 1.0)
        if self.pieces == 1:
            v0, v1 = self._one_piece_speeds()
            return abs(v0) > 0.0 or abs(v1) > JUMP_RTOL * scale
        if self.pieces <= FEW_PIECES:
            start, end = self._few_piece_speeds()
            return (
                abs(start[0]) > 0.0
                or abs(end[-1]) > JUMP_RTOL * scale
                or max(abs(a - b) for a, b in zip(start[1:], end[:-1], strict=True))
                > JUMP_RTOL * scale
            )
        start, end = self.speeds_at_breakpoints
        inner = np.abs(start[1:] - end[:-1])
        return bool(
            abs(start[0]) > 0.0
            or abs(end[-1]) > JUMP_RTOL * scale
            or (inner.size and np.max(inner) > JUMP_RTOL * scale)
        )

    def peak_speed_and_jumps(self) -> tuple[float, bool]:
        """``(peak_speed, jumps)`` from one evaluation of the breakpoint speeds (the same values
        as the two properties, which each evaluate them; retiming reads both of every profile)."""
        if not self.pieces:
            return 0.0, False
        if self.pieces == 1:
            v0, v1 = self._one_piece_speeds()
            peak = max(abs(v0), abs(v1))
            scale = max(peak, 1.0)
            return peak, abs(v0) > 0.0 or abs(v1) > JUMP_RTOL * scale
        if self.pieces <= FEW_PIECES:
            start, end = self._few_piece_speeds()
            peak = max(max(abs(v) for v in start), max(abs(v) for v in end))
            scale = max(peak, 1.0)
            return peak, (
                abs(start[0]) > 0.0
                or abs(end[-1]) > JUMP_RTOL * scale
                or max(abs(a - b) for a, b in zip(start[1:], end[:-1], strict=True))
                > JUMP_RTOL * scale
            )
        return self.peak_speed, self.jumps

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``sigma(t), sigma'(t), sigma''(t)``; at a breakpoint, the piece that starts there."""
        t = np.asarray(t, dtype=float)
        if not self.pieces:
            z = np.zeros_like(t)
            return z, z.copy(), z.copy()
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.pieces - 1)
        tau = t - self.times[k]
        a = self.accel[k]
        v = self.speed0[k] + a * tau
        s = self.sigma0[k] + self.speed0[k] * tau + 0.5 * a * tau**2
        return s, v, a

    def merged(self, rtol: float) -> PathProfile:
        """Merge consecutive pieces whose accelerations agree within ``rtol * max |a|``.

        A merged piece keeps the first piece's start (time, arc, speed) and takes the constant
        acceleration that reaches the last piece's end speed at its end time, so the speed stays
        continuous and the breakpoints that remain are unchanged.
        """
        if self.pieces < 2:
            return self
        scale = max(self.peak_accel, 1e-300)
        _, end_speed = self.speeds_at_breakpoints
        starts = [0]
        for k in range(1, self.pieces):
            if abs(self.accel[k] - self.accel[starts[-1]]) > rtol * scale:
                starts.append(k)
        if len(starts) == self.pieces:
            return self
        idx = np.array(starts)
        ends = np.append(idx[1:], self.pieces)
        times = np.append(self.times[idx], self.times[-1])
        accel = (end_speed[ends - 1] - self.speed0[idx]) / np.diff(times)
        return PathProfile(times, self.sigma0[idx].copy(), self.speed0[idx].copy(), accel)

    def stretched(self, factor: float) -> PathProfile:
        """The same path run ``factor`` times slower: ``t -> factor t``."""
        return PathProfile(
            self.times * factor, self.sigma0.copy(), self.speed0 / factor, self.accel / factor**2
        )


def rest_to_rest_terms(b, a) -> tuple[np.ndarray, np.ndarray]:
    """The two terms ``(s*, q*)`` of the rest-to-rest minimum time ``T* = s* + q*``.

    In normalised form a motion has ``b = L / V`` (the time at the speed limit; 0 when ``V =
    inf``) and ``a = L / A`` (0 when ``A = inf``). Accelerating at the limit to the cruise speed
    ``L / s`` and back takes ``T(s) = s + a / s`` for a cruise term ``s >= b``, minimal at

        s* = max(b, sqrt(a)):   the trapezoid (``b^2 >= a``: ``T* = b + a / b = L / V + V / A``),
                                or the triangle (``T* = 2 sqrt(a) = 2 sqrt(L / A)``).

    ``q* = a / s*`` (``q* = s*`` in the triangle, ``0`` when nothing moves). The one closed form of
    the package: :func:`minimum_time` here, the minimum-time objective of
    :mod:`stratopt.refine` (its per-segment time and its NLP's initial guess) use it.

    Parameters
    ----------
    b, a : float or array_like, >= 0
        Elementwise.

    Returns
    -------
    s, q : ndarray
    """
    b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
    root = np.sqrt(a)
    triangle = b * b < a
    s = np.where(triangle, root, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(triangle, root, np.where(s > 0, a / np.where(s > 0, s, 1.0), 0.0))
    return s, q


def minimum_time(length: float, vmax: float, amax: float) -> float:
    """``T*`` of the rest-to-rest motion over ``length`` (module docstring; the closed form is
    :func:`rest_to_rest_terms` with ``b = length / vmax``, ``a = length / amax``)."""
    if length <= 0:
        return 0.0
    # rest_to_rest_terms on floats (the same operations, without NumPy's per-call cost)
    b, a = length / vmax, length / amax
    if b * b < a:  # triangle: s* = q* = sqrt(a)
        root = math.sqrt(a)
        return root + root
    return b + (a / b if b > 0 else 0.0)


def profile_shape(length: float, vmax: float, amax: float) -> str:
    """Which closed-form shape is time-optimal: triangle, trapezoid, cruise or rest."""
    if length <= 0:
        return SHAPE_REST
    if math.isinf(amax):
        return SHAPE_CRUISE
    if math.isinf(vmax) or length <= vmax**2 / amax:
        return SHAPE_TRIANGLE
    return SHAPE_TRAPEZOID


def time_optimal_profile(length: float, vmax: float, amax: float) -> PathProfile:
    """The closed-form time-optimal :class:`PathProfile` (module docstring).

    Raises
    ------
    ValueError
        When ``length > 0`` and both bounds are infinite (the callers name the segment first).
    """
    if length <= 0:
        return PathProfile.rest()
    if math.isinf(vmax) and math.isinf(amax):
        raise ValueError("a moving segment needs a finite velocity or acceleration bound")
    shape = profile_shape(length, vmax, amax)
    if shape == SHAPE_CRUISE:
        return PathProfile(
            np.array([0.0, length / vmax]), np.zeros(1), np.array([vmax]), np.zeros(1)
        )
    if shape == SHAPE_TRIANGLE:
        t1 = math.sqrt(length / amax)
        peak = amax * t1
        return PathProfile(
            np.array([0.0, t1, 2.0 * t1]),
            np.array([0.0, 0.5 * length]),
            np.array([0.0, peak]),
            np.array([amax, -amax]),
        )
    ta = vmax / amax
    da = 0.5 * vmax * ta
    tc = (length - 2.0 * da) / vmax
    return PathProfile(
        np.array([0.0, ta, ta + tc, 2.0 * ta + tc]),
        np.array([0.0, da, length - da]),
        np.array([0.0, vmax, vmax]),
        np.array([amax, 0.0, -amax]),
    )


def minimum_times(lengths: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """:func:`minimum_time` of many segments at once (the same operations, elementwise)."""
    lengths = np.asarray(lengths, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        b = lengths / vmax
        a = lengths / amax
        root = np.sqrt(a)
        cruise = np.where(b > 0, a / np.where(b > 0, b, 1.0), 0.0)
        out = np.where(b * b < a, root + root, b + cruise)
    return np.where(lengths > 0, out, 0.0)


SHAPES = (SHAPE_REST, SHAPE_CRUISE, SHAPE_TRIANGLE, SHAPE_TRAPEZOID)
"""The shapes in the order of the codes :func:`profile_shapes` returns."""


def profile_shapes(lengths: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """:func:`profile_shape` of many segments as codes into :data:`SHAPES`."""
    lengths = np.asarray(lengths, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        triangle = np.isinf(vmax) | (lengths <= vmax**2 / amax)
    codes = np.where(triangle, 2, 3)
    codes = np.where(np.isinf(amax), 1, codes)
    return np.where(lengths > 0, codes, 0)


class ProfileTable(BuiltOnRead[PathProfile]):
    """The :class:`PathProfile` of every segment of a plan, held as padded arrays.

    Profile ``i`` has ``pieces[i]`` pieces: ``times[i, :pieces[i] + 1]`` and
    ``sigma0[i, :pieces[i]]``, ``speed0``, ``accel`` likewise (the padding is 0). The
    quantities retiming needs of every profile (durations, peaks, whether the speed jumps, time
    stretching) are computed on the arrays at once, with the operations :class:`PathProfile` uses
    for one profile; indexing gives profile ``i`` as a :class:`PathProfile`.
    """

    def __init__(
        self,
        times: np.ndarray,
        sigma0: np.ndarray,
        speed0: np.ndarray,
        accel: np.ndarray,
        pieces: np.ndarray,
        objects: Sequence[PathProfile] | None = None,
    ) -> None:
        self.times, self.sigma0, self.speed0, self.accel = times, sigma0, speed0, accel
        self.pieces = np.asarray(pieces, dtype=int)
        super().__init__(len(self.pieces), objects)

    @classmethod
    def from_profiles(cls, profiles: Sequence[PathProfile]) -> ProfileTable:
        """The table of given profiles (indexing returns the same objects)."""
        s = len(profiles)
        width = max((f.pieces for f in profiles), default=0)
        times = np.zeros((s, width + 1))
        sigma0, speed0, accel = np.zeros((s, width)), np.zeros((s, width)), np.zeros((s, width))
        pieces = np.zeros(s, dtype=int)
        for i, f in enumerate(profiles):
            k = f.pieces
            pieces[i] = k
            times[i, : k + 1] = f.times
            sigma0[i, :k], speed0[i, :k], accel[i, :k] = f.sigma0, f.speed0, f.accel
        return cls(times, sigma0, speed0, accel, pieces, profiles)

    @classmethod
    def closed_form(cls, lengths: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> ProfileTable:
        """:func:`time_optimal_profile` of every segment (rest where ``length <= 0``).

        Raises
        ------
        ValueError
            A moving segment with both bounds infinite (the callers name the segment first).
        """
        lengths = np.asarray(lengths, dtype=float)
        vmax, amax = np.asarray(vmax, dtype=float), np.asarray(amax, dtype=float)
        s = lengths.size
        if np.any((lengths > 0) & np.isinf(vmax) & np.isinf(amax)):
            raise ValueError("a moving segment needs a finite velocity or acceleration bound")
        shape = profile_shapes(lengths, vmax, amax)
        times, sigma0 = np.zeros((s, 4)), np.zeros((s, 3))
        speed0, accel = np.zeros((s, 3)), np.zeros((s, 3))
        pieces = np.array([0, 1, 2, 3])[shape]
        with np.errstate(divide="ignore", invalid="ignore"):
            c = shape == 1  # cruise at V, velocity jumps at both ends
            times[c, 1] = lengths[c] / vmax[c]
            speed0[c, 0] = vmax[c]
            t = shape == 2  # triangle: accelerate at A to sqrt(L A), decelerate at A
            t1 = np.sqrt(lengths[t] / amax[t])
            times[t, 1], times[t, 2] = t1, 2.0 * t1
            sigma0[t, 1] = 0.5 * lengths[t]
            speed0[t, 1] = amax[t] * t1
            accel[t, 0], accel[t, 1] = amax[t], -amax[t]
            z = shape == 3  # trapezoid: accelerate, cruise at V, decelerate
            ta = vmax[z] / amax[z]
            da = 0.5 * vmax[z] * ta
            tc = (lengths[z] - 2.0 * da) / vmax[z]
            times[z, 1], times[z, 2], times[z, 3] = ta, ta + tc, 2.0 * ta + tc
            sigma0[z, 1], sigma0[z, 2] = da, lengths[z] - da
            speed0[z, 1], speed0[z, 2] = vmax[z], vmax[z]
            accel[z, 0], accel[z, 2] = amax[z], -amax[z]
        return cls(times, sigma0, speed0, accel, pieces)

    def _build(self, i: int) -> PathProfile:
        k = int(self.pieces[i])
        return PathProfile(
            self.times[i, : k + 1].copy(),
            self.sigma0[i, :k].copy(),
            self.speed0[i, :k].copy(),
            self.accel[i, :k].copy(),
        )

    @property
    def durations(self) -> np.ndarray:
        """``times[i, pieces[i]]`` of every profile, ``(S,)``."""
        return self.times[np.arange(len(self)), self.pieces]

    def stretched(self, factors: np.ndarray) -> ProfileTable:
        """Profile ``i`` run ``factors[i]`` times slower (:meth:`PathProfile.stretched`); a factor
        of 1 keeps the profile."""
        k = np.asarray(factors, dtype=float)
        if np.all(k == 1.0):
            return self
        same = k == 1.0
        objects = [f if keep else None for f, keep in zip(self._items, same, strict=True)]
        return ProfileTable(
            self.times * k[:, None],
            self.sigma0.copy(),
            self.speed0 / k[:, None],
            self.accel / (k**2)[:, None],
            self.pieces,
            objects,
        )

    def peaks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(peak_speed, peak_accel, jumps)`` of every profile (:meth:`PathProfile.peak_speed_and_jumps`
        and :attr:`PathProfile.peak_accel`, the same arithmetic)."""
        s = len(self)
        width = self.accel.shape[1]
        if width == 0:
            z = np.zeros(s)
            return z, z.copy(), np.zeros(s, dtype=bool)
        valid = np.arange(width)[None, :] < self.pieces[:, None]
        start = self.speed0
        end = self.speed0 + self.accel * np.diff(self.times, axis=1)
        peak = np.max(np.where(valid, np.maximum(np.abs(start), np.abs(end)), 0.0), axis=1)
        peak_accel = np.max(np.where(valid, np.abs(self.accel), 0.0), axis=1)
        scale = JUMP_RTOL * np.maximum(peak, 1.0)
        last = np.maximum(self.pieces - 1, 0)
        rows = np.arange(s)
        inner = np.where(valid[:, 1:], np.abs(start[:, 1:] - end[:, :-1]), 0.0)
        jumps = (
            (np.abs(start[:, 0]) > 0.0)
            | (np.abs(end[rows, last]) > scale)
            | (np.max(inner, axis=1, initial=0.0) > scale)
        )
        return peak, peak_accel, jumps & (self.pieces > 0)
