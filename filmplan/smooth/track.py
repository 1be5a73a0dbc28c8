"""The tracking QP: one drone's horizon as a C3 spline, in OSQP — the one QP builder.

The online loop's continuous stage (:class:`filmplan.smooth.stage.FlightStage`) and the
offline smoothing of a route (:func:`filmplan.smooth.smooth_route`) both solve this QP:
a trajectory that starts from a given state (position, velocity, acceleration, yaw; in
the loop the state as flown) and follows a reference (in the loop: the route's own
schedule, inside corridor boxes along the route pulled straight and retimed by
:func:`filmplan.smooth.retime.retime`). The QP here

* has ``P`` pieces of degree ``n`` (one per discrete step, duration ``dt``) in four axes
  ``x, y, z, yaw``: a uniform B-spline per axis, its ``P + n`` control points the
  variables (:func:`bspline_matrix` maps a piece's ``n + 1`` of them to its polynomial);
* minimises the integral of squared jerk plus ``track_weight`` times the time integral of
  the squared distance to the reference at ``samples`` points per piece (yaw weighted by
  ``yaw_weight``);
* fixes position, velocity and acceleration at the start (C2 continuity with what was
  flown), is C3 across breaks, and ends at rest (velocity and acceleration zero: a drone
  that receives no new plan can stop inside its corridor);
* keeps every sample (``samples`` per piece, at ``j / samples`` of it) inside its own box
  (the corridor: bounds only) and the altitude band;
* bounds speed and acceleration at the samples by an octagon inside the horizontal disc
  of radius ``sqrt(1 - VERTICAL**2) * bound`` plus ``|z-rate| <= VERTICAL * bound``, so
  the 3D norm holds there; ``|yaw rate|`` likewise. (Bounds on the control points of the
  derivative B-splines would hold everywhere by the convex-hull property, but measured
  on Table 1 scenes they made three times as many QPs infeasible; the caller bounds
  tighter than the limits and checks the spline densely instead.)
* and takes ``slots`` separating half-planes per sample, ``n . p(t_s) >= b``, whose
  coefficients change from call to call (other drones and actors, linearised).

The constraint *pattern* depends only on ``(P, n, samples, slots)``, so a
:class:`TrackingWorkspace` keeps one factorised OSQP problem and every later call updates
``q``, the bounds and the half-plane coefficients in place and warm-starts.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from filmplan.errors import BackendError
from filmplan.spline import PiecewisePolynomial

__all__ = [
    "VERTICAL",
    "FlightBounds",
    "TrackingResult",
    "TrackingWorkspace",
    "control_to_spline",
    "bspline_matrix",
    "end_basis",
    "gram_matrix",
    "jerk_matrix",
    "power_basis",
    "sample_matrix",
    "sample_points",
    "track_reference",
]

#: The equality rows made exact after each solve.
_EXACT = ("start0", "start1", "start2", "end1", "end2")
#: Share of the speed (and acceleration) bound left to the vertical axis.
VERTICAL = 0.15
_AXES = 4
_FACES = 4  # an octagon: 4 rows, each bounding two opposite faces
_SETTINGS: dict[str, Any] = {
    "verbose": False,
    "eps_abs": 1e-3,
    "eps_rel": 1e-3,
    "rho": 0.1,
    "polishing": True,
    # A count, not a clock: plans stay deterministic. Solved calls took at most 832
    # iterations in 99 % of cases (10 and 20 drones, 382 calls), infeasible ones up to
    # the limit (39 % of the QP time at 4000): fail early, the next repair is cheaper.
    "max_iter": 1500,
    "eps_prim_inf": 1e-3,
    "warm_starting": True,
}


def power_basis(n: int, m: int, s: np.ndarray) -> np.ndarray:
    """``(len(s), n + 1)``: the ``m``-th derivative wrt ``s`` of ``s**k``, ``k <= n``, at ``s``.

    >>> power_basis(3, 1, np.array([2.0])).tolist()
    [[0.0, 1.0, 4.0, 12.0]]
    """
    k = np.arange(n + 1)
    fall = np.ones(n + 1)
    for j in range(m):
        fall = fall * (k - j)
    power = np.clip(k - m, 0, None)
    return fall[None, :] * np.asarray(s, float)[:, None] ** power[None, :] * (k >= m)


def gram_matrix(n: int, r: int) -> np.ndarray:
    """``Q[i, j] = int_0^1 (d^r s^i / ds^r) (d^r s^j / ds^r) ds`` (exact), ``i, j <= n``."""
    q = np.zeros((n + 1, n + 1))
    for i in range(r, n + 1):
        fi = math.factorial(i) / math.factorial(i - r)
        for j in range(r, n + 1):
            fj = math.factorial(j) / math.factorial(j - r)
            q[i, j] = fi * fj / (i + j - 2 * r + 1)
    return q


@functools.lru_cache(maxsize=8)
def bspline_matrix(k: int) -> np.ndarray:
    """``M[i, j]``: coefficient of ``s**i`` in the uniform B-spline basis function that
    multiplies control point ``j`` of a piece, ``s`` in ``[0, 1]`` (degree ``k``)."""
    from scipy.interpolate import BSpline

    s = np.linspace(0.0, 1.0, k + 1)
    vander = s[:, None] ** np.arange(k + 1)[None, :]
    values = np.empty((k + 1, k + 1))
    for j in range(k + 1):
        element = BSpline.basis_element(np.arange(j - k, j + 2, dtype=float), extrapolate=False)
        values[:, j] = np.nan_to_num(element(s))
    # Control point j of the piece starting at knot 0 has support [j - k, j + 1].
    out = np.linalg.solve(vander, values)
    out.setflags(write=False)
    return out


def control_to_spline(ctrl: np.ndarray, t0: float, dt: float, degree: int) -> PiecewisePolynomial:
    """The uniform B-spline with control points ``ctrl`` ``(D, P + degree)``, knots
    ``t0 + k dt``, as a :class:`PiecewisePolynomial` of ``P`` pieces."""
    M = bspline_matrix(degree)
    pieces = ctrl.shape[1] - degree
    windows = np.stack([ctrl[:, p : p + degree + 1] for p in range(pieces)])  # (P, D, k+1)
    c = np.einsum("ij,pdj->pdi", M, windows) / dt ** np.arange(degree + 1)
    return PiecewisePolynomial(breaks=t0 + dt * np.arange(pieces + 1), coeffs=c)


def end_basis(degree: int, dt: float) -> np.ndarray:
    """``(3, 2, degree + 1)``: derivative ``m`` (0-2) at the start (``s = 0``) and the end
    (``s = 1``) of a piece, as a linear map of the piece's ``degree + 1`` control points."""
    M = bspline_matrix(degree)
    return np.stack([power_basis(degree, m, np.array([0.0, 1.0])) @ M / dt**m for m in range(3)])


