"""Resource limits: planning time and peak memory estimated from a scene's sizes, up front.

A scene whose size would take hours or tens of GB (a 100,000 x 100,000 map, 10,000
actors, a step of a microsecond, a shot of 10^9 s) is refused at load, before anything
is built, with the estimate in the message. The estimate is a sum of terms, each a
count taken from the scene (map cells, drones, actors, steps, re-plans, horizon steps,
lattice points, samples) times a per-unit cost measured on the project's 2-core machine
and fitted by ``benchmarks/limits_calibration.py`` (its table, estimate against measured,
is ``results/limits/calibration.md``). The estimate is arithmetic on a dozen numbers: it
costs microseconds and imports nothing heavy.

The limits are documented in ``docs/limits.md`` and can be overridden: ``planner.limits``
in the scene, or ``filmplan plan --max-memory-gb / --max-time-s / --no-limits``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DEFAULT_MAX_MEMORY_GB",
    "DEFAULT_MAX_TIME_S",
    "Limits",
    "Sizes",
    "Estimate",
    "TIME_TERMS",
    "TIME_COEFFICIENTS",
    "MEMORY_TERMS",
    "MEMORY_COEFFICIENTS",
    "scene_sizes",
    "scene_sizes_of",
    "estimate",
    "estimate_scene",
    "estimate_map",
    "check_limits",
]

#: Default bound on the estimated peak memory of loading and planning a scene [GB].
DEFAULT_MAX_MEMORY_GB = 8.0
#: Default bound on the estimated time of loading and planning a scene [s] (one hour).
DEFAULT_MAX_TIME_S = 3600.0
#: Sample period of plan.json [s] (``filmplan.simulate.SAMPLE_DT``; not imported, to
#: keep this module light).
_SAMPLE_DT = 0.1
#: Largest count used in the arithmetic: beyond it every estimate is absurd anyway, and
#: floats stay finite.
_HUGE = 1e150


@dataclass(frozen=True, slots=True, kw_only=True)
class Limits:
    """Bounds on the estimated cost of a scene; None lifts one.

    Parameters
    ----------
    max_memory_gb : float or None
        Largest estimated peak memory (resident set) of loading and planning [GB, 1e9
        bytes].
    max_time_s : float or None
        Largest estimated wall time of loading and planning [s].
    """

    max_memory_gb: float | None = DEFAULT_MAX_MEMORY_GB
    max_time_s: float | None = DEFAULT_MAX_TIME_S


@dataclass(frozen=True, slots=True, kw_only=True)
class Sizes:
    """The counts the estimate is made of (floats: they may be astronomically large).

    Parameters
    ----------
    cells, free_cells, blocked_cells : float
        Map cells, all / free / blocked.
    drones, actors : float
        Number of drones ``m`` and actors ``n``.
    steps : float
        Steps of the shot, ``K = duration / dt``.
    horizon_steps : float
        Steps of one planning horizon, ``H = horizon / dt``.
    replans : float
        Re-plans, ``P = ceil(K / (replan_every / dt))``.
    future_samples : float
        Future samples per viewpoint quality, ``S = max(1, round(horizon / replan_every))``.
    lattice : float
        Lattice points per actor and re-plan, ``L = yaw_bins x tilts x distances``.
    viewpoints : float
        Expected viewpoints surviving per actor and re-plan (lattice points in the
        altitude band and the camera's range ring, at most one per free cell).
    pairs : float
        Drone-viewpoint pairs of one assignment (its binary variables), ``m n V``.
    samples : float
        Samples of plan.json, ``T = duration / 0.1 s``.
    """

    cells: float
    free_cells: float
    blocked_cells: float
    drones: float
    actors: float
    steps: float
    horizon_steps: float
    replans: float
    future_samples: float
    lattice: float
    viewpoints: float
    pairs: float
    samples: float

    def describe(self) -> str:
        """The sizes a message quotes."""
        return (
            f"{_n(self.cells)} map cells, {_n(self.drones)} drones, {_n(self.actors)} actors, "
            f"{_n(self.steps)} steps, {_n(self.replans)} re-plans of {_n(self.horizon_steps)} "
            f"horizon steps, {_n(self.lattice)} lattice points"
        )


def _n(x: float) -> str:
    return f"{x:.0f}" if x < 1e6 else f"{x:.2g}"


# Each term: (name, what it pays for, feature of the sizes). Its cost per unit of the
# feature is in TIME_COEFFICIENTS / MEMORY_COEFFICIENTS.
_Feature = Any  # Callable[[Sizes], float]

#: Time terms: name, what it is, the count it scales with.
TIME_TERMS: tuple[tuple[str, str, _Feature], ...] = (
    ("start", "imports and first solver calls", lambda s: 1.0),
    ("grid", "the clearance mask and obstacle worlds per free cell", lambda s: s.free_cells),
    (
        "clearance",
        "the clearance mask's scan of the blocked cells per free cell",
        lambda s: s.free_cells * s.blocked_cells,
    ),
    (
        "distance maps",
        "a breadth-first search per drone and re-plan",
        lambda s: s.replans * s.drones * s.free_cells,
    ),
    (
        "viewpoints",
        "lattice filtering and sight lines per actor and re-plan",
        lambda s: s.replans * s.actors * (s.lattice + 20.0 * s.viewpoints * s.future_samples),
    ),
    (
        "assignment",
        "the integer program per re-plan (its drone-viewpoint pairs)",
        lambda s: s.replans * (500.0 + s.pairs),
    ),
    (
        "actor blocks",
        "cells the actors block over each horizon",
        lambda s: s.replans * s.horizon_steps * (s.actors + 0.004 * s.cells),
    ),
    (
        "routes",
        "the route search per drone and re-plan",
        lambda s: s.replans * s.drones * (s.cells + 100.0 * s.horizon_steps),
    ),
    (
        "flights",
        "the smoothing QPs per drone and re-plan",
        lambda s: s.replans * s.drones * s.horizon_steps * (1.0 + s.horizon_steps / 100.0),
    ),
    (
        "collision checks",
        "FCL checks of each flight against the blocked cells",
        lambda s: s.replans * s.drones * s.blocked_cells,
    ),
    (
        "metrics",
        "sampling and checking the shot at 10 Hz",
        lambda s: s.samples * s.drones * (1.0 + 0.05 * s.actors + 0.03 * s.drones),
    ),
)

#: Seconds per unit of each time term, fitted by ``benchmarks/limits_calibration.py
#: --fit`` (non-negative least squares on relative errors, stage by stage).
TIME_COEFFICIENTS: dict[str, float] = {
    "start": 1.99,
    "grid": 7.63e-05,
    "clearance": 7.02e-09,
    "distance maps": 1.01e-06,
    "viewpoints": 8.29e-06,
    "assignment": 0.000109,
    "actor blocks": 7.56e-05,
    "routes": 5.5e-06,
    "flights": 0.00129,
    "collision checks": 2.92e-05,
    "metrics": 9.61e-05,
}

#: Memory terms: name, what it is, the count it scales with.
MEMORY_TERMS: tuple[tuple[str, str, _Feature], ...] = (
    ("start", "interpreter, numpy, scipy, cvxpy, HiGHS, OSQP, FCL", lambda s: 1.0),
    ("grid", "the grid, its clearance and obstacle world per cell", lambda s: s.cells),
    (
        "distance maps",
        "distance maps and route-search tables per drone and cell",
        lambda s: s.drones * s.cells,
    ),
    ("assignment", "one re-plan's integer program per drone-viewpoint pair", lambda s: s.pairs),
    ("lattice", "the lattice of candidate viewpoints (its 6 float64 columns)", lambda s: s.lattice),
    (
        "horizon",
        "one re-plan's smoothing problems per drone and horizon step",
        lambda s: s.horizon_steps * s.drones,
    ),
    (
        "actor blocks",
        "the cells each actor blocks at each horizon step",
        lambda s: s.horizon_steps * s.actors,
    ),
    (
        "shot",
        "routes, flown splines and their dense checks per drone and step",
        lambda s: s.drones * s.steps,
    ),
    (
        "samples",
        "plan.json's samples and the metrics' arrays",
        lambda s: s.samples * (s.drones + s.actors),
    ),
)

#: Bytes per unit of each memory term: ``start``, ``grid``, ``distance maps``,
#: ``assignment`` and ``horizon`` fitted by ``benchmarks/limits_calibration.py --fit``;
#: ``lattice``, ``actor blocks``, ``shot`` and ``samples`` from the arrays they hold
#: (their cost hardly shows in runs short enough to calibrate on): the lattice's 6
#: float64 columns and loop temporaries; the vertices and edges an actor blocks at a
#: step (about 9 cells, in frozensets); 24 dense samples a step of velocity,
#: acceleration and jerk (3 x 3 x 8 bytes each) for the dynamics check plus the flown
#: spline pieces; and per sample and drone or actor the sample rows, the metrics'
#: temporaries and plan.json's lists.
MEMORY_COEFFICIENTS: dict[str, float] = {
    "start": 1.24e08,
    "grid": 1.07e03,
    "distance maps": 490,
    "assignment": 2.14e03,
    "lattice": 100,
    "horizon": 6.76e04,
    "actor blocks": 1e03,
    "shot": 2e03,
    "samples": 300,
}


@dataclass(frozen=True, slots=True, kw_only=True)
class Estimate:
    """Estimated cost of loading and planning a scene.

    Parameters
    ----------
    sizes : Sizes
    time_s : float
        Estimated wall time [s].
    memory_bytes : float
        Estimated peak resident memory [bytes].
    time_parts, memory_parts : tuple of (str, float)
        Each term's share [s] / [bytes], largest first.
    """

    sizes: Sizes
    time_s: float
    memory_bytes: float
    time_parts: tuple[tuple[str, float], ...]
    memory_parts: tuple[tuple[str, float], ...]


def _f(x: float) -> float:
    """A count as a finite float (integers of any size are accepted)."""
    try:
        v = float(x)
    except OverflowError:
        return _HUGE
    return min(max(v, 0.0), _HUGE) if math.isfinite(v) else _HUGE


def estimate(sizes: Sizes) -> Estimate:
    """The cost of a scene of these sizes.

    Examples
    --------
    >>> e = estimate(scene_sizes_of(cells=576, drones=4, actors=3))
    >>> 1 < e.time_s < 60 and 1e8 < e.memory_bytes < 1e9
    True
    """

    def parts(
        terms: tuple[tuple[str, str, _Feature], ...], coef: dict[str, float]
    ) -> list[tuple[str, float]]:
        return sorted(
            ((name, min(_f(feature(sizes)) * coef[name], _HUGE)) for name, _, feature in terms),
            key=lambda p: -p[1],
        )

    tp, mp = parts(TIME_TERMS, TIME_COEFFICIENTS), parts(MEMORY_TERMS, MEMORY_COEFFICIENTS)
    return Estimate(
        sizes=sizes,
        time_s=min(sum(v for _, v in tp), _HUGE),
        memory_bytes=min(sum(v for _, v in mp), _HUGE),
        time_parts=tuple(tp),
        memory_parts=tuple(mp),
    )


def scene_sizes_of(
    *,
    cells: float,
    free_cells: float | None = None,
    drones: float = 1,
    actors: float = 1,
    dt: float = 0.5,
    horizon: float = 10.0,
    replan_every: float = 2.0,
    duration: float = 30.0,
    cell_size: float = 1.0,
    yaw_bins: float = 16,
    tilt_deg: tuple[float, ...] = (10.0, 25.0, 40.0, 55.0, 70.0, 85.0),
    distances: tuple[float, ...] = (1.5, 3.0, 4.5, 6.0, 7.5, 9.0),
    altitude: tuple[float, float] = (2.0, 6.0),
    camera_range: tuple[float, float] = (1.0, 8.0),
) -> Sizes:
    """:class:`Sizes` from a scene's numbers (the defaults of ``docs/formats/scene.md``).

    Parameters
    ----------
    cells, free_cells : float
        Map cells, all and free (default: all free).
    drones, actors : float
        How many of each.
    dt, horizon, replan_every, duration : float
        The scene's ``time`` [s].
    cell_size : float
        Cell side [m].
    yaw_bins, tilt_deg, distances : optional
        The lattice (``viewpoints``) [-, deg, m].
    altitude : (float, float)
        The drones' altitude band [m].
    camera_range : (float, float)
        ``camera.min_range``, ``camera.max_range`` [m].
    """
    c = _f(cells)
    free = c if free_cells is None else _f(free_cells)
    m, n = _f(drones), _f(actors)
    steps = _f(math.ceil(_f(duration / dt) - 1e-9))
    h = _f(round(_f(horizon / dt)))
    r = max(1.0, _f(round(_f(replan_every / dt))))
    replans = _f(math.ceil(steps / r)) if steps < _HUGE else _HUGE
    future = max(1.0, _f(round(horizon / replan_every)))
    points = _f(yaw_bins) * len(tilt_deg) * len(distances)
    vp = _viewpoints(c, free, cell_size, yaw_bins, tilt_deg, distances, altitude, camera_range)
    return Sizes(
        cells=c,
        free_cells=free,
        blocked_cells=max(c - free, 0.0),
        drones=m,
        actors=n,
        steps=steps,
        horizon_steps=h,
        replans=replans,
        future_samples=future,
        lattice=_f(points),
        viewpoints=vp,
        pairs=_f(m * n * vp),
        samples=_f(duration / _SAMPLE_DT) + 1.0,
    )


#: Share of the lattice's distinct cells that survive the viewpoint filters (blocked and
#: outside cells aside): fitted by benchmarks/limits_calibration.py.
_VIEWPOINT_SHARE = 0.75


def _viewpoints(
    cells: float,
    free: float,
    cell_size: float,
    yaw_bins: float,
    tilt_deg: tuple[float, ...],
    distances: tuple[float, ...],
    altitude: tuple[float, float],
    camera_range: tuple[float, float],
) -> float:
    """Expected surviving viewpoints per actor and re-plan.

    The lattice points in the altitude band and the camera's range make rings around
    the actor, one per horizontal distance ``h`` (distances less than half a cell apart
    share their cells); a ring holds ``min(yaw_bins, 2 pi h / cell)`` distinct cells. The
    sum, at most the cells of the range annulus and of the map, times the free share of
    the map and :data:`_VIEWPOINT_SHARE`.
    """
    lo, hi = altitude
    r_min, r_max = camera_range
    if len(tilt_deg) * len(distances) > 4096:  # a lattice this long is refused on its size
        return min(_f(yaw_bins) * len(tilt_deg) * len(distances), cells)
    rings = sorted(
        d * math.cos(math.radians(t))
        for t in tilt_deg
        for d in distances
        if lo <= d * math.sin(math.radians(t)) <= hi
        and r_min <= d * math.cos(math.radians(t)) <= r_max
    )
    total, last = 0.0, -math.inf
    for h in rings:
        if h - last >= 0.5 * cell_size:
            total += min(_f(yaw_bins), 2.0 * math.pi * h / cell_size)
            last = h
    outer, inner = r_max + 0.5 * cell_size, max(r_min - 0.5 * cell_size, 0.0)
    annulus = math.pi * (outer * outer - inner * inner) / cell_size / cell_size
    share = free / cells if cells > 0 else 0.0
    return _f(min(total, annulus, cells) * share * _VIEWPOINT_SHARE)


def scene_sizes(scene: Any) -> Sizes:
    """:class:`Sizes` of a checked :class:`~filmplan.scene.Scene`."""
    g, tm, lat, cam = scene.grid, scene.time, scene.lattice, scene.camera
    cells = g.n_vertices
    return scene_sizes_of(
        cells=cells,
        free_cells=cells - int(g.blocked.sum()),
        drones=scene.drones.count,
        actors=len(scene.actors),
        dt=tm.dt,
        horizon=tm.horizon,
        replan_every=tm.replan_every,
        duration=tm.duration,
        cell_size=g.cell_size,
        yaw_bins=lat.yaw_bins,
        tilt_deg=lat.tilt_deg,
        distances=lat.distances,
        altitude=scene.drones.altitude,
        camera_range=(cam.min_range, cam.max_range),
    )


def estimate_scene(scene: Any) -> Estimate:
    """The estimated cost of loading and planning ``scene`` (a checked Scene)."""
    return estimate(scene_sizes(scene))


def estimate_map(width: float, height: float) -> Estimate:
    """The cost of a map alone (one drone, one actor, a one-step shot): checked before a
    map is built, so that a 100,000 x 100,000 map is refused without being allocated."""
    return estimate(
        scene_sizes_of(cells=_f(width) * _f(height), duration=0.5, horizon=0.5, replan_every=0.5)
    )


_TIME_KEY = "planner.limits.max_time_s"
_MEMORY_KEY = "planner.limits.max_memory_gb"


def check_limits(est: Estimate, limits: Limits, what: str | None = None) -> tuple[str, str] | None:
    """The broken limit as ``(key, rule)`` for a one-line message, or None.

    Parameters
    ----------
    est : Estimate
    limits : Limits
    what : str, optional
        What the estimate is of, for the message (default: the sizes of the scene).
    """
    about = what or est.sizes.describe()
    if limits.max_memory_gb is not None and est.memory_bytes > limits.max_memory_gb * 1e9:
        top, share = est.memory_parts[0]
        return (
            _MEMORY_KEY,
            f"exceeded: estimated peak memory {_gb(est.memory_bytes)} is above the limit "
            f"{limits.max_memory_gb:g} GB ({about}; most of it {top}: {_gb(share)}); make "
            f"the scene smaller or raise the limit ({_HOW})",
        )
    if limits.max_time_s is not None and est.time_s > limits.max_time_s:
        top, share = est.time_parts[0]
        return (
            _TIME_KEY,
            f"exceeded: estimated planning time {_duration(est.time_s)} is above the limit "
            f"{limits.max_time_s:g} s ({about}; most of it {top}: {_duration(share)}); make "
            f"the scene smaller or raise the limit ({_HOW})",
        )
    return None


_HOW = (
    "planner.limits in the scene, or filmplan plan --max-memory-gb, --max-time-s, "
    "--no-limits; docs/limits.md"
)


def _gb(b: float) -> str:
    return f"{b / 1e9:.3g} GB"


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.3g} s"
    for unit, size in (("years", 3.15576e7), ("days", 86400.0), ("h", 3600.0)):
        if s >= 2 * size:
            return f"{s:.3g} s ({s / size:.3g} {unit})"
    return f"{s:.3g} s ({s / 60:.3g} min)"
