"""Offline smoothing of one grid route with the online loop's own tracking QP.

:func:`smooth_route` runs what the loop's continuous stage
(:class:`filmplan.smooth.stage.FlightStage`) runs for a drone's first QP attempt, for a
route given by hand: the reference is the route's cell centres on their step schedule,
the boxes are the stage's per-sample corridor boxes (:meth:`FlightStage.reference`:
free boxes along the route pulled straight and retimed), and one
:func:`filmplan.smooth.track.track_reference` solve fits the spline from the given start
state to rest at the end. There are no other drones and no actors (no half-planes) and
no certificate; ``flyable`` reports the stage's dense dynamics check.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from filmplan.collision import ObstacleWorld
from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.smooth.corridors import check_route
from filmplan.smooth.stage import (
    QP_ACCEL,
    QP_SPEED,
    QP_YAW_RATE,
    SAMPLES,
    TRACK_WEIGHT,
    FlightStage,
    dynamics_ok,
)
from filmplan.smooth.track import FlightBounds, TrackingWorkspace, sample_points, track_reference
from filmplan.spline import PiecewisePolynomial

__all__ = ["SmoothResult", "smooth_route"]


@dataclass(frozen=True, slots=True, kw_only=True)
class SmoothResult:
    """Result of :func:`smooth_route`.

    Parameters
    ----------
    spline : PiecewisePolynomial or None
        ``D = 4`` (x, y, z [m], yaw [rad], unwrapped) over ``[0, K dt]``, breaks at the
        step times; None unless OSQP solved the QP (infeasible, or the iteration limit).
    status : str
        OSQP's status, spaces as underscores (``"solved"``, ``"primal_infeasible"``, ...).
    iterations : int
        ADMM iterations.
    setup_time_s, solve_time_s : float
        Wall time to build (or update) and to solve the QP [s].
    flyable : bool
        Whether the spline passes the stage's dense check (:func:`dynamics_ok`: speed and
        acceleration norms within the bounds, altitude in the band); the QP bounds them
        only at its samples, with a margin.
    reference : numpy.ndarray
        ``(K, S, 4)`` what the QP tracked at the sample times ``(k + j / S) dt``.
    box_lo, box_hi : numpy.ndarray
        ``(K, S, 2)`` the samples' corridor boxes [m] (free space, shrunk by the radius).
    workspace : TrackingWorkspace
        The QP workspace; pass it back as ``workspace=`` to reuse its factorisation.
    """

    spline: PiecewisePolynomial | None
    status: str
    iterations: int
    setup_time_s: float
    solve_time_s: float
    flyable: bool
    reference: np.ndarray = field(repr=False, compare=False)
    box_lo: np.ndarray = field(repr=False, compare=False)
    box_hi: np.ndarray = field(repr=False, compare=False)
    workspace: TrackingWorkspace = field(repr=False, compare=False)

    @property
    def solved(self) -> bool:
        """Whether OSQP reports ``solved``."""
        return self.status == "solved"


def _per_step(value: float | Sequence[float] | None, steps: int, name: str) -> np.ndarray:
    arr = np.asarray(0.0 if value is None else value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(steps, float(arr))
    if arr.shape != (steps,) or not np.all(np.isfinite(arr)):
        raise SceneError(f"{name} must be a scalar or {steps} finite values, got {value!r}")
    return arr


def _start(value: Sequence[float], name: str) -> np.ndarray:
    vv = np.asarray(value, dtype=float).ravel()
    if vv.size not in (3, 4) or not np.all(np.isfinite(vv)):
        raise SceneError(f"{name} must be 3 or 4 finite values, got {value!r}")
    out = np.zeros(4)
    out[: vv.size] = vv
    return out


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
    max_yaw_rate: float | None = None,
    start_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    start_accel: Sequence[float] = (0.0, 0.0, 0.0),
    track_weight: float = TRACK_WEIGHT,
    samples: int = SAMPLES,
    workspace: TrackingWorkspace | None = None,
) -> SmoothResult:
    """Smooth a grid route into a C3 spline with the online loop's tracking QP.

    The spline starts at the first cell's centre with ``start_velocity`` and
    ``start_accel``, tracks the cell centres on their step schedule (least squares with
    ``track_weight`` plus the jerk integral: it passes *near* them, lagging where the
    schedule is faster than the bounds allow), stays inside the stage's corridor boxes
    and the altitude band, bounds speed and acceleration at its samples (at the
    stage's shares ``QP_SPEED``, ``QP_ACCEL``, ``QP_YAW_RATE`` of the bounds) and ends at rest.

    Parameters
    ----------
    grid : Grid
        The occupancy grid the route was planned on.
    route : sequence of int
        Vertices, one per step ``k`` at time ``k * dt`` (row 0 the start, waits explicit).
    dt : float
        Step duration [s]; one piece per step.
    z : float or sequence of float
        Altitude to track [m]: one value, or one per step.
    yaw : sequence of float, optional
        Heading per step [rad], tracked (unwrapped); omitted, held at 0.
    max_speed, max_accel : float
        Bounds on the norms of velocity [m/s] and acceleration [m/s^2].
    altitude : (float, float)
        Allowed altitude band ``(low, high)`` [m].
    radius : float
        Drone radius [m]; the corridor boxes are shrunk by it (and a 2 cm margin).
    max_yaw_rate : float, optional
        Bound on ``|d yaw / dt|`` [rad/s]; unbounded when omitted.
    start_velocity, start_accel : sequence of float, optional
        Initial velocity [m/s] and acceleration [m/s^2] (x, y, z[, yaw]); zero by default.
    track_weight : float, optional
        Weight of the tracking term [1/s^6] (the loop's by default).
    samples : int, optional
        QP samples per piece (the loop's by default).
    workspace : TrackingWorkspace, optional
        An earlier result's ``workspace``: reused (bounds updated, warm start) when the
        QP has the same pattern.

    Returns
    -------
    SmoothResult
        A failed solve is a status with ``spline=None``, never an exception.

    Raises
    ------
    SceneError
        If an argument is invalid (route, sizes, bounds).

    Notes
    -----
    The loop's QP: a degree-5 minimum-jerk B-spline that tracks (does not interpolate)
    the centres, ends at rest, bounds speed by an octagon, with the loop's settings.

    Examples
    --------
    >>> g = Grid.from_rows(["....."])
    >>> res = smooth_route(g, [0, 1, 2, 3, 3, 3], 1.0, z=3.0, max_speed=3.0, max_accel=6.0,
    ...                    altitude=(2.0, 6.0), radius=0.2)
    >>> res.status, res.flyable, res.spline.dims, res.spline.pieces
    ('solved', True, 4, 5)
    >>> bool(np.allclose(res.spline(5.0)[:3], [3.5, 0.5, 3.0], atol=0.1))
    True
    """
    verts = check_route(grid, route)
    if not (dt > 0 and math.isfinite(dt)):
        raise SceneError(f"dt must be a positive number of seconds, got {dt!r}")
    for name, val in (("max_speed", max_speed), ("max_accel", max_accel)):
        if not (val > 0 and math.isfinite(val)):
            raise SceneError(f"{name} must be positive and finite, got {val!r}")
    lo_z, hi_z = (float(a) for a in altitude)
    if not lo_z <= hi_z:
        raise SceneError(f"altitude must be (low, high) with low <= high, got {altitude!r}")
    if not (0.0 <= radius < 0.5 * grid.cell_size):
        raise SceneError(f"radius must be in [0, cell_size/2), got {radius!r}")
    if max_yaw_rate is not None and not max_yaw_rate > 0:
        raise SceneError(f"max_yaw_rate must be > 0, got {max_yaw_rate!r}")
    if not (isinstance(samples, (int, np.integer)) and samples >= 1):
        raise SceneError(f"samples must be an integer >= 1, got {samples!r}")
    steps = len(verts)
    zz = _per_step(z, steps, "z")
    if np.any(zz < lo_z) or np.any(zz > hi_z):
        raise SceneError(f"z must lie in the altitude band {altitude!r}, got {z!r}")
    yy = np.unwrap(_per_step(yaw, steps, "yaw"))

    stage = FlightStage(
        grid=grid,
        world=ObstacleWorld.from_grid(grid),
        radius=float(radius),
        max_speed=float(max_speed),
        max_accel=float(max_accel),
        altitude=(lo_z, hi_z),
        max_yaw_rate=math.inf if max_yaw_rate is None else float(max_yaw_rate),
        dt=float(dt),
        refine="repair",  # offline: no latency to keep, so the last attempt is kept
    )
    pts = np.array([grid.center(v) for v in verts], dtype=float)
    step_t = dt * np.arange(steps)
    ts = dt * (np.arange(steps - 1)[:, None] + sample_points(int(samples))[None, :])
    state = np.zeros((3, 4))
    state[0] = [pts[0, 0], pts[0, 1], zz[0], yy[0]]
    state[1] = _start(start_velocity, "start_velocity")
    state[2] = _start(start_accel, "start_accel")
    track_xy, lo, hi = stage.reference(pts, step_t, ts, state)
    ref = np.concatenate(
        [track_xy, np.interp(ts, step_t, zz)[..., None], np.interp(ts, step_t, yy)[..., None]],
        axis=-1,
    )
    ws = workspace if workspace is not None else TrackingWorkspace()
    res = track_reference(
        0.0,
        float(dt),
        ref,
        lo,
        hi,
        state,
        bounds=FlightBounds((lo_z, hi_z), max_speed, max_accel, stage.max_yaw_rate).scaled(
            QP_SPEED, QP_ACCEL, QP_YAW_RATE
        ),
        track_weight=float(track_weight),
        workspace=ws,
    )
    flyable = res.spline is not None and dynamics_ok(res.spline, max_speed, max_accel, altitude)
    return SmoothResult(
        spline=res.spline,
        status=res.status,
        iterations=res.iterations,
        setup_time_s=res.setup_time_s,
        solve_time_s=res.solve_time_s,
        flyable=flyable,
        reference=ref,
        box_lo=lo,
        box_hi=hi,
        workspace=ws,
    )