def sample_points(samples: int) -> np.ndarray:
    """Normalised sample times in a piece: ``j / samples`` for ``j < samples`` (a piece's
    end is the next piece's start; the last piece ends at rest, by constraint)."""
    return np.arange(samples) / samples


def sample_matrix(pieces: int, degree: int, samples: int, dt: float, m: int) -> sp.csr_matrix:
    """``(P S, P + degree)``: the ``m``-th time derivative at every sample point of a
    uniform B-spline, as a linear map of its control points (one axis)."""
    s = sample_points(samples)
    b = power_basis(degree, m, s) @ bspline_matrix(degree) / dt**m  # (S, k+1)
    rows = np.repeat(np.arange(pieces * samples), degree + 1)
    cols = (np.repeat(np.arange(pieces), samples)[:, None] + np.arange(degree + 1)).ravel()
    data = np.tile(b, (pieces, 1)).ravel()
    return sp.csr_matrix((data, (rows, cols)), shape=(pieces * samples, pieces + degree))


def jerk_matrix(pieces: int, degree: int, dt: float) -> np.ndarray:
    """``(P + degree, P + degree)``: ``c' J c`` is the integral of the squared jerk."""
    M = bspline_matrix(degree)
    per_piece = (M.T @ gram_matrix(degree, 3) @ M) * dt ** (1 - 2 * 3)
    J = np.zeros((pieces + degree, pieces + degree))
    for p in range(pieces):
        J[p : p + degree + 1, p : p + degree + 1] += per_piece
    return J


