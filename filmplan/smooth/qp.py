"""Convex smoothing of a grid route: one sparse QP in OSQP over piecewise polynomials.

A route with ``K + 1`` steps becomes ``K`` polynomial pieces of degree ``n`` (one per
step, duration ``dt``) per axis ``x, y, z`` (and optionally yaw). The QP

* minimises the exact integral of squared jerk (or snap) — a block-diagonal Gram matrix
  of the derivative basis (Mellinger & Kumar, ICRA 2011; Richter et al., ISRR 2013);
* passes through the route's cell centres at the step times (equality, or a box of
  half-width ``waypoint_tol``), so the separation in time found by CBS is kept;
* is continuous up to acceleration (C2; C3 for the snap objective) at every break;
* keeps each piece inside the safe corridor box of its move
  (:func:`filmplan.smooth.corridors.safe_boxes`), the altitude band and the speed and
  acceleration bounds at ``samples`` points per piece (linear constraints; Hönig et al.,
  T-RO 2018, do the same with Bézier control points).

Every piece has the same duration, so the constraint matrix depends only on the number of
steps and the options, never on the route: the route enters only the bounds. A
:class:`SmoothWarm` therefore keeps the OSQP workspace, and the next call with the same
structure only updates the bounds and warm-starts (no new factorisation).

Internally each piece is written in the Bernstein basis of the normalised time
``s = tau / dt`` in ``[0, 1]`` (far better conditioned than the power basis: ADMM needs
tens instead of thousands of iterations); the returned spline is in the power basis of
``tau`` [s].
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from filmplan.errors import BackendError, SceneError
from filmplan.grid import Grid
from filmplan.smooth.corridors import Box, safe_boxes
from filmplan.spline import PiecewisePolynomial

__all__ = ["SmoothResult", "SmoothWarm", "smooth_route"]

_ORDER = {"jerk": 3, "snap": 4}
_DEFAULT_SETTINGS: dict[str, Any] = {
    "verbose": False,
    # Measured on 20-step routes: rho 0.01 halves the ADMM iterations; polishing
    # recovers the accuracy that eps 1e-4 gives up (the active set is exact).
    "eps_abs": 1e-4,
    "eps_rel": 1e-4,
    "rho": 0.01,
    "polishing": True,
    "max_iter": 4000,
    "warm_starting": True,
}


def _ro(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, slots=True, kw_only=True)
class SmoothWarm:
    """Solver state to warm-start the next :func:`smooth_route` call.

    Parameters
    ----------
    key : tuple
        The QP structure (pieces, axes, degree, samples, options); the workspace is
        reused only by a call with the same key.
    x : numpy.ndarray
        Primal solution (normalised coefficients), read-only.
    y : numpy.ndarray or None
        Dual solution, read-only; None after :meth:`shifted`.
    solver : object
        The OSQP workspace (set up, factorised). Mutable: do not share one
        ``SmoothWarm`` between threads.
    """

    key: tuple[Any, ...]
    x: np.ndarray
    y: np.ndarray | None
    solver: Any = field(repr=False, compare=False)

    def shifted(self, steps: int) -> SmoothWarm:
        """Warm start for a horizon that starts ``steps`` steps later (receding horizon).

        Pieces move ``steps`` to the front; the last piece is repeated to fill the end.
        The dual is dropped (its rows are not ordered by piece).
        """
        if steps < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        pieces, dims, n1 = self.key[0], self.key[1], self.key[2] + 1
        x = np.asarray(self.x).reshape(pieces, dims, n1)
        if steps:
            k = min(steps, pieces)
            x = np.concatenate([x[k:], np.repeat(x[-1:], k, axis=0)])
        return SmoothWarm(key=self.key, x=_ro(x.ravel()), y=None, solver=self.solver)


@dataclass(frozen=True, slots=True, kw_only=True)
class SmoothResult:
    """Result of :func:`smooth_route`.

    Parameters
    ----------
    spline : PiecewisePolynomial or None
        ``D = 3`` (x, y, z [m]) or ``D = 4`` (plus yaw [rad], unwrapped) trajectory with
        breaks at the step times ``k * dt`` [s]; None unless the status is ``"solved"``
        or ``"solved_inaccurate"`` (an infeasible problem or an unconverged iterate) —
        the caller then falls back to the linear route.
    status : str
        OSQP status with spaces as underscores: ``"solved"``, ``"solved_inaccurate"``,
        ``"primal_infeasible"``, ``"maximum_iterations_reached"``, ...
    objective : float
        Integral of the squared jerk (or snap) summed over the axes
        [m^2/s^5 or m^2/s^7]; ``nan`` without a spline.
    setup_time_s : float
        Wall time to build the matrices and set up (or update) OSQP [s].
    solve_time_s : float
        Wall time of the OSQP solve, polishing included [s].
    iterations : int
        ADMM iterations.
    warm : SmoothWarm or None
        State to pass as ``warm=`` to the next call (None if the solve failed).
    boxes : tuple
        The corridor boxes ``(lo_xy, hi_xy)`` [m], one per piece.
    """

    spline: PiecewisePolynomial | None
    status: str
    objective: float
    setup_time_s: float
    solve_time_s: float
    iterations: int
    warm: SmoothWarm | None = field(repr=False, compare=False)
    boxes: tuple[Box, ...] = field(repr=False, compare=False)

    @property
    def solved(self) -> bool:
        """Whether OSQP reports ``solved`` (to its full tolerance)."""
        return self.status == "solved"


# --------------------------------------------------------------------- basis helpers
def _power_basis(n: int, m: int, s: np.ndarray) -> np.ndarray:
    """``(len(s), n + 1)``: m-th derivative wrt ``s`` of ``s**k`` at ``s``."""
    k = np.arange(n + 1)
    fall = np.ones(n + 1)
    for j in range(m):
        fall = fall * (k - j)
    power = np.clip(k - m, 0, None)
    return fall[None, :] * np.asarray(s, float)[:, None] ** power[None, :] * (k >= m)


def _basis(n: int, m: int, s: np.ndarray) -> np.ndarray:
    """``(len(s), n + 1)``: m-th derivative wrt ``s`` of the Bernstein basis at ``s``."""
    return _power_basis(n, m, s) @ _bernstein(n)


def _bernstein(n: int) -> np.ndarray:
    """``T[k, i]``: coefficient of ``s**k`` in the Bernstein polynomial ``b_{i,n}(s)``.

    The QP variables are Bernstein coefficients (``c = T @ b`` in the power basis): the
    power basis on ``[0, 1]`` is nearly collinear at degree 7 (Hilbert-like Gram
    matrix) and ADMM then needs thousands of iterations.
    """
    t = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for k in range(i, n + 1):
            t[k, i] = math.comb(n, i) * math.comb(n - i, k - i) * (-1.0) ** (k - i)
    return t


def _gram(n: int, r: int) -> np.ndarray:
    """``Q[i, j] = int_0^1 d^r s^i * d^r s^j ds`` (exact)."""
    q = np.zeros((n + 1, n + 1))
    for i in range(r, n + 1):
        fi = math.factorial(i) / math.factorial(i - r)
        for j in range(r, n + 1):
            fj = math.factorial(j) / math.factorial(j - r)
            q[i, j] = fi * fj / (i + j - 2 * r + 1)
    return q


@dataclass(slots=True)
class _Rows:
    """Accumulates sparse rows ``l <= A x <= u``; bounds filled per call."""

    data: list[np.ndarray] = field(default_factory=list)
    cols: list[np.ndarray] = field(default_factory=list)
    n_rows: int = 0
    blocks: dict[str, slice] = field(default_factory=dict)

    def add(self, name: str, data: np.ndarray, cols: np.ndarray) -> None:
        data = np.atleast_2d(data)
        cols = np.atleast_2d(cols)
        self.data.append(data)
        self.cols.append(cols)
        self.blocks[name] = slice(self.n_rows, self.n_rows + data.shape[0])
        self.n_rows += data.shape[0]

    def matrix(self, n_cols: int) -> sp.csc_matrix:
        rows = np.concatenate(
            [
                np.repeat(np.arange(d.shape[0]), d.shape[1]) + self.blocks_start(i)
                for i, d in enumerate(self.data)
            ]
        )
        data = np.concatenate([d.ravel() for d in self.data])
        cols = np.concatenate([c.ravel() for c in self.cols])
        return sp.csc_matrix((data, (rows, cols)), shape=(self.n_rows, n_cols))

    def blocks_start(self, i: int) -> int:
        return list(self.blocks.values())[i].start


@dataclass(slots=True)
class _Structure:
    """Route-independent QP data: cost, constraint matrix and where each block sits."""

    P: sp.csc_matrix
    A: sp.csc_matrix
    blocks: dict[str, slice]
    n_vars: int


def _structure(
    pieces: int,
    dims: int,
    n: int,
    r: int,
    cont: int,
    samples: int,
    dt: float,
    end_free: tuple[bool, bool],
    yaw_weight: float,
    yaw_rate: bool,
    octagon: bool,
) -> _Structure:
    n1 = n + 1
    n_vars = pieces * dims * n1
    col0 = (np.arange(pieces)[:, None] * dims + np.arange(dims)[None, :]) * n1  # (P, D)
    ks = np.arange(n1)

    # Cost: 0.5 x' P x = sum over pieces and axes of int (d^r/dt^r p)^2 dt.
    tb = _bernstein(n)
    q = 2.0 * (tb.T @ _gram(n, r) @ tb) * dt ** (1 - 2 * r)
    w = np.ones(dims)
    if dims == 4:
        w[3] = yaw_weight
    P = sp.block_diag([q * w[d] for _ in range(pieces) for d in range(dims)], format="csc")
    P = sp.triu(P, format="csc")

    rows = _Rows()
    # Waypoints: start of every piece, end of the last; all axes.
    b0 = _basis(n, 0, np.array([0.0, 1.0]))
    cols = col0.reshape(-1)[:, None] + ks  # (P * D, n1), piece-major
    rows.add("wp", np.tile(b0[0], (pieces * dims, 1)), cols)
    rows.add("wp_end", np.tile(b0[1], (dims, 1)), col0[-1][:, None] + ks)
    # Continuity of derivatives 0..cont at interior breaks (scaled by dt**m: same dt).
    if pieces > 1:
        cdata: list[np.ndarray] = []
        ccols: list[np.ndarray] = []
        for m in range(cont + 1):
            bm = _basis(n, m, np.array([0.0, 1.0]))
            left = col0[:-1].reshape(-1)[:, None] + ks
            right = col0[1:].reshape(-1)[:, None] + ks
            cdata.append(
                np.hstack([np.tile(bm[1], (left.shape[0], 1)), np.tile(-bm[0], (left.shape[0], 1))])
            )
            ccols.append(np.hstack([left, right]))
        rows.add("cont", np.vstack(cdata), np.vstack(ccols))
    # Boundary derivatives (velocity, acceleration) at start and, unless free, at end.
    for m in (1, 2):
        bm = _basis(n, m, np.array([0.0, 1.0])) / dt**m
        rows.add(f"start{m}", np.tile(bm[0], (dims, 1)), col0[0][:, None] + ks)
        if not end_free[m - 1]:
            rows.add(f"end{m}", np.tile(bm[1], (dims, 1)), col0[-1][:, None] + ks)
    # Sampled inequalities: position (corridor / altitude), velocity, acceleration.
    s = np.linspace(0.0, 1.0, samples)
    ax = 3 if not yaw_rate else dims
    for m, name in ((0, "pos"), (1, "vel"), (2, "acc")):
        bm = _basis(n, m, s) / dt**m  # (S, n1)
        na = 3 if m == 0 else (ax if m == 1 else 3)
        cols = col0[:, :na].reshape(-1)[:, None, None] + ks[None, None, :]  # (P*na,1,n1)
        cols = np.broadcast_to(cols, (pieces * na, samples, n1)).reshape(-1, n1)
        data = np.broadcast_to(bm, (pieces * na, samples, n1)).reshape(-1, n1)
        rows.add(name, data, cols)
        if m and octagon:
            # The diagonal faces of the horizontal octagon: x + y and x - y.
            cx = np.broadcast_to(col0[:, 0, None, None] + ks, (pieces, samples, n1))
            cy = np.broadcast_to(col0[:, 1, None, None] + ks, (pieces, samples, n1))
            b = np.broadcast_to(bm, (pieces, samples, n1))
            data = np.concatenate(
                [np.concatenate([b, b], axis=2), np.concatenate([b, -b], axis=2)], axis=1
            )
            cols = np.concatenate([np.concatenate([cx, cy], axis=2)] * 2, axis=1)
            rows.add(name + "_diag", data.reshape(-1, 2 * n1), cols.reshape(-1, 2 * n1))
    return _Structure(P=P, A=rows.matrix(n_vars), blocks=dict(rows.blocks), n_vars=n_vars)


def _vec3(v: Any, name: str, dims: int) -> np.ndarray:
    a = np.zeros(dims)
    vv = np.asarray(v, dtype=float).ravel()
    if vv.size not in (3, dims) or not np.all(np.isfinite(vv)):
        raise SceneError(f"{name} must be 3 (or {dims}) finite values, got {v!r}")
    a[: vv.size] = vv
    return a


def smooth_route(
    grid: Grid,
    route: Sequence[int],
    dt: float,
    *,
    z: float | Sequence[float],
    yaw: Sequence[float] | None = None,
    max_speed: float,
    max_accel: float,
    altitude: tuple[float, float],
    radius: float,
    degree: int = 7,
    objective: str = "jerk",
    waypoint_tol: float = 0.0,
    yaw_tol: float = 0.0,
    max_yaw_rate: float | None = None,
    start_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    start_accel: Sequence[float] = (0.0, 0.0, 0.0),
    end_velocity: Sequence[float] | None = (0.0, 0.0, 0.0),
    end_accel: Sequence[float] | None = (0.0, 0.0, 0.0),
    samples: int = 6,
    speed_polygon: str = "octagon",
    max_grow: int = 2,
    yaw_weight: float = 1.0,
    warm: SmoothWarm | None = None,
    osqp_settings: Mapping[str, Any] | None = None,
) -> SmoothResult:
    """Smooth a grid route into a C2 piecewise polynomial with one OSQP solve.

    Parameters
    ----------
    grid : Grid
        The occupancy grid the route was planned on.
    route : sequence of int
        Vertices, one per step ``k`` at time ``k * dt`` (row 0 the start, waits explicit).
    dt : float
        Step duration [s]; every piece lasts ``dt``.
    z : float or sequence of float
        Altitude [m]: one value, or one per step.
    yaw : sequence of float, optional
        Heading per step [rad] (e.g. towards the assigned actor); unwrapped, then
        smoothed as a fourth axis. Omitted, the spline has ``D = 3``.
    max_speed, max_accel : float
        Bounds on the norm of velocity [m/s] and acceleration [m/s^2], enforced at the
        sample points by linear constraints that describe a polygon *inside* the disc
        (conservative): see ``speed_polygon``. When ``z`` is constant the disc is the
        horizontal one of radius ``max`` (the z-rate is then zero at the optimum and
        bounded by ``max / sqrt(2)``); when ``z`` moves, the horizontal radius is
        ``max * sqrt(2/3)`` and ``|z-rate| <= max / sqrt(3)``, so the 3D norm holds.
    altitude : (float, float)
        Allowed altitude band ``(low, high)`` [m].
    radius : float
        Drone radius [m]; corridor boxes are shrunk by it.
    degree : int, optional
        Polynomial degree (5 to 9; 7 matches the Crazyswarm export).
    objective : {"jerk", "snap"}, optional
        Derivative whose squared integral is minimised. Continuity is C2 for jerk
        and C3 for snap (needs ``degree >= 7``).
    waypoint_tol : float, optional
        Half-width [m] of the box around each cell centre that the trajectory must pass
        through at its step time; 0 is an equality.
    yaw_tol : float, optional
        The same for yaw [rad].
    max_yaw_rate : float, optional
        Bound on ``|d yaw / dt|`` [rad/s] at the samples.
    start_velocity, start_accel : sequence of float, optional
        Initial velocity [m/s] and acceleration [m/s^2] (x, y, z[, yaw]); zero by default;
        the online loop passes the state of the trajectory being flown.
    end_velocity, end_accel : sequence of float or None, optional
        Final velocity and acceleration; zero by default (the drone can stop at the end
        of the horizon, which keeps a receding-horizon plan safe if the next re-plan
        fails); None leaves them free.
    samples : int, optional
        Points per piece (both ends included) where corridor, altitude, speed and
        acceleration are enforced; between samples they may be exceeded slightly.
    speed_polygon : {"octagon", "box"}, optional
        ``"box"``: per axis ``|x|, |y| <= radius / sqrt(2)`` (71 % of the bound along an
        axis). ``"octagon"`` (default): also the diagonal faces, allowing 92 % of the
        bound along an axis — grid routes move along the axes, so this is what makes
        ``cell_size / dt`` close to ``max_speed`` feasible. Two more rows per sample.
    max_grow : int, optional
        Cells a corridor box may grow per side (see :func:`safe_boxes`).
    yaw_weight : float, optional
        Weight of the yaw term in the objective [m^2/rad^2].
    warm : SmoothWarm, optional
        ``result.warm`` of an earlier call (possibly ``.shifted(steps)``). With the same
        structure the OSQP workspace is reused (bounds updated, no refactorisation) and
        warm-started; otherwise it is ignored.
    osqp_settings : mapping, optional
        Overrides of the OSQP settings (defaults: eps 1e-4, rho 0.01, polishing on,
        4000 iterations, silent). The online loop should add ``time_limit`` [s]:
        near-infeasible problems can take thousands of iterations.

    Returns
    -------
    SmoothResult
        Spline, status and statistics. A failed solve (infeasible, iteration limit) is a
        status with ``spline=None`` where unusable, never an exception.

    Raises
    ------
    SceneError
        If an argument is invalid (route, sizes, bounds, tolerances).
    BackendError
        If OSQP itself fails (bad data, setup error).

    Examples
    --------
    >>> g = Grid.from_rows(["...."])
    >>> res = smooth_route(g, [0, 1, 2, 3], 1.0, z=3.0, max_speed=3.0, max_accel=6.0,
    ...                    altitude=(2.0, 6.0), radius=0.2)
    >>> res.status, res.spline.dims, res.spline.pieces
    ('solved', 3, 3)
    >>> bool(abs(res.spline(2.0)[0] - 2.5) < 1e-6)
    True
    """
    t_start = time.perf_counter()
    try:
        import osqp  # type: ignore[import-untyped]
    except ImportError as exc:  # pragma: no cover - osqp is a dependency
        raise BackendError(f"osqp is not installed ({exc})") from None

    if objective not in _ORDER:
        raise SceneError(f"objective must be 'jerk' or 'snap', got {objective!r}")
    r = _ORDER[objective]
    cont = r - 1
    if not (isinstance(degree, (int, np.integer)) and 2 * r - 1 <= degree <= 9):
        raise SceneError(
            f"degree must be an integer in [{2 * r - 1}, 9] for {objective}, got {degree!r}"
        )
    if not (dt > 0 and math.isfinite(dt)):
        raise SceneError(f"dt must be a positive number of seconds, got {dt!r}")
    for name, val in (("max_speed", max_speed), ("max_accel", max_accel)):
        if not (val > 0 and math.isfinite(val)):
            raise SceneError(f"{name} must be positive and finite, got {val!r}")
    lo_z, hi_z = (float(a) for a in altitude)
    if not lo_z <= hi_z:
        raise SceneError(f"altitude must be (low, high) with low <= high, got {altitude!r}")
    if not (waypoint_tol >= 0 and yaw_tol >= 0):
        raise SceneError(
            f"waypoint_tol and yaw_tol must be >= 0, got {waypoint_tol!r}, {yaw_tol!r}"
        )
    if speed_polygon not in ("octagon", "box"):
        raise SceneError(f"speed_polygon must be 'octagon' or 'box', got {speed_polygon!r}")
    octagon = speed_polygon == "octagon"
    if not (isinstance(samples, (int, np.integer)) and samples >= 2):
        raise SceneError(f"samples must be an integer >= 2, got {samples!r}")
    boxes = safe_boxes(grid, route, radius, max_grow=max_grow)
    verts = [int(v) for v in route]
    steps = len(verts)
    pieces = steps - 1
    zz = (
        np.broadcast_to(np.asarray(z, dtype=float), (steps,))
        if np.ndim(z) == 0
        else (np.asarray(z, dtype=float))
    )
    if zz.shape != (steps,) or not np.all(np.isfinite(zz)):
        raise SceneError(f"z must be a scalar or {steps} finite altitudes, got shape {np.shape(z)}")
    if np.any(zz < lo_z) or np.any(zz > hi_z):
        raise SceneError(
            f"z must lie in the altitude band {altitude!r}, got [{zz.min():g}, {zz.max():g}]"
        )
    dims = 3
    if yaw is not None:
        yy = np.asarray(yaw, dtype=float)
        if yy.shape != (steps,) or not np.all(np.isfinite(yy)):
            raise SceneError(f"yaw must have {steps} finite angles [rad], got shape {yy.shape}")
        yy = np.unwrap(yy)
        dims = 4
    if max_yaw_rate is not None and (dims != 4 or not max_yaw_rate > 0):
        raise SceneError(f"max_yaw_rate needs a yaw track and must be > 0, got {max_yaw_rate!r}")

    key = (
        pieces,
        dims,
        int(degree),
        r,
        int(samples),
        float(dt),
        end_velocity is None,
        end_accel is None,
        float(yaw_weight),
        max_yaw_rate is not None,
        octagon,
    )
    if warm is not None and warm.key == key:
        st = warm.solver.structure
    else:
        warm = None
        st = _structure(
            pieces,
            dims,
            int(degree),
            r,
            cont,
            int(samples),
            float(dt),
            (end_velocity is None, end_accel is None),
            float(yaw_weight),
            max_yaw_rate is not None,
            octagon,
        )

    # ---------------------------------------------------------------- bounds
    centers = np.array([grid.center(v) for v in verts])  # (K+1, 2)
    wp = np.column_stack([centers, zz] + ([yy] if dims == 4 else []))  # (K+1, D)
    tol = np.array([waypoint_tol] * 3 + ([yaw_tol] if dims == 4 else []))
    lo = np.empty(st.A.shape[0])
    hi = np.empty(st.A.shape[0])

    def put(name: str, low: np.ndarray | float, high: np.ndarray | float) -> None:
        lo[st.blocks[name]] = low
        hi[st.blocks[name]] = high

    put("wp", (wp[:-1] - tol).ravel(), (wp[:-1] + tol).ravel())
    put("wp_end", wp[-1] - tol, wp[-1] + tol)
    if "cont" in st.blocks:
        put("cont", 0.0, 0.0)
    bounds = {
        "start1": start_velocity,
        "start2": start_accel,
        "end1": end_velocity,
        "end2": end_accel,
    }
    for name, given in bounds.items():
        if name in st.blocks:
            v = _vec3(given, name.replace("1", "_velocity").replace("2", "_accel"), dims)
            put(name, v, v)
    box_lo = np.array([b[0] for b in boxes])  # (P, 2)
    box_hi = np.array([b[1] for b in boxes])
    plo = np.column_stack([box_lo, np.full(pieces, lo_z)])  # (P, 3)
    phi = np.column_stack([box_hi, np.full(pieces, hi_z)])
    put("pos", np.repeat(plo.ravel(), samples), np.repeat(phi.ravel(), samples))
    # Inner polygon of the horizontal disc of radius rho, and |z-rate| <= zb, so that
    # rho**2 + zb**2 <= bound**2 when z moves. Box: |x|, |y| <= rho / sqrt(2).
    # Octagon: |x|, |y| <= rho cos(pi/8) and |x +- y| <= sqrt(2) rho cos(pi/8).
    z_moves = bool(np.ptp(zz) > 0)
    for name, bound in (("vel", float(max_speed)), ("acc", float(max_accel))):
        rho = bound * math.sqrt(2.0 / 3.0) if z_moves else bound
        zb = bound / math.sqrt(3.0) if z_moves else rho / math.sqrt(2.0)
        axis = rho * math.cos(math.pi / 8) if octagon else rho / math.sqrt(2.0)
        b = np.tile([axis, axis, zb], (pieces, 1))
        if name == "vel" and max_yaw_rate is not None:
            b = np.column_stack([b, np.full(pieces, max_yaw_rate)])
        b = np.repeat(b.ravel(), samples)
        put(name, -b, b)
        if octagon:
            d = math.sqrt(2.0) * rho * math.cos(math.pi / 8)
            put(name + "_diag", -d, d)

    # ---------------------------------------------------------------- solve
    settings = dict(_DEFAULT_SETTINGS)
    if osqp_settings:
        settings.update(osqp_settings)
    try:
        if warm is not None:
            prob = warm.solver
            prob.update(l=lo, u=hi)
            if warm.y is not None:
                prob.warm_start(x=np.asarray(warm.x), y=np.asarray(warm.y))
            else:
                prob.warm_start(x=np.asarray(warm.x))
        else:
            prob = osqp.OSQP()
            prob.setup(st.P, np.zeros(st.n_vars), st.A, lo, hi, **settings)
            prob.structure = st  # kept with the workspace for the next call
    except Exception as exc:
        raise BackendError(f"OSQP setup failed: {exc!r}") from exc
    t_setup = time.perf_counter()
    try:
        res = prob.solve(raise_error=False)
    except Exception as exc:
        raise BackendError(f"OSQP solve failed: {exc!r}") from exc
    t_solve = time.perf_counter()

    status = str(res.info.status).replace(" ", "_")
    x = None if res.x is None else np.asarray(res.x, dtype=float)
    # An unconverged iterate (iteration or time limit) may break the corridor: never
    # hand it out as a trajectory.
    usable = (
        status in ("solved", "solved_inaccurate") and x is not None and bool(np.all(np.isfinite(x)))
    )
    spline = None
    objective_val = math.nan
    new_warm = None
    if usable and x is not None:
        c = x.reshape(pieces, dims, int(degree) + 1) @ _bernstein(int(degree)).T
        c = c / dt ** np.arange(int(degree) + 1)
        spline = PiecewisePolynomial(breaks=dt * np.arange(steps), coeffs=c)
        objective_val = float(0.5 * x @ (st.P @ x + st.P.T @ x - st.P.diagonal() * x))
        new_warm = SmoothWarm(key=key, x=_ro(x), y=_ro(res.y), solver=prob)
    return SmoothResult(
        spline=spline,
        status=status,
        objective=objective_val,
        setup_time_s=t_setup - t_start,
        solve_time_s=t_solve - t_setup,
        iterations=int(res.info.iter),
        warm=new_warm,
        boxes=tuple(boxes),
    )
