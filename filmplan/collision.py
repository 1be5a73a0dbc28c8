"""Continuous collision certification of sampled drone trajectories (python-fcl).

This is the only module that imports :mod:`fcl` (STYLE.md). It works on plain numpy
sample arrays, so it does not depend on the spline type that produced them.

The obstacle world
    :meth:`ObstacleWorld.from_grid` merges the blocked cells of a :class:`~filmplan.grid.Grid`
    into few axis-aligned boxes (greedy maximal rectangles: runs along each row, runs of
    equal extent stacked across consecutive rows), extrudes them from ``z = 0`` to a
    given height, adds four thick walls outside the map border (the map edge is an
    obstacle) and optionally a ground slab below ``z = 0``, and registers all of them once
    in one fcl ``DynamicAABBTreeCollisionManager``.

What :func:`certify` checks, between consecutive samples and not only at them
    Every trajectory is taken as piecewise linear between its samples ``t_k``.

    - **Obstacles (fcl).** The volume swept by the drone sphere over ``[t_k, t_{k+1}]`` is
      exactly the capsule of the drone radius around the segment ``p_k p_{k+1}``; it is
      tested with fcl against the broadphase manager. A violation is a capsule (radius
      ``drone_radius + margin``) that collides; its time is the earliest contact, found by
      bisection on the capsule of the prefix ``p_k p(s)`` (collision of a prefix is
      monotone in ``s``).
    - **Drones and actors (analytic).** Two linearly moving points have linear relative
      motion ``d(s) = d0 + s (d1 - d0)``, so their closest approach over the interval is
      the exact minimiser ``s* = clip(-d0.e / e.e, 0, 1)``; an actor (a vertical capsule of
      its radius, top at its height, on the ground, moving linearly in ``x, y``) is a fixed
      vertical segment in the actor's frame, so drone-actor clearance is an exact
      segment-segment distance. Both are vectorised over every pair and interval. fcl is
      not used here on purpose: its continuous collision gives a time of first contact,
      not a minimum separation, needs a Python call per pair and interval
      (``O(m^2 T)`` calls) and its conservative advancement is iterative, whereas the
      closed form is exact and costs one numpy pass.

Speed: a conservative exact pre-filter
    A Python call into fcl costs ~30-50 us, so 100 calls per drone would miss the 2 ms
    budget. The distance from a point to an axis-aligned box is exact in numpy, and it is
    1-Lipschitz, so over a segment of length ``L`` whose ends are ``d_a`` and ``d_b`` from a
    box, every point is at least ``(d_a + d_b - L) / 2`` from it. Segments whose lower bound
    clears ``radius + margin`` against every box are certified without fcl; only the others
    (near an obstacle) go to fcl. This never skips a segment that could collide.

Tolerance
    fcl's distances are exact only to its GJK tolerance; a segment whose fcl clearance is
    below ``margin + FCL_TOLERANCE`` (0.5 mm) is a violation, so near-touches are
    reported rather than certified.

``min_obstacle_clearance``
    The minimum over all drones and segments of the fcl signed distance between the
    segment's capsule (drone radius) and the world (negative: penetration depth).
    Segments are sent to fcl in ascending order of their lower bound (above), starting
    below the exact clearance at the samples, until the next bound is not below the
    smallest fcl distance found: no skipped segment can hold the minimum, so the result
    is the exact segment minimum, not a sample minimum.

References
----------
J. Pan, S. Chitta, D. Manocha, "FCL: A general purpose library for collision and
proximity queries", ICRA 2012.
C. Ericson, *Real-Time Collision Detection*, Morgan Kaufmann 2005, sec. 5.1.9
(closest points of two segments).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import fcl  # type: ignore[import-untyped]
import numpy as np

from filmplan.errors import SceneError
from filmplan.grid import Grid

__all__ = [
    "FCL_TOLERANCE",
    "ObstacleWorld",
    "Certificate",
    "Violation",
    "certify",
    "merge_blocked_cells",
]

_EPS = 1e-12
#: fcl's GJK distances (libccd, capsule first) overestimated gaps by at most 7e-5 m
#: against exact point-box distances on dense samples (900 random segments), so a
#: segment counts as violating when its fcl clearance is below ``margin + FCL_TOLERANCE``:
#: the certificate errs on the safe side.
FCL_TOLERANCE = 5e-4


# --------------------------------------------------------------------------- world
def merge_blocked_cells(blocked: np.ndarray) -> tuple[tuple[int, int, int, int], ...]:
    """Cover the blocked cells with few disjoint cell rectangles.

    Greedy maximal rectangles: the blocked cells of each row are cut into maximal runs,
    and a run whose column extent equals that of a rectangle open in the row below
    extends it; any other run opens a new rectangle.

    Parameters
    ----------
    blocked : numpy.ndarray
        Boolean ``(height, width)`` array, ``blocked[j, i]`` is cell ``(i, j)``.

    Returns
    -------
    tuple of (i0, j0, i1, j1)
        Half-open cell ranges ``i0 <= i < i1``, ``j0 <= j < j1``; disjoint, and their union
        is exactly the blocked cells.

    Examples
    --------
    >>> merge_blocked_cells(np.array([[1, 0, 0], [1, 0, 0], [1, 1, 1]], dtype=bool))
    ((0, 0, 1, 2), (0, 2, 3, 3))
    """
    blocked = np.asarray(blocked, dtype=bool)
    done: list[tuple[int, int, int, int]] = []
    open_: dict[tuple[int, int], int] = {}  # (i0, i1) -> j0 of the rectangle open below
    for j, row in enumerate(blocked):
        padded = np.concatenate(([False], row, [False])).astype(np.int8)
        edges = np.flatnonzero(np.diff(padded))
        runs = list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))
        nxt: dict[tuple[int, int], int] = {}
        for run in runs:
            nxt[run] = open_.pop(run, j)
        for (i0, i1), j0 in open_.items():
            done.append((i0, j0, i1, j))
        open_ = nxt
    for (i0, i1), j0 in open_.items():
        done.append((i0, j0, i1, blocked.shape[0]))
    return tuple(sorted(done, key=lambda r: (r[1], r[0])))


def _box_object(lo: np.ndarray, hi: np.ndarray) -> Any:
    size = hi - lo
    return fcl.CollisionObject(
        fcl.Box(float(size[0]), float(size[1]), float(size[2])),
        fcl.Transform(0.5 * (lo + hi)),
    )


# eq=False: a world owns an fcl manager; two worlds are equal only if they are one.
@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ObstacleWorld:
    """Static obstacles as axis-aligned boxes in one fcl broadphase manager.

    Build with :meth:`from_grid`.

    Parameters
    ----------
    boxes : numpy.ndarray
        ``(B, 6)`` rows ``[xmin, ymin, zmin, xmax, ymax, zmax]`` [m] of every object in
        the manager: first the ``n_boxes`` merged obstacle boxes, then the walls and
        ground. Read-only.
    n_boxes : int
        Number of merged obstacle boxes (walls and ground not counted).
    extent : tuple of float
        ``(width, height)`` of the map [m]; the free space is inside ``[0, w] x [0, h]``.
    manager : fcl.DynamicAABBTreeCollisionManager
        The broadphase manager, set up once.

    Examples
    --------
    >>> w = ObstacleWorld.from_grid(Grid.from_rows(["@@.", "@@.", "..."]), height=10.0)
    >>> w.n_boxes, w.boxes.shape
    (1, (6, 6))
    """

    boxes: np.ndarray
    n_boxes: int
    extent: tuple[float, float]
    manager: Any = field(repr=False, compare=False)
    _objects: tuple[Any, ...] = field(repr=False, compare=False, default=())

    @classmethod
    def from_grid(cls, grid: Grid, height: float = 100.0, *, ground: bool = True) -> ObstacleWorld:
        """The obstacle world of a grid.

        Parameters
        ----------
        grid : Grid
            Occupancy grid; cell ``(i, j)`` covers ``[i s, (i+1) s) x [j s, (j+1) s)``.
        height : float
            Height of the obstacle boxes and walls above ``z = 0`` [m].
        ground : bool
            Add a ground slab below ``z = 0`` (a drone sphere must stay above the floor).

        Returns
        -------
        ObstacleWorld

        Raises
        ------
        SceneError
            If ``height`` is not a positive finite number.
        """
        if not (isinstance(height, (int, float)) and math.isfinite(height) and height > 0):
            raise SceneError(f"ObstacleWorld height must be a positive number [m], got {height!r}")
        s = grid.cell_size
        w, h = grid.width * s, grid.height * s
        rows = [
            [i0 * s, j0 * s, 0.0, i1 * s, j1 * s, float(height)]
            for i0, j0, i1, j1 in merge_blocked_cells(grid.blocked)
        ]
        n_boxes = len(rows)
        # Walls thick enough that no sample can sit beyond them unnoticed; samples outside
        # the map are also flagged directly by certify.
        th = max(w, h, 10.0)
        rows += [
            [-th, -th, 0.0, 0.0, h + th, height],  # west
            [w, -th, 0.0, w + th, h + th, height],  # east
            [0.0, -th, 0.0, w, 0.0, height],  # south
            [0.0, h, 0.0, w, h + th, height],  # north
        ]
        if ground:
            rows.append([-th, -th, -th, w + th, h + th, 0.0])
        boxes = np.array(rows, dtype=float)
        objects = tuple(_box_object(b[:3], b[3:]) for b in boxes)
        manager = fcl.DynamicAABBTreeCollisionManager()
        manager.registerObjects(list(objects))
        manager.setup()
        boxes.setflags(write=False)
        return cls(boxes=boxes, n_boxes=n_boxes, extent=(w, h), manager=manager, _objects=objects)

    # ----------------------------------------------------------------- queries
    def point_distances(self, points: np.ndarray, boxes: np.ndarray | None = None) -> np.ndarray:
        """Exact distance [m] from each point to each box (or to the boxes of index
        array ``boxes``), 0 inside; shape ``(P, B)``."""
        p = np.asarray(points, dtype=float)[:, None, :]
        chosen = self.boxes if boxes is None else self.boxes[boxes]
        lo, hi = chosen[None, :, :3], chosen[None, :, 3:]
        d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return np.sqrt(np.einsum("pbk,pbk->pb", d, d))

    def segment_collides(self, a: np.ndarray, b: np.ndarray, radius: float) -> bool:
        """Whether the capsule of ``radius`` [m] around segment ``a``-``b`` [m] meets a box."""
        obj = _capsule(a, b, radius)
        data = fcl.CollisionData(request=fcl.CollisionRequest())
        self.manager.collide(obj, data, fcl.defaultCollisionCallback)
        return bool(data.result.is_collision)

    def segment_clearance(self, a: np.ndarray, b: np.ndarray, radius: float) -> float:
        """fcl signed distance [m] from the capsule around ``a``-``b`` to the world.

        Negative when they intersect: minus the penetration depth against the first
        intersecting box fcl's broadphase reports (fcl stops at the first contact).
        """
        obj = _capsule(a, b, radius)
        data = fcl.DistanceData(request=fcl.DistanceRequest(enable_signed_distance=True))
        self.manager.distance(obj, data, _query_first_distance)
        return float(data.result.min_distance)


_BOX_NODE = fcl.CollisionObject(fcl.Box(1.0, 1.0, 1.0)).getNodeType()


def _query_first_distance(o1: Any, o2: Any, data: Any) -> tuple[bool, float]:
    """Broadphase distance callback that always passes the query shape first.

    fcl's GJK distance is not symmetric in accuracy: box-then-capsule overestimated a
    0.73 m gap by 4.5e-4 m where capsule-then-box is off by 1.5e-5 m, and the manager
    hands the pair over in either order.
    """
    if o1.getNodeType() == _BOX_NODE:
        o1, o2 = o2, o1
    fcl.distance(o1, o2, data.request, data.result)
    d = float(data.result.min_distance)
    return d <= 0.0, d


def _capsule(a: np.ndarray, b: np.ndarray, radius: float) -> Any:
    """fcl object of the capsule of ``radius`` around segment ``a``-``b``."""
    # Plain floats: this runs once per queried segment and numpy's per-call overhead
    # on 3-vectors would dominate the fcl query itself.
    ax, ay, az = (float(v) for v in a)
    dx, dy, dz = float(b[0]) - ax, float(b[1]) - ay, float(b[2]) - az
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    mid = np.array([ax + 0.5 * dx, ay + 0.5 * dy, az + 0.5 * dz])
    if length < 1e-9:
        return fcl.CollisionObject(fcl.Sphere(float(radius)), fcl.Transform(mid))
    ux, uy, uz = dx / length, dy / length, dz / length
    # Quaternion (w, x, y, z) turning fcl's capsule axis +z onto u.
    w, qx, qy = 1.0 + uz, -uy, ux
    n = math.sqrt(w * w + qx * qx + qy * qy)
    q = np.array([0.0, 1.0, 0.0, 0.0]) if n < 1e-9 else np.array([w / n, qx / n, qy / n, 0.0])
    return fcl.CollisionObject(fcl.Capsule(float(radius), length), fcl.Transform(q, mid))


# --------------------------------------------------------------------------- result
class Violation(NamedTuple):
    """One failed check, a plain tuple ``(kind, drone, other, k, t, clearance)``.

    Parameters
    ----------
    kind : str
        ``"obstacle"``, ``"drone"`` or ``"actor"``.
    drone : int
        Index of the drone.
    other : int
        Index of the other drone or actor; -1 for obstacles.
    k : int
        Interval index: the violation happens in ``[t_k, t_{k+1}]``.
    t : float
        Time of the violation [s]: earliest contact (obstacles, outside-map samples) or
        closest approach (drones, actors).
    clearance : float
        Gap [m] between the surfaces over the interval (the minimum); negative is
        penetration.
    """

    kind: str
    drone: int
    other: int
    k: int
    t: float
    clearance: float


@dataclass(frozen=True, slots=True, kw_only=True)
class Certificate:
    """Outcome of :func:`certify`.

    Parameters
    ----------
    ok : bool
        True when there is no violation.
    violations : tuple of Violation
        Sorted by kind, drone, other, interval.
    min_obstacle_clearance : float
        Smallest gap [m] between a drone sphere and the obstacle world over every
        interval (fcl signed distance of the swept capsule, exact up to
        ``FCL_TOLERANCE``; negative is penetration); ``inf`` without drones.
    min_drone_separation : float
        Smallest centre-to-centre distance [m] between two drones over every interval
        (compare with twice the radius); ``inf`` with fewer than two drones.
    min_actor_clearance : float
        Smallest gap [m] between a drone sphere and an actor capsule; ``inf`` without
        actors.
    runtime_s : float
        Wall time of the check [s].
    n_fcl_queries : int
        Number of segment queries sent to fcl (the rest were cleared by the exact
        pre-filter).
    """

    ok: bool
    violations: tuple[Violation, ...]
    min_obstacle_clearance: float
    min_drone_separation: float
    min_actor_clearance: float
    runtime_s: float
    n_fcl_queries: int = 0


# --------------------------------------------------------------------------- certify
def _as_radii(value: Any, n: int, name: str) -> np.ndarray:
    try:
        r = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise SceneError(
            f"certify: {name} must be a number or {n} numbers [m], got {value!r}"
        ) from None
    if not np.all(np.isfinite(r)) or np.any(r < 0):
        raise SceneError(f"certify: {name} must be finite and >= 0 [m], got {value!r}")
    return r


def _check_inputs(drones: np.ndarray, actors: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    drones = np.asarray(drones, dtype=float)
    if drones.ndim != 3 or drones.shape[2] != 4 or drones.shape[1] < 2:
        raise SceneError(
            f"certify: drones must have shape (m, T, 4) [t, x, y, z] with T >= 2, "
            f"got {drones.shape}"
        )
    if not np.all(np.isfinite(drones)):
        raise SceneError("certify: drones contain non-finite samples")
    t = drones[0, :, 0] if len(drones) else np.zeros(drones.shape[1])
    if len(drones) and not np.all(np.diff(t) > 0):
        raise SceneError("certify: drone sample times must be strictly increasing")
    if len(drones) > 1 and not np.allclose(drones[:, :, 0], t[None, :], rtol=0, atol=1e-9):
        raise SceneError("certify: all drones must be sampled at the same times")
    if actors is None:
        actors = np.zeros((0, drones.shape[1], 3))
    actors = np.asarray(actors, dtype=float)
    if actors.ndim != 3 or actors.shape[2] != 3 or actors.shape[1] != drones.shape[1]:
        raise SceneError(
            f"certify: actors must have shape (n, {drones.shape[1]}, 3) [t, x, y], "
            f"got {actors.shape}"
        )
    if not np.all(np.isfinite(actors)):
        raise SceneError("certify: actors contain non-finite samples")
    if len(actors) and len(drones) and not np.allclose(actors[:, :, 0], t[None, :], atol=1e-9):
        raise SceneError("certify: actors must be sampled at the drones' times")
    return drones, actors


def _obstacle_checks(
    world: ObstacleWorld, pos: np.ndarray, t: np.ndarray, radii: np.ndarray, margin: float
) -> tuple[list[Violation], float, int]:
    m, T, _ = pos.shape
    w, h = world.extent
    violations: list[Violation] = []
    flagged: set[tuple[int, int]] = set()
    # Samples outside the map footprint are outside the free space whatever the walls.
    x, y = pos[:, :, 0], pos[:, :, 1]
    out = np.maximum.reduce([-x, x - w, -y, y - h])
    for d, n in zip(*np.nonzero(out > 0.0), strict=True):
        k = int(min(n, T - 2))
        if (d, k) not in flagged:
            flagged.add((int(d), k))
            violations.append(
                Violation(
                    "obstacle", int(d), -1, k, float(t[n]), -float(out[d, n]) - float(radii[d])
                )
            )
    # Exact point-box distances at every sample, then the Lipschitz lower bound of the
    # segment clearance: min over boxes of (d_a + d_b - L) / 2, minus the radius.
    # Drone by drone, over the boxes near its samples (the same minima as over all).
    seg_len = np.linalg.norm(np.diff(pos, axis=1), axis=2)  # (m, T-1)
    lower = np.empty((m, T - 1))
    nearest = np.empty((m, T))
    for d in range(m):
        dist = _near_distances(world, pos[d], float(seg_len[d].max(initial=0.0)))
        lower[d] = 0.5 * (dist[:-1, :] + dist[1:, :] - seg_len[d][:, None]).min(axis=1)
        nearest[d] = dist.min(axis=1)
    lower -= radii[:, None]
    # An upper bound on the minimum: the exact clearance at the samples.
    best = float((nearest - radii[:, None]).min())
    # Segments in ascending order of their bound: every one that may hold a violation is
    # queried; the others only while they may still lower the minimum clearance.
    flat = np.argsort(lower, axis=None, kind="stable")
    bounds = lower.ravel()[flat]
    n_queries = 0
    best_seen = math.inf
    for idx, lb in zip(flat.tolist(), bounds.tolist(), strict=True):
        if lb >= margin + FCL_TOLERANCE and lb >= min(best, best_seen):
            break
        d, k = divmod(idx, T - 1)
        r = float(radii[d])
        a, b = pos[d, k], pos[d, k + 1]
        n_queries += 1
        clear = world.segment_clearance(a, b, r)
        best_seen = min(best_seen, clear)
        if clear >= margin + FCL_TOLERANCE or (d, k) in flagged:
            continue
        flagged.add((d, k))
        violations.append(
            Violation(
                "obstacle",
                d,
                -1,
                k,
                _first_contact(world, a, b, r + margin, t[k], t[k + 1]),
                clear,
            )
        )
    # A sample is a point of its segments, so its exact clearance bounds the minimum from
    # above; every skipped segment is bounded below by the same value: the min is exact.
    lowest = min([best, best_seen] + [v.clearance for v in violations])
    return violations, lowest, n_queries


#: Boxes farther than this [m] from the samples' bounding box are left out of the
#: point-box distances when that provably changes no minimum (:func:`_near_distances`).
NEAR_BOXES = 3.0


def _near_distances(world: ObstacleWorld, points: np.ndarray, longest: float) -> np.ndarray:
    """The columns of ``world.point_distances(points)`` that can hold a minimum of
    :func:`_obstacle_checks`: of the boxes within ``NEAR_BOXES`` of the points'
    bounding box, when every point's nearest of them is closer than
    ``NEAR_BOXES - longest / 2`` (``longest`` the longest segment between samples);
    else all boxes.

    A box left out is farther than ``NEAR_BOXES`` from every point, so it is no
    point's nearest, and its segment bound ``(d_a + d_b - L) / 2`` exceeds
    ``NEAR_BOXES - L / 2``, more than the bound of the box nearest to ``a`` (at most
    ``d_a``, the distance being 1-Lipschitz). Every minimum taken over the columns is
    the one over all boxes, computed by the same operations.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    gap = np.maximum(np.maximum(world.boxes[:, :3] - hi, lo - world.boxes[:, 3:]), 0.0)
    near = np.flatnonzero(np.sqrt(np.einsum("bk,bk->b", gap, gap)) <= NEAR_BOXES)
    if 0 < len(near) < len(world.boxes):
        dist = world.point_distances(points, near)
        if float(dist.min(axis=1).max()) + 0.5 * longest + 1e-6 <= NEAR_BOXES:
            return dist
    return world.point_distances(points)