@dataclass(frozen=True, slots=True)
class FlightBounds:
    """What a flight keeps to: the altitude band [m] and the bounds on speed [m/s],
    acceleration [m/s^2] (norms, see the module notes) and yaw rate [rad/s]."""

    altitude: tuple[float, float]
    max_speed: float
    max_accel: float
    max_yaw_rate: float

    def scaled(self, speed: float, accel: float, yaw_rate: float = 1.0) -> FlightBounds:
        """The same with the speed, acceleration and yaw-rate bounds times ``speed``,
        ``accel`` and ``yaw_rate``."""
        return FlightBounds(
            self.altitude,
            self.max_speed * speed,
            self.max_accel * accel,
            self.max_yaw_rate * yaw_rate,
        )


@dataclass(slots=True)
class _Layout:
    P: sp.csc_matrix
    A: sp.csc_matrix
    blocks: dict[str, slice]
    sep_data_index: np.ndarray  # (slots * P * S, 2 (k + 1)) positions in A.data
    basis: np.ndarray  # (3, S, k + 1): d^m/dt^m of the piece's basis at the samples
    n_ctrl: int
    n_vars: int
    exact_rows: np.ndarray  # the rows of _EXACT
    exact_A: np.ndarray  # (rows, n_vars) dense
    exact_fix: np.ndarray  # (n_vars, rows): A' (A A')^-1, the least-change correction


