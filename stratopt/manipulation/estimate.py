"""Estimation from the sensed contacts (step 2 and 4 of the paper's section 5; docs/relocation.md).

One line fit for every model (:func:`fit_line`: a surface's plane normal in the side view of
model A, a face's line in the object frame of model B, a face's palm-frame line for the pose).

Model B's object pose and size from the scan:

The sensed data are palm-frame quantities (finger kinematics): the contact points ``p`` made on
face ``a`` while the object had one pose in the palm frame (one *epoch*: the pose changes only by
an in-hand twist), and the corners located by bisection ``c`` (with their bracket ``delta``).
The object is a rectangle with pose ``(o, th)`` and half sides ``(A, B)``; face ``a`` is the line
``(R(th) n_a) . (p - o) = d_a(A, B)`` (``d_{1,3} = A``, ``d_{2,4} = B``) and corner ``ab`` is the
point ``o + R(th) (s_x A, s_y B)``. The estimate minimises the weighted residuals

    r_point  = ((R(th) n_a) . (p - o) - d_a) / sigma_p,
    r_corner = (o + R(th) (s_x A, s_y B) - c) / sigma_c,  sigma_c = delta / sqrt(12),

over ``z = (x_o, y_o, th_o, A, B)`` (``sigma_p`` = :data:`CONTACT_SIGMA`, the assumed resolution
of a contact point; a corner is uniform in its bracket). The start is closed form: ``th`` is the
weighted circular mean of ``angle(n^P_a) - angle(n_a)`` over the faces whose palm-frame line is
fitted by total least squares (two points or more), then ``(o, A, B)`` solve the problem linear in
them at that ``th``; SciPy's ``least_squares`` refines all five. The quantities the data do not
determine (a rank-deficient Jacobian, for example one face only) are reported, not estimated.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import least_squares

from stratopt.manipulation.forces import angle_in_interval, normal_interval_from_forces
from stratopt.manipulation.regrasp import FACES, normal, rotation

CONTACT_SIGMA = 1e-6
"""Assumed standard deviation of a sensed contact point (model units)."""
UNIFORM_SIGMA_FACTOR = 1.0 / np.sqrt(12.0)
"""Standard deviation of a uniform distribution over a unit bracket."""
RANK_TOLERANCE = 1e-9
"""Relative singular value of the weighted Jacobian below which a direction is unobservable."""
POSE_NAMES = ("x_o", "y_o", "th_o", "A", "B")
CORNER_SIGNS = {"12": (1, 1), "23": (-1, 1), "34": (-1, -1), "41": (1, -1)}


@dataclass
class PoseEstimate:
    """Estimated object pose (palm frame) and half sides; ``observable`` lists what the data fix.

    ``values`` maps :data:`POSE_NAMES` to the estimate (None when not observable), ``rms`` is the
    RMS of the weighted residuals, ``points`` and ``corners`` the data used.
    """

    values: dict[str, float | None]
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
) -> PoseEstimate | None:
    """Estimate ``(x_o, y_o, th_o, A, B)`` (module docstring).

    Parameters
    ----------
    points : mapping face -> palm-frame contact points of one epoch
    corners : mapping corner name -> (palm-frame bisected point, bracket width)
    theta_prior : float
        Orientation used only to orient the fitted normals (which side is outside) and as the
        start when no face line can be fitted.

    Returns None when there is no datum at all.
    """
    pts = {a: np.asarray(p, dtype=float) for a, p in points.items() if len(p)}
    if not pts and not corners:
        return None
    # closed-form start: orientation from the fitted palm-frame lines
    num = 0.0 + 0.0j
    for a, P in pts.items():
        if len(P) < 2:
            continue
        nP, _, _ = fit_line(P, rotation(theta_prior) @ normal(a))
        phi = np.arctan2(nP[1], nP[0]) - np.arctan2(*normal(a)[::-1])
        num += (len(P) - 1) * np.exp(1j * phi)
    th0 = float(np.angle(num)) if abs(num) > 0 else theta_prior

    def residuals(z: np.ndarray) -> np.ndarray:
        ox, oy, th, A, B = z
        R = rotation(th)
        o = np.array([ox, oy])
        out = []
        for a, P in pts.items():
            n = R @ normal(a)
            d = A if a in ("1", "3") else B
            out.extend(((P - o) @ n - d) / CONTACT_SIGMA)
        for name, (c, bracket) in corners.items():
            sx, sy = CORNER_SIGNS[name]
            sigma = max(bracket * UNIFORM_SIGMA_FACTOR, CONTACT_SIGMA)
            out.extend((o + R @ np.array([sx * A, sy * B]) - np.asarray(c)) / sigma)
        return np.array(out)

    # (o, A, B) linear at fixed th: least squares from the residuals' Jacobian at a zero guess
    z0 = np.array([0.0, 0.0, th0, 0.0, 0.0])
    lin = [0, 1, 3, 4]
    r0 = residuals(z0)
    J = np.column_stack(
        [residuals(z0 + np.eye(5)[k]) - r0 for k in lin]
    )  # exact: the residuals are affine in (o, A, B)
    sol, *_ = np.linalg.lstsq(J, -r0, rcond=None)
    z_start = z0.copy()
    z_start[lin] = sol
    fit = least_squares(residuals, z_start, method="lm" if len(r0) >= 5 else "trf")
    Jw = fit.jac
    _, s, vt = np.linalg.svd(Jw, full_matrices=True)
    s_full = np.zeros(5)
    s_full[: len(s)] = s
    weak = vt[s_full <= RANK_TOLERANCE * max(float(s_full.max()), 1e-300)]
    unobservable = [
        POSE_NAMES[k] for k in range(5) if weak.size and np.max(np.abs(weak[:, k])) > 1e-6
    ]
    observable = [n for n in POSE_NAMES if n not in unobservable]
    values: dict[str, float | None] = {
        n: (float(fit.x[k]) if n in observable else None) for k, n in enumerate(POSE_NAMES)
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
    """The true ``(x_o, y_o, th_o, A, B)`` at the state ``x``."""
    o, th = model.object_pose(x)
    g = model.geometry
    return {"x_o": float(o[0]), "y_o": float(o[1]), "th_o": th, "A": g.A, "B": g.B}


def pose_errors(estimate: PoseEstimate, truth: Mapping[str, float]) -> dict[str, float | None]:
    """``|estimate - truth|`` for each determined quantity (angles wrapped to ``(-pi, pi]``)."""
    out: dict[str, float | None] = {}
    for n in POSE_NAMES:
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
        true_in = -normal(a)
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
    "FACES",
    "POSE_NAMES",
    "PoseEstimate",
    "estimate_pose",
    "force_normal_check",
    "pose_errors",
    "pose_truth",
]