def _first_contact(
    world: ObstacleWorld, a: np.ndarray, b: np.ndarray, radius: float, t0: float, t1: float
) -> float:
    """Earliest time [s] at which the sphere moving ``a -> b`` touches the world.

    A near-touch (violation only through ``FCL_TOLERANCE``) is searched with the radius
    widened by the tolerance.
    """
    if not world.segment_collides(a, b, radius):
        radius += FCL_TOLERANCE
    if world.segment_collides(a, a, radius):
        return float(t0)
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if world.segment_collides(a, a + mid * (b - a), radius):
            hi = mid
        else:
            lo = mid
    return float(t0 + hi * (t1 - t0))


def _drone_checks(
    pos: np.ndarray, t: np.ndarray, radii: np.ndarray, margin: float, focus: int | None = None
) -> tuple[list[Violation], float]:
    m = len(pos)
    if m < 2:
        return [], math.inf
    if focus is None:
        ii, jj = np.triu_indices(m, 1)
    else:
        jj = np.array([j for j in range(m) if j != focus], dtype=np.int64)
        ii = np.full(jj.size, focus, dtype=np.int64)
    rel = pos[ii] - pos[jj]  # (P, T, 3)
    d0, e = rel[:, :-1], rel[:, 1:] - rel[:, :-1]
    ee = np.einsum("pkc,pkc->pk", e, e)
    s = np.clip(-np.einsum("pkc,pkc->pk", d0, e) / np.maximum(ee, _EPS), 0.0, 1.0)
    s = np.where(ee > _EPS, s, 0.0)
    closest = d0 + s[..., None] * e
    sep = np.linalg.norm(closest, axis=2)  # (P, T-1) centre distance at closest approach
    gap = sep - (radii[ii] + radii[jj])[:, None]
    out = []
    for p, k in zip(*np.nonzero(gap < margin), strict=True):
        tk = float(t[k] + s[p, k] * (t[k + 1] - t[k]))
        out.append(
            Violation(
                kind="drone",
                drone=int(ii[p]),
                other=int(jj[p]),
                k=int(k),
                t=tk,
                clearance=float(gap[p, k]),
            )
        )
    return out, float(sep.min())