def _layout(
    pieces: int, k: int, samples: int, slots: int, dt: float, yaw_weight: float, track_weight: float
) -> _Layout:
    k1 = k + 1
    n_ctrl = pieces + k
    n_vars = _AXES * n_ctrl
    M = bspline_matrix(k)
    s = sample_points(samples)
    basis = np.stack([power_basis(k, m, s) @ M / dt**m for m in range(3)])
    ends = end_basis(k, dt)
    weights = np.array([1.0, 1.0, 1.0, yaw_weight])

    # 0.5 x'Px: per piece, the jerk integral plus track_weight * dt/S * sum of squared
    # sampled positions (the linear part of the tracking term is q).
    per_piece = 2.0 * (M.T @ gram_matrix(k, 3) @ M) * dt ** (1 - 2 * 3)
    per_piece = per_piece + 2.0 * track_weight * (dt / samples) * basis[0].T @ basis[0]
    blocks_p = []
    for w in weights:
        q = np.zeros((n_ctrl, n_ctrl))
        for p in range(pieces):
            q[p : p + k1, p : p + k1] += w * per_piece
        blocks_p.append(q)
    P = sp.csc_matrix(sp.block_diag(blocks_p, format="csc"))

    rows: list[tuple[str, np.ndarray, np.ndarray]] = []

    def add(name: str, data: np.ndarray, cols: np.ndarray) -> None:
        rows.append((name, np.atleast_2d(data), np.atleast_2d(cols)))

    def cols_of(axis: int, piece: np.ndarray) -> np.ndarray:
        return axis * n_ctrl + piece[:, None] + np.arange(k1)[None, :]

    first, last = np.array([0]), np.array([pieces - 1])
    for m in range(3):
        add(
            f"start{m}",
            np.tile(ends[m, 0], (_AXES, 1)),
            np.vstack([cols_of(a, first) for a in range(_AXES)]),
        )
    for m in (1, 2):
        add(
            f"end{m}",
            np.tile(ends[m, 1], (_AXES, 1)),
            np.vstack([cols_of(a, last) for a in range(_AXES)]),
        )
    piece_of_sample = np.repeat(np.arange(pieces), samples)

    def per_sample(m: int, axis: int) -> tuple[np.ndarray, np.ndarray]:
        return np.tile(basis[m], (pieces, 1)), cols_of(axis, piece_of_sample)

    for axis in range(3):
        add(f"pos{axis}", *per_sample(0, axis))
    angles = (np.arange(_FACES) + 0.5) * math.pi / _FACES
    for m, name in ((1, "vel"), (2, "acc")):
        dx, cx = per_sample(m, 0)
        dy, cy = per_sample(m, 1)
        add(
            f"{name}_xy",
            np.concatenate(
                [
                    np.concatenate([c * dx, si * dy], axis=1)
                    for c, si in zip(np.cos(angles), np.sin(angles), strict=True)
                ]
            ),
            np.concatenate([np.concatenate([cx, cy], axis=1)] * _FACES),
        )
        add(f"{name}_z", *per_sample(m, 2))
        if m == 1:
            add("yaw_rate", *per_sample(m, 3))
    dx, cx = per_sample(0, 0)
    dy, cy = per_sample(0, 1)
    add(
        "sep",
        np.tile(np.concatenate([dx, dy], axis=1), (slots, 1)),
        np.tile(np.concatenate([cx, cy], axis=1), (slots, 1)),
    )

    blocks: dict[str, slice] = {}
    r0 = 0
    all_rows, all_cols, all_data = [], [], []
    for name, data, cols in rows:
        nr, nc = data.shape
        blocks[name] = slice(r0, r0 + nr)
        all_rows.append(np.repeat(np.arange(r0, r0 + nr), nc))
        all_cols.append(cols.ravel())
        all_data.append(data.ravel())
        r0 += nr
    rr, cc = np.concatenate(all_rows), np.concatenate(all_cols)
    # Tag every entry with its position in the lists, so we know where it lands in A.data
    # (CSC order) and can overwrite the half-plane coefficients in place; explicit zeros
    # stay in the pattern.
    A = sp.csc_matrix((np.arange(1.0, rr.size + 1.0), (rr, cc)), shape=(r0, n_vars))
    if A.nnz != rr.size:  # pragma: no cover - the pattern has no duplicates
        raise BackendError("tracking QP: duplicate constraint entries")
    entry = A.data.astype(np.int64) - 1
    position = np.empty(rr.size, dtype=np.int64)
    position[entry] = np.arange(rr.size)
    A.data = np.concatenate(all_data)[entry]
    sep = blocks["sep"]
    offset = sum(d.size for name, d, _ in rows if blocks[name].start < sep.start)
    sep_index = position[offset : offset + (sep.stop - sep.start) * 2 * k1]
    exact_rows = np.concatenate([np.arange(r0)[blocks[b]] for b in _EXACT])
    exact_A = A[exact_rows].toarray()
    return _Layout(
        P=sp.csc_matrix(sp.triu(P, format="csc")),
        A=A,
        blocks=blocks,
        sep_data_index=sep_index.reshape(-1, 2 * k1),
        basis=basis,
        n_ctrl=n_ctrl,
        n_vars=n_vars,
        exact_rows=exact_rows,
        exact_A=exact_A,
        exact_fix=exact_A.T @ np.linalg.inv(exact_A @ exact_A.T),
    )


@dataclass(slots=True)
class TrackingWorkspace:
    """One drone's factorised OSQP problem, reused across re-plans (mutable)."""

    key: tuple[Any, ...] = ()
    layout: Any = None
    t0: float = math.nan
    sep: np.ndarray | None = None
    solver: Any = field(default=None, repr=False)
    x: np.ndarray | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class TrackingResult:
    """Result of :func:`track_reference`.

    Parameters
    ----------
    spline : PiecewisePolynomial or None
        ``D = 4`` (x, y, z [m], yaw [rad]) over ``[t0, t0 + P dt]``; None unless OSQP
        solved the problem.
    status : str
        OSQP's status, spaces as underscores.
    iterations : int
    setup_time_s, solve_time_s : float
    """

    spline: PiecewisePolynomial | None
    status: str
    iterations: int
    setup_time_s: float
    solve_time_s: float


