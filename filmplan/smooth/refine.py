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

from dataclasses import dataclass
from typing import Any

import numpy as np

from filmplan.errors import BackendError
from filmplan.smooth.track import (
    FlightBounds,
    control_to_spline,
    end_basis,
    jerk_matrix,
    sample_matrix,
    sample_points,
)
from filmplan.spline import PiecewisePolynomial

__all__ = ["Clearance", "refine"]

#: Weights of the filming costs [1/(m^2 s)] relative to the tracking term.
DISTANCE_WEIGHT, AXIS_WEIGHT = 50.0, 50.0
#: Separation constraints per sample (the nearest others).
SLOTS = 3
#: Ipopt's iteration limit (a count, so plans stay deterministic).
MAX_ITER = 200
#: Built solvers by problem shape.
_SOLVERS: dict[tuple, tuple[Any, int]] = {}


@dataclass(frozen=True, slots=True)
class Clearance:
    """What a refined flight keeps clear of: the other drones' and the actors' discs.

    Attributes
    ----------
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
    """

    others_xy: np.ndarray
    other_radii: np.ndarray
    actors_xy: np.ndarray
    actor_radii: np.ndarray
    radius: float


def refine(
    t0: float,
    dt: float,
    reference: np.ndarray,
    box_lo: np.ndarray,
    box_hi: np.ndarray,
    start: np.ndarray,
    *,
    clear: Clearance,
    bounds: FlightBounds,
    film: tuple[int, float] | None = None,
    guess: PiecewisePolynomial | None = None,
    sep_margin: float = 0.05,
    near: float = 1.0,
    track_weight: float = 400.0,
    degree: int = 5,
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
    clear : Clearance
        The other drones' and the actors' discs, and this drone's radius.
    bounds : FlightBounds
        Altitude band and the bounds on speed, acceleration and yaw rate.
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

    Returns
    -------
    PiecewisePolynomial or None
    """
    actors_xy, radius = clear.actors_xy, clear.radius
    altitude, max_yaw_rate = bounds.altitude, bounds.max_yaw_rate
    pieces, samples = reference.shape[:2]
    n_ctrl = pieces + degree
    slots = SLOTS
    key = (pieces, samples, degree, float(dt), float(track_weight), slots)
    if key not in _SOLVERS:
        _SOLVERS[key] = _build(
            pieces=pieces,
            samples=samples,
            degree=degree,
            dt=float(dt),
            track_weight=float(track_weight),
            slots=slots,
        )
    solver, n_g = _SOLVERS[key]
    ref = reference.reshape(-1, 4)
    PS = pieces * samples

    # Separation: per sample the `slots` nearest others (drones, actors) whose surface
    # comes within `near` of the reference; unused slots get an always-true bound.
    xy, need = [], []
    for group, radii in ((clear.others_xy, clear.other_radii), (actors_xy, clear.actor_radii)):
        for j in range(len(group)):
            xy.append(group[j].reshape(-1, 2))
            need.append(np.full(PS, radius + float(radii[j]) + sep_margin))
    q = np.zeros((slots, PS, 2))
    lb_sep = np.full((slots, PS), -np.inf)
    if xy:
        allq, alln = np.stack(xy), np.stack(need)  # (k, PS, 2), (k, PS)
        gap = np.linalg.norm(ref[None, :, :2] - allq, axis=2) - alln
        order = np.argsort(gap, axis=0, kind="stable")[:slots]
        for s_ in range(order.shape[0]):
            pick = order[s_]
            cols = np.arange(PS)
            close = gap[pick, cols] < near
            q[s_] = allq[pick, cols]
            lb_sep[s_] = np.where(close, alln[pick, cols] ** 2, -np.inf)
    target = np.zeros((PS, 2))
    film_on, film_dist = 0.0, 0.0
    if film is not None and len(actors_xy):
        target = actors_xy[film[0]].reshape(-1, 2)
        film_on, film_dist = 1.0, float(film[1])
    params = np.concatenate(
        [ref.ravel(order="F"), q.ravel(), target.ravel(order="F"), [film_on, film_dist]]
    )
    lbg = np.concatenate(
        [
            start.ravel(),  # start: position, velocity, acceleration, each x y z yaw
            np.zeros(8),  # end at rest
            box_lo[..., 0].ravel(),
            box_lo[..., 1].ravel(),
            np.full(PS, altitude[0]),
            np.full(PS, -np.inf),
            np.full(PS, -np.inf),
            np.full(PS, -max_yaw_rate),
            lb_sep.ravel(),
        ]
    )
    ubg = np.concatenate(
        [
            start.ravel(),
            np.zeros(8),
            box_hi[..., 0].ravel(),
            box_hi[..., 1].ravel(),
            np.full(PS, altitude[1]),
            np.full(PS, bounds.max_speed**2),
            np.full(PS, bounds.max_accel**2),
            np.full(PS, max_yaw_rate),
            np.full(slots * PS, np.inf),
        ]
    )
    if lbg.size != n_g:  # pragma: no cover - the layout is built from the same key
        raise BackendError(f"refine: {lbg.size} constraint bounds for {n_g} constraints")
    B0 = sample_matrix(pieces, degree, samples, dt, 0).toarray()
    if guess is not None:
        t = t0 + dt * (
            np.repeat(np.arange(pieces), samples) + np.tile(sample_points(samples), pieces)
        )
        target_pos = guess(t)
    else:
        target_pos = ref
    x0, *_ = np.linalg.lstsq(B0, target_pos, rcond=None)
    sol = solver(x0=x0.ravel(order="F"), p=params, lbg=lbg, ubg=ubg)
    if not solver.stats()["success"]:
        return None
    ctrl = np.asarray(sol["x"]).reshape(4, n_ctrl)
    return control_to_spline(ctrl, t0, dt, degree)


def _build(
    pieces: int, samples: int, degree: int, dt: float, track_weight: float, slots: int
) -> tuple[Any, int]:
    """The parametric NLP for one problem shape, built once (Ipopt setup is the costly
    part: ~0.2 s) and reused with new parameters and bounds."""
    import casadi as ca

    n_ctrl = pieces + degree
    PS = pieces * samples
    B = [sample_matrix(pieces, degree, samples, dt, m).toarray() for m in range(3)]
    E = end_basis(degree, dt)  # (3, 2, degree + 1): start and end of a piece
    J = ca.DM(jerk_matrix(pieces, degree, dt))
    X = ca.SX.sym("x", n_ctrl, 4)
    ref = ca.SX.sym("ref", PS, 4)
    q = ca.SX.sym("q", slots * PS, 2)
    target = ca.SX.sym("target", PS, 2)
    film = ca.SX.sym("film", 2)  # on/off, distance
    pos, vel, acc = (ca.mtimes(ca.DM(b), X) for b in B)
    w = dt / samples
    f: Any = 0
    for a in range(4):
        f += ca.mtimes([X[:, a].T, J, X[:, a]])
        f += track_weight * w * ca.sumsqr(pos[:, a] - ref[:, a])
    dx = target[:, 0] - pos[:, 0]
    dy = target[:, 1] - pos[:, 1]
    f += film[0] * DISTANCE_WEIGHT * w * ca.sumsqr(ca.sqrt(dx * dx + dy * dy + 1e-9) - film[1])
    f += film[0] * AXIS_WEIGHT * w * ca.sumsqr(ca.cos(pos[:, 3]) * dy - ca.sin(pos[:, 3]) * dx)
    g = []
    for m in range(3):
        g.append(ca.vec(ca.mtimes(ca.DM(E[m, 0:1]), X[: degree + 1, :])))
    for m in (1, 2):
        g.append(ca.vec(ca.mtimes(ca.DM(E[m, 1:2]), X[pieces - 1 :, :])))
    g += [pos[:, 0], pos[:, 1], pos[:, 2]]
    g += [ca.sum2(vel[:, :3] ** 2), ca.sum2(acc[:, :3] ** 2), vel[:, 3]]
    for s_ in range(slots):
        d = pos[:, :2] - q[s_ * PS : (s_ + 1) * PS, :]
        g.append(ca.sum2(d * d))
    gg = ca.vertcat(*g)
    solver = ca.nlpsol(
        "refine",
        "ipopt",
        {
            "x": ca.vec(X),
            "f": f,
            "g": gg,
            "p": ca.vertcat(ca.vec(ref), ca.vec(q.T), ca.vec(target), film),
        },
        {
            "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": MAX_ITER, "tol": 1e-6},
        },
    )
    return solver, int(gg.numel())
