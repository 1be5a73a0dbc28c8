"""Nonconvex refinement of one drone's flight with casadi and Ipopt.

Same variables as the tracking QP (:mod:`filmplan.smooth.track`: the control points of a
uniform quintic B-spline per axis x, y, z, yaw, knots at the step times), same start,
terminal-rest, corridor and altitude constraints, but

* speed and acceleration bounded by their exact (3D) norms at the samples;
* the separation from other drones and from actors as exact nonconvex constraints
  ``|p_xy(t_s) - q(t_s)|^2 >= (r_1 + r_2 + margin)^2`` wherever the reference comes near,
  instead of half-planes fixed in advance;
* the filming objective as costs: the horizontal distance to the filmed actor kept at the
  chosen viewpoint's distance, and the actor kept on the camera axis (the cross product
  of the heading and the direction to the actor, i.e. ``dist * sin(bearing error)``).

Warm-started from the QP's solution (or from the reference). Ipopt is silenced. Used
by :mod:`filmplan.smooth.stage` as a repair when the QP's flight fails certification
(``planner.refine: repair``) or for every drone (``always``).

References
----------
A. Wächter, L. T. Biegler, "On the implementation of an interior-point filter line-search
algorithm for large-scale nonlinear programming", Math. Programming 106, 2006.
J. A. E. Andersson et al., "CasADi: a software framework for nonlinear optimization and
optimal control", Math. Programming Computation 11, 2019.
"""

from __future__ import annotations

import numpy as np

from filmplan.smooth.track import control_to_spline, jerk_matrix, sample_matrix, sample_points
from filmplan.spline import PiecewisePolynomial

__all__ = ["refine"]

#: Weights of the filming costs [1/(m^2 s)] relative to the tracking term.
DISTANCE_WEIGHT, AXIS_WEIGHT = 50.0, 50.0