def track_reference(
    t0: float,
    dt: float,
    reference: np.ndarray,
    box_lo: np.ndarray,
    box_hi: np.ndarray,
    start: np.ndarray,
    *,
    bounds: FlightBounds,
    halfplanes: np.ndarray | None = None,
    track_weight: float = 400.0,
    yaw_weight: float = 1.0,
    degree: int = 5,
    slots: int = 2,
    workspace: TrackingWorkspace | None = None,
) -> TrackingResult:
    """Fit one drone's spline to a reference, inside per-sample boxes, from its state.

    Parameters
    ----------
    t0, dt : float
        Start time and piece duration [s].
    reference : numpy.ndarray
        ``(P, S, 4)`` reference ``x, y, z, yaw`` at the sample points
        ``t0 + (p + j / S) dt``, ``j < S`` (:func:`sample_points`); yaw unwrapped.
    box_lo, box_hi : numpy.ndarray
        ``(P, S, 2)`` horizontal bounds of each sample [m].
    start : numpy.ndarray
        ``(3, 4)``: position, velocity and acceleration (x, y, z, yaw) at ``t0``.
    bounds : FlightBounds
        Altitude band and the bounds on speed, acceleration and yaw rate.
    halfplanes : numpy.ndarray, optional
        ``(P, S, slots, 3)`` rows ``(n_x, n_y, b)`` meaning ``n . p_xy >= b``; a row of
        zeros is unused.
    track_weight, yaw_weight : float
        Weight of the tracking term [1/s^6], and of yaw inside it and the jerk term.
    degree : int
        Polynomial degree of the pieces (the loop uses the default, 5).
    slots : int
        Half-plane rows per sample (part of the pattern).
    workspace : TrackingWorkspace, optional
        Reused and updated in place when its pattern matches; its last solution,
        shifted by the pieces elapsed since, is the warm start.

    Returns
    -------
    TrackingResult
    """
    clock = time.perf_counter()
    import osqp  # type: ignore[import-untyped]

    pieces, samples = reference.shape[0], reference.shape[1]
    n1 = degree + 1
    key = (pieces, degree, samples, slots, float(dt), float(yaw_weight), float(track_weight))
    ws = workspace if workspace is not None else TrackingWorkspace()
    fresh = ws.key != key
    if fresh:
        ws.layout = _layout(*key[:4], float(dt), float(yaw_weight), float(track_weight))
        ws.key, ws.solver, ws.x, ws.sep = key, None, None, None
    lay: _Layout = ws.layout

    # Cost: jerk + w sum_s (B0 x - r)^2 dt/S, so q = -2 w dt/S B0' r (P is in the layout).
    wts = np.array([1.0, 1.0, 1.0, yaw_weight])
    rq = np.einsum("si,psd->dpi", lay.basis[0], reference) * wts[:, None, None]
    q = np.zeros((_AXES, lay.n_ctrl))
    for p in range(pieces):
        q[:, p : p + n1] += rq[:, p]
    q = -2.0 * track_weight * (dt / samples) * q.reshape(-1)

    lo = np.full(lay.A.shape[0], -np.inf)
    hi = np.full(lay.A.shape[0], np.inf)

    def put(name: str, low: Any, high: Any) -> None:
        lo[lay.blocks[name]] = low
        hi[lay.blocks[name]] = high

    for m in range(3):
        put(f"start{m}", start[m], start[m])
    for m in range(4):
        if f"cont{m}" in lay.blocks:
            put(f"cont{m}", 0.0, 0.0)
    put("end1", 0.0, 0.0)
    put("end2", 0.0, 0.0)
    put("pos0", box_lo[..., 0].ravel(), box_hi[..., 0].ravel())
    put("pos1", box_lo[..., 1].ravel(), box_hi[..., 1].ravel())
    put("pos2", bounds.altitude[0], bounds.altitude[1])
    horizontal = math.sqrt(1.0 - VERTICAL**2) * math.cos(math.pi / (2 * _FACES))
    for name, bound in (("vel", bounds.max_speed), ("acc", bounds.max_accel)):
        put(f"{name}_xy", -horizontal * bound, horizontal * bound)
        put(f"{name}_z", -VERTICAL * bound, VERTICAL * bound)
    put("yaw_rate", -bounds.max_yaw_rate, bounds.max_yaw_rate)

    sep_vals = np.zeros((slots, pieces * samples, 2 * n1))
    if halfplanes is not None:
        hp = np.asarray(halfplanes, dtype=float).reshape(pieces * samples, slots, 3)
        used = np.any(hp[..., :2] != 0.0, axis=2)  # (PS, slots)
        b0 = np.tile(lay.basis[0], (pieces, 1))  # (PS, k + 1)
        for k in range(slots):
            sep_vals[k, :, :n1] = hp[:, k, 0, None] * b0
            sep_vals[k, :, n1:] = hp[:, k, 1, None] * b0
        sep_lo = np.where(used.T, hp[..., 2].T, -np.inf).reshape(-1)
        put("sep", sep_lo, np.inf)
    sep_flat = sep_vals.reshape(-1)
    try:
        if ws.solver is None:
            ws.solver = osqp.OSQP()
            A = lay.A.copy()
            A.data[lay.sep_data_index.reshape(-1)] = sep_flat
            ws.solver.setup(lay.P, q, A, lo, hi, **_SETTINGS)
        elif ws.sep is not None and np.array_equal(ws.sep, sep_flat):
            ws.solver.update(q=q, l=lo, u=hi)
        else:
            # A new matrix means a new factorisation: only when the half-planes moved.
            ws.solver.update(q=q, l=lo, u=hi, Ax=sep_flat, Ax_idx=lay.sep_data_index.reshape(-1))
        ws.sep = sep_flat
        if ws.x is not None:
            x = ws.x.reshape(_AXES, lay.n_ctrl)
            shift = round((t0 - ws.t0) / dt) if math.isfinite(ws.t0) else 0
            if shift > 0:
                k = min(shift, pieces)
                x = np.concatenate([x[:, k:], np.repeat(x[:, -1:], k, axis=1)], axis=1)
            ws.solver.warm_start(x=x.reshape(-1))
    except Exception as exc:
        raise BackendError(f"OSQP setup failed: {exc!r}") from exc
    t_setup = time.perf_counter()
    res = ws.solver.solve(raise_error=False)
    t_solve = time.perf_counter()
    status = str(res.info.status).replace(" ", "_")
    spline = None
    if status == "solved" and res.x is not None and np.all(np.isfinite(res.x)):
        x = np.asarray(res.x, dtype=float)
        # ADMM meets equalities only to its tolerance (1e-3 here); the start state must
        # hold exactly, or the flight jumps in velocity at every re-plan. The smallest
        # change of the control points that makes the start and the terminal rest exact
        # moves the rest of the spline by about the same 1e-4 (the checks that follow
        # run on the corrected spline).
        x = x + lay.exact_fix @ (lo[lay.exact_rows] - lay.exact_A @ x)
        ws.x = x.copy()
        ws.t0 = t0
        spline = control_to_spline(ws.x.reshape(_AXES, lay.n_ctrl), t0, dt, degree)
    else:
        ws.x = None
    return TrackingResult(
        spline=spline,
        status=status,
        iterations=int(res.info.iter),
        setup_time_s=t_setup - clock,
        solve_time_s=t_solve - t_setup,
    )