def _segment_to_vertical(
    p0: np.ndarray, p1: np.ndarray, top: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distance from segments ``p0 p1`` (..., 3) to the segment ``(0,0,0)-(0,0,top)``.

    Ericson's closest points of two segments, vectorised; returns (distance, s) with
    ``s`` the parameter of the closest point on ``p0 p1``.
    """
    d1 = p1 - p0
    r = p0  # p0 - (0, 0, 0)
    a = np.einsum("...c,...c->...", d1, d1)
    e = top * top  # |d2|^2 with d2 = (0, 0, top)
    f = r[..., 2] * top  # d2 . r
    c = np.einsum("...c,...c->...", d1, r)
    b = d1[..., 2] * top  # d1 . d2
    denom = a * e - b * b
    small_a, small_e = a <= _EPS, e <= _EPS
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > _EPS, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        s = np.where(small_e, np.clip(-c / np.where(small_a, 1.0, a), 0.0, 1.0), s)
        tt = np.where(small_e, 0.0, (b * s + f) / np.where(small_e, 1.0, e))
        # Clamp t to [0, 1] and recompute s for the clamped t.
        s = np.where(~small_e & (tt < 0.0), np.clip(-c / np.where(small_a, 1.0, a), 0.0, 1.0), s)
        s = np.where(
            ~small_e & (tt > 1.0), np.clip((b - c) / np.where(small_a, 1.0, a), 0.0, 1.0), s
        )
        s = np.where(small_a, 0.0, s)
        tt = np.where(small_e, 0.0, np.clip((b * s + f) / np.where(small_e, 1.0, e), 0.0, 1.0))
    q1 = p0 + s[..., None] * d1
    q2 = np.zeros_like(q1)
    q2[..., 2] = tt * top
    return np.linalg.norm(q1 - q2, axis=-1), s


def _actor_checks(
    pos: np.ndarray,
    actors: np.ndarray,
    t: np.ndarray,
    radii: np.ndarray,
    actor_radii: np.ndarray,
    actor_height: float,
    margin: float,
) -> tuple[list[Violation], float]:
    m, n = len(pos), len(actors)
    if m == 0 or n == 0:
        return [], math.inf
    # In the actor's frame the actor is the fixed axis (0,0,0)-(0,0,top) and the drone
    # moves linearly (both move linearly within an interval).
    rel = np.repeat(pos[:, None], n, axis=1).copy()  # (m, n, T, 3)
    rel[..., :2] -= actors[None, :, :, 1:3]
    top = np.maximum(actor_height - actor_radii, 0.0)[None, :, None]  # capsule axis top
    dist, s = _segment_to_vertical(
        rel[:, :, :-1], rel[:, :, 1:], np.broadcast_to(top, rel.shape[:2] + (rel.shape[2] - 1,))
    )
    gap = dist - actor_radii[None, :, None] - radii[:, None, None]
    out = []
    for d, a, k in zip(*np.nonzero(gap < margin), strict=True):
        tk = float(t[k] + s[d, a, k] * (t[k + 1] - t[k]))
        out.append(
            Violation(
                kind="actor",
                drone=int(d),
                other=int(a),
                k=int(k),
                t=tk,
                clearance=float(gap[d, a, k]),
            )
        )
    return out, float(gap.min())


def certify(
    world: ObstacleWorld,
    drones: np.ndarray,
    drone_radius: float | np.ndarray,
    actors: np.ndarray | None = None,
    actor_radii: float | np.ndarray = 0.5,
    *,
    actor_height: float = 2.0,
    margin: float = 0.0,
    focus: int | None = None,
    planar: bool = False,
) -> Certificate:
    """Certify sampled trajectories continuously between samples.

    Parameters
    ----------
    world : ObstacleWorld
        Static obstacles.
    drones : numpy.ndarray
        ``(m, T, 4)`` samples ``[t, x, y, z]`` ([s], [m]); all drones share the times,
        strictly increasing. Motion between samples is taken as linear.
    drone_radius : float or numpy.ndarray
        Radius of each drone's sphere [m] (scalar or ``(m,)``).
    actors : numpy.ndarray, optional
        ``(n, T, 3)`` samples ``[t, x, y]`` ([s], [m]) at the drones' times.
    actor_radii : float or numpy.ndarray
        Radius of each actor [m] (scalar or ``(n,)``).
    actor_height : float
        Height of the actor capsules above the ground [m].
    margin : float
        Extra gap required everywhere [m]; a gap below it is a violation.
    focus : int, optional
        Check only drone ``focus``: against the obstacles, the actors and every other
        drone (the others are taken as already certified among themselves). The online
        loop certifies one new trajectory against the accepted ones this way.
    planar : bool
        Check drones against drones and actors in the horizontal plane only (drone discs
        and actor discs, whatever the altitudes: docs/formats/plan.md's collision rule), so a
        drone may not pass above another drone or an actor. Obstacles are columns
        either way.

    Returns
    -------
    Certificate

    Raises
    ------
    SceneError
        If an array has the wrong shape, non-finite values, unordered or unshared
        times, or a radius, height or margin is negative.

    Examples
    --------
    >>> w = ObstacleWorld.from_grid(Grid.from_rows(["...", ".@.", "..."]))
    >>> tr = np.array([[[0.0, 0.5, 0.5, 1.0], [1.0, 2.5, 0.5, 1.0]]])
    >>> certify(w, tr, 0.2).ok, certify(w, tr, 0.6).ok
    (True, False)
    """
    start = time.perf_counter()
    drones, actors = _check_inputs(drones, actors)
    if not (math.isfinite(margin) and margin >= 0):
        raise SceneError(f"certify: margin must be >= 0 [m], got {margin!r}")
    if not (math.isfinite(actor_height) and actor_height >= 0):
        raise SceneError(f"certify: actor_height must be >= 0 [m], got {actor_height!r}")
    m, n = len(drones), len(actors)
    radii = _as_radii(drone_radius, m, "drone_radius")
    aradii = _as_radii(actor_radii, n, "actor_radii")
    t = drones[0, :, 0] if m else np.zeros(0)
    pos = drones[:, :, 1:4]
    if focus is not None and not (isinstance(focus, (int, np.integer)) and 0 <= focus < m):
        raise SceneError(f"certify: focus must be a drone index in [0, {m}), got {focus!r}")
    own = slice(None) if focus is None else slice(int(focus), int(focus) + 1)

    def renumber(vs: list[Violation]) -> list[Violation]:
        return vs if focus is None else [v._replace(drone=int(focus)) for v in vs]

    obstacle_v, min_obs, n_queries = (
        _obstacle_checks(world, pos[own], t, radii[own], margin) if m else ([], math.inf, 0)
    )
    flat = pos
    if planar:
        flat = pos.copy()
        flat[..., 2] = 0.0  # on the actors' axes: the distance is the horizontal one
    drone_v, min_sep = _drone_checks(flat, t, radii, margin, None if focus is None else int(focus))
    actor_v, min_act = _actor_checks(
        flat[own], actors[:, :, :], t, radii[own], aradii, float(actor_height), margin
    )
    obstacle_v, actor_v = renumber(obstacle_v), renumber(actor_v)
    order = {"obstacle": 0, "drone": 1, "actor": 2}
    violations = tuple(
        sorted(obstacle_v + drone_v + actor_v, key=lambda v: (order[v.kind], v.drone, v.other, v.k))
    )
    return Certificate(
        ok=not violations,
        violations=violations,
        min_obstacle_clearance=float(min_obs),
        min_drone_separation=float(min_sep),
        min_actor_clearance=float(min_act),
        runtime_s=time.perf_counter() - start,
        n_fcl_queries=n_queries,
    )