def refine(
    t0: float,
    dt: float,
    reference: np.ndarray,
    box_lo: np.ndarray,
    box_hi: np.ndarray,
    start: np.ndarray,
    *,
    others_xy: np.ndarray,
    other_radii: np.ndarray,
    actors_xy: np.ndarray,
    actor_radii: np.ndarray,
    radius: float,
    altitude: tuple[float, float],
    max_speed: float,
    max_accel: float,
    max_yaw_rate: float,
    film: tuple[int, float] | None = None,
    guess: PiecewisePolynomial | None = None,
    sep_margin: float = 0.05,
    near: float = 1.0,
    track_weight: float = 400.0,
    degree: int = 5,
    max_iter: int = 200,
) -> PiecewisePolynomial | None:
    """Refine one drone's flight; None when Ipopt does not converge.

    Parameters
    ----------
    t0, dt : float
        Start time and piece duration [s].
    reference : numpy.ndarray
        ``(P, S, 4)`` reference x, y, z, yaw at the samples.
    box_lo, box_hi : numpy.ndarray
        ``(P, S, 2)`` corridor bounds per sample [m].
    start : numpy.ndarray
        ``(3, 4)`` position, velocity and acceleration at ``t0``.
    others_xy : numpy.ndarray
        ``(k, P, S, 2)`` positions of the drones to keep clear of [m].
    other_radii : numpy.ndarray
        ``(k,)`` their radii [m].
    actors_xy : numpy.ndarray
        ``(n, P, S, 2)`` actor positions [m].
    actor_radii : numpy.ndarray
        ``(n,)`` [m].
    radius : float
        This drone's radius [m].
    altitude : (float, float)
        Altitude band [m].
    max_speed, max_accel, max_yaw_rate : float
        Bounds [m/s], [m/s^2], [rad/s].
    film : (int, float), optional
        Index of the filmed actor and the viewpoint's horizontal distance [m].
    guess : PiecewisePolynomial, optional
        Warm start (the QP's flight); else the reference.
    sep_margin : float
        Extra separation [m].
    near : float
        Others whose surface gap to the reference is below this get a constraint [m].
    track_weight : float
        Tracking weight (as in the QP).
    degree : int
        B-spline degree.
    max_iter : int
        Ipopt iteration limit (a count: deterministic).

    Returns
    -------
    PiecewisePolynomial or None
    """
    import casadi as ca

    pieces, samples = reference.shape[:2]
    n_ctrl = pieces + degree
    B = [sample_matrix(pieces, degree, samples, dt, m).toarray() for m in range(3)]
    E = [sample_matrix(1, degree, 2, dt, m).toarray() for m in range(3)]  # piece ends
    J = jerk_matrix(pieces, degree, dt)
    X = ca.SX.sym("x", n_ctrl, 4)
    pos, vel, acc = (ca.mtimes(ca.DM(b), X) for b in B)  # (PS, 4)
    ref = reference.reshape(-1, 4)
    w = dt / samples
    f = 0
    for a, wa in enumerate((1.0, 1.0, 1.0, 1.0)):
        f += wa * ca.mtimes([X[:, a].T, ca.DM(J), X[:, a]])
        f += track_weight * w * wa * ca.sumsqr(pos[:, a] - ca.DM(ref[:, a]))
    if film is not None and len(actors_xy):
        who, dist = film
        target = actors_xy[who].reshape(-1, 2)
        dx = ca.DM(target[:, 0]) - pos[:, 0]
        dy = ca.DM(target[:, 1]) - pos[:, 1]
        f += DISTANCE_WEIGHT * w * ca.sumsqr(ca.sqrt(dx * dx + dy * dy + 1e-9) - dist)
        f += AXIS_WEIGHT * w * ca.sumsqr(ca.cos(pos[:, 3]) * dy - ca.sin(pos[:, 3]) * dx)

    g, lbg, ubg = [], [], []

    def add(expr, lo, hi) -> None:  # noqa: ANN001
        g.append(ca.vec(expr))
        n = int(expr.numel())
        lbg.append(np.broadcast_to(lo, (n,)).astype(float).ravel())
        ubg.append(np.broadcast_to(hi, (n,)).astype(float).ravel())

    for m in range(3):
        first = ca.mtimes(ca.DM(E[m][0:1]), X[: degree + 1, :])
        add(first.T, start[m], start[m])
    for m in (1, 2):
        last = ca.mtimes(ca.DM(E[m][1:2]), X[pieces - 1 :, :])
        add(last.T, 0.0, 0.0)
    add(pos[:, 0], box_lo[..., 0].ravel(), box_hi[..., 0].ravel())
    add(pos[:, 1], box_lo[..., 1].ravel(), box_hi[..., 1].ravel())
    add(pos[:, 2], altitude[0], altitude[1])
    add(ca.sum2(vel[:, :3] ** 2), -np.inf, max_speed**2)
    add(ca.sum2(acc[:, :3] ** 2), -np.inf, max_accel**2)
    add(vel[:, 3], -max_yaw_rate, max_yaw_rate)
    obs = [(others_xy, np.asarray(other_radii, float)), (actors_xy, np.asarray(actor_radii, float))]
    for xy, radii in obs:
        for j in range(len(xy)):
            q = xy[j].reshape(-1, 2)
            need = radius + float(radii[j]) + sep_margin
            gap = np.linalg.norm(ref[:, :2] - q, axis=1) - need
            rows = np.nonzero(gap < near)[0]
            if rows.size:
                d = pos[rows.tolist(), :2] - ca.DM(q[rows])
                add(ca.sum2(d * d), need**2, np.inf)

    if guess is not None:
        target_pos = guess(
            t0
            + dt * (np.repeat(np.arange(pieces), samples) + np.tile(sample_points(samples), pieces))
        )
    else:
        target_pos = ref
    x0, *_ = np.linalg.lstsq(B[0], target_pos, rcond=None)
    solver = ca.nlpsol(
        "refine",
        "ipopt",
        {"x": ca.vec(X), "f": f, "g": ca.vertcat(*g)},
        {
            "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-6},
        },
    )
    sol = solver(
        x0=x0.ravel(order="F"),
        lbg=np.concatenate(lbg),
        ubg=np.concatenate(ubg),
    )
    if not solver.stats()["success"]:
        return None
    ctrl = np.asarray(sol["x"]).reshape(4, n_ctrl)
    return control_to_spline(ctrl, t0, dt, degree)
