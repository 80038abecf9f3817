"""Estimation from the sensed contacts (steps 2 and 4 of the paper's section 5).

One line fit for every model (:func:`fit_line`: total least squares). Model B's object pose and
shape (docs/relocation.md, "Step 4"): from palm-frame contact points ``p`` on face ``a`` within
one *epoch* (one pose in the palm frame) and bisected corners ``c`` (bracket ``delta``), with
pose ``(o, th)``, believed normals ``n_a`` and offsets ``d_a`` (tied by
:func:`shape_parameters`; without a centre of symmetry the palm-frame offsets
``e_a = (R(th) n_a) . o + d_a`` with ``o = 0``), minimise over ``z = (x_o, y_o, th_o, shape)``

    r_point  = ((R(th) n_a) . (p - o) - d_a) / sigma_p,
    r_corner = (o + R(th) K_ab (d_a, d_b) - c) / sigma_c,  K_ab = [n_a; n_b]^-1,
    sigma_c = delta / sqrt(12),

(``sigma_p`` = :data:`CONTACT_SIGMA`) from a closed-form start (``th``: the weighted circular
mean of ``angle(n^P_a) - angle(n_a)`` over the fitted palm-frame lines; then ``o`` and the
shape, linear at that ``th``) by SciPy's ``least_squares``; the directions of a rank-deficient
weighted Jacobian are reported as not determined.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import least_squares

from stratopt.manipulation.forces import angle_in_interval, normal_interval_from_forces
from stratopt.manipulation.regrasp import Polygon, rotation

CONTACT_SIGMA = 1e-6
"""Assumed standard deviation of a sensed contact point (model units)."""
UNIFORM_SIGMA_FACTOR = 1.0 / np.sqrt(12.0)
"""Standard deviation of a uniform distribution over a unit bracket."""
RANK_TOLERANCE = 1e-9
"""Relative singular value of the weighted Jacobian below which a direction is unobservable."""
POSE_NAMES = ("x_o", "y_o", "th_o")
"""The pose part of an estimate; the shape parameters follow (:func:`shape_parameters`)."""
OBSERVABLE_COMPONENT = 1e-6
"""A weak direction with a component above this leaves that quantity undetermined."""


def shape_parameters(polygon: Polygon) -> dict[str, list[str]]:
    """Shape parameters of the estimate, each with the faces whose offset it is.

    A centrally symmetric polygon: one per pair of opposite faces, named ``A`` (the pair of face
    1), ``B`` (the next pair) and so on, the object-frame offsets about the centre of symmetry;
    otherwise one per face, ``e_1`` ... ``e_m``, the offsets of the faces' lines in the palm frame,
    ``e_k = (R(th) n_k) . o + d_k`` (the position ``o`` is then not estimated: it is held at 0).
    """
    if not polygon.centrally_symmetric:
        return {f"e_{a}": [a] for a in polygon.faces}
    out: dict[str, list[str]] = {}
    seen: set[str] = set()
    for a in polygon.faces:
        if a in seen:
            continue
        pair = [a, polygon.antiparallel(a)[0]]
        out[chr(ord("A") + len(out))] = sorted(pair, key=polygon.faces.index)
        seen.update(pair)
    return out


@dataclass
class PoseEstimate:
    """Estimated object pose (palm frame) and half sides; ``observable`` lists what the data fix.

    ``values`` maps :data:`POSE_NAMES` to the estimate (None when not observable), ``rms`` is the
    RMS of the weighted residuals, ``points`` and ``corners`` the data used.
    """

    values: dict[str, float | None]
    """The pose (:data:`POSE_NAMES`) and the shape parameters (:func:`shape_parameters`)."""
    observable: list[str]
    unobservable: list[str]
    rms: float
    points: int
    corners: list[str] = field(default_factory=list)
    message: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


MIN_LINE_POINTS = 2
"""Contacts needed to fit a line."""


def fit_line(
    points: np.ndarray, reference_normal: Sequence[float]
) -> tuple[np.ndarray, float, float]:
    """Total least squares line ``n . q = offset`` through ``points`` (k x 2, k >= 2).

    ``n`` is the right singular vector of the smallest singular value of the centred points (the
    unit eigenvector of the smallest eigenvalue of their scatter matrix), oriented so that
    ``n . reference_normal >= 0``; the residual is the RMS distance of the points to the line.
    """
    points = np.asarray(points, dtype=float)
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    n = vt[-1]
    if n @ np.asarray(reference_normal, dtype=float) < 0:
        n = -n
    offset = float(n @ c)
    residual = float(np.sqrt(np.mean((points @ n - offset) ** 2)))
    return n, offset, residual


def estimate_pose(
    points: Mapping[str, Sequence[Sequence[float]]],
    corners: Mapping[str, tuple[Sequence[float], float]],
    theta_prior: float,
    polygon: Polygon,
) -> PoseEstimate | None:
    """Estimate the pose and the shape parameters (module docstring).

    Parameters
    ----------
    points : mapping face -> palm-frame contact points of one epoch
    corners : mapping corner name -> (palm-frame bisected point, bracket width)
    theta_prior : float
        Orientation used only to orient the fitted normals (which side is outside) and as the
        start when no face line can be fitted.
    polygon : Polygon
        The believed shape: its normals, faces and corners (its offsets are not used).

    Returns None when there is no datum at all.
    """
    pts = {a: np.asarray(p, dtype=float) for a, p in points.items() if len(p)}
    if not pts and not corners:
        return None
    groups = shape_parameters(polygon)
    names = (*POSE_NAMES, *groups)
    nz = len(names)
    fixed = [] if polygon.centrally_symmetric else [0, 1]  # o: a convention (module docstring)
    column = {a: len(POSE_NAMES) + k for k, fs in enumerate(groups.values()) for a in fs}
    normal = {a: polygon.normal(a) for a in polygon.faces}
    inverse = {}
    for name in corners:
        a, b = polygon.corner_faces(name)
        inverse[name] = (np.linalg.inv(np.array([normal[a], normal[b]])), a, b)
    # closed-form start: orientation from the fitted palm-frame lines
    num = 0.0 + 0.0j
    for a, P in pts.items():
        if len(P) < 2:
            continue
        nP, _, _ = fit_line(P, rotation(theta_prior) @ normal[a])
        phi = np.arctan2(nP[1], nP[0]) - np.arctan2(*normal[a][::-1])
        num += (len(P) - 1) * np.exp(1j * phi)
    th0 = float(np.angle(num)) if abs(num) > 0 else theta_prior

    def residuals(z: np.ndarray) -> np.ndarray:
        ox, oy, th = z[:3]
        R = rotation(th)
        o = np.array([ox, oy])
        out = []
        for a, P in pts.items():
            n = R @ normal[a]
            out.extend(((P - o) @ n - z[column[a]]) / CONTACT_SIGMA)
        for name, (c, bracket) in corners.items():
            K, a, b = inverse[name]
            sigma = max(bracket * UNIFORM_SIGMA_FACTOR, CONTACT_SIGMA)
            q = K @ np.array([z[column[a]], z[column[b]]])
            out.extend((o + R @ q - np.asarray(c)) / sigma)
        return np.array(out)

    # (o, shape) linear at fixed th: least squares from the residuals' Jacobian at a zero guess
    z0 = np.zeros(nz)
    z0[2] = th0
    lin = [k for k in range(nz) if k != 2 and k not in fixed]
    r0 = residuals(z0)
    J = np.column_stack(
        [residuals(z0 + np.eye(nz)[k]) - r0 for k in lin]
    )  # exact: the residuals are affine in (o, shape)
    sol, *_ = np.linalg.lstsq(J, -r0, rcond=None)
    z_start = z0.copy()
    z_start[lin] = sol
    free = [k for k in range(nz) if k not in fixed]

    def reduced(y: np.ndarray) -> np.ndarray:
        z = z_start.copy()
        z[free] = y
        return residuals(z)

    fit = least_squares(reduced, z_start[free], method="lm" if len(r0) >= len(free) else "trf")
    Jw = fit.jac
    _, s, vt = np.linalg.svd(Jw, full_matrices=True)
    s_full = np.zeros(len(free))
    s_full[: len(s)] = s
    weak = vt[s_full <= RANK_TOLERANCE * max(float(s_full.max()), 1e-300)]
    unobservable = [names[k] for k in fixed] + [
        names[k]
        for j, k in enumerate(free)
        if weak.size and np.max(np.abs(weak[:, j])) > OBSERVABLE_COMPONENT
    ]
    z_fit = z_start.copy()
    z_fit[free] = fit.x
    observable = [n for n in names if n not in unobservable]
    values: dict[str, float | None] = {
        n: (float(z_fit[k]) if n in observable else None) for k, n in enumerate(names)
    }
    if values["th_o"] is not None:
        values["th_o"] = float(np.angle(np.exp(1j * values["th_o"])))
    rms = float(np.sqrt(np.mean(fit.fun**2))) if len(fit.fun) else 0.0
    npts = int(sum(len(P) for P in pts.values()))
    msg = f"{npts} contact points on faces {sorted(pts)}, corners {sorted(corners)}; " + (
        f"not determined: {unobservable}" if unobservable else "every quantity determined"
    )
    return PoseEstimate(values, observable, unobservable, rms, npts, sorted(corners), msg)


def pose_truth(model, x: np.ndarray) -> dict[str, float]:
    """The true pose and shape parameters (:func:`shape_parameters`) at the state ``x``."""
    o, th = model.object_pose(x)
    poly = model.geometry.polygon
    shape = {k: poly.offset(fs[0]) for k, fs in shape_parameters(poly).items()}
    if not poly.centrally_symmetric:  # palm-frame offsets of the lines
        shape = {
            f"e_{a}": float((rotation(th) @ poly.normal(a)) @ o) + poly.offset(a)
            for a in poly.faces
        }
    return {"x_o": float(o[0]), "y_o": float(o[1]), "th_o": th, **shape}


def pose_errors(estimate: PoseEstimate, truth: Mapping[str, float]) -> dict[str, float | None]:
    """``|estimate - truth|`` for each determined quantity (angles wrapped to ``(-pi, pi]``)."""
    out: dict[str, float | None] = {}
    for n in estimate.values:
        v = estimate.values.get(n)
        if v is None:
            out[n] = None
        elif n == "th_o":
            out[n] = abs(float(np.angle(np.exp(1j * (v - truth[n])))))
        else:
            out[n] = abs(v - truth[n])
    return out


def force_normal_check(
    face_forces: Mapping[str, Sequence[Sequence[float]]],
    fitted_normals: Mapping[str, Sequence[float]],
    mu: float,
    polygon: Polygon,
) -> dict[str, dict]:
    """Cross-check of the fitted face normals against the sensed contact forces (object frame).

    For each face, the inward normals compatible with every force its finger transmitted while
    the object was held (:func:`~stratopt.manipulation.forces.normal_interval_from_forces`): the
    interval, its midpoint (a force-based normal estimate, +- its half width), and whether the
    fitted and the true inward normals lie in it.
    """
    out: dict[str, dict] = {}
    for a, forces in face_forces.items():
        interval = normal_interval_from_forces(forces, mu)
        true_in = -polygon.normal(a)
        true_angle = float(np.arctan2(true_in[1], true_in[0]))
        row: dict = {"forces": len(forces), "true_deg": float(np.degrees(true_angle))}
        if interval is None:
            row.update({"interval_deg": None, "consistent_true": False})
        else:
            mid = 0.5 * (interval[0] + interval[1])
            row.update(
                {
                    "interval_deg": [float(np.degrees(v)) for v in interval],
                    "estimate_deg": float(np.degrees(np.angle(np.exp(1j * mid)))),
                    "half_width_deg": float(np.degrees(0.5 * (interval[1] - interval[0]))),
                    "estimate_error_deg": float(
                        np.degrees(abs(np.angle(np.exp(1j * (mid - true_angle)))))
                    ),
                    "consistent_true": angle_in_interval(true_angle, interval),
                }
            )
        if a in fitted_normals:
            n_in = -np.asarray(fitted_normals[a], dtype=float)
            fa = float(np.arctan2(n_in[1], n_in[0]))
            row["fitted_deg"] = float(np.degrees(fa))
            row["consistent_fitted"] = interval is not None and angle_in_interval(fa, interval)
        out[a] = row
    return out


__all__ = [
    "CONTACT_SIGMA",
    "POSE_NAMES",
    "PoseEstimate",
    "estimate_pose",
    "force_normal_check",
    "pose_errors",
    "pose_truth",
    "shape_parameters",
]
