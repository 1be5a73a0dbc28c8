"""Task creation: candidate camera viewpoints around each actor.

Each actor is surrounded by the paper's [1]_ discrete spherical lattice of camera
positions (16 yaws x 6 tilts x 6 distances = 576 by default). Every lattice point is
projected onto the grid cell below it and kept only if a drone can film the actor from
that cell's centre now; the survivors are scored by how long they stay usable over the
horizon. :func:`ring_viewpoints` builds the paper's own 12-point ring as a baseline, and
:func:`viewpoint_track` turns a viewpoint, which moves with its actor, into a vertex
track a drone can follow one cell per step.

References
----------
.. [1] A. Rauniyar, J. Li, S. Scherer, "Enhancing Multi-Drone Coordination for Filming
   Group Behaviours in Dynamic Environments": task creation; the 576-point lattice and
   5 samples 2 s apart over a 10 s horizon (Fig. 2); 12 initial viewpoints per actor
   (Table 1).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from filmplan.errors import SceneError
from filmplan.grid import Grid, wrap_angle
from filmplan.scene import FOV_TOLERANCE, Camera, Lattice, Scene

__all__ = [
    "ACTOR_MARGIN",
    "REJECT_REASONS",
    "Viewpoint",
    "ViewpointSet",
    "future_positions",
    "lattice",
    "make_viewpoints",
    "ring_viewpoints",
    "shot_preference",
    "viewpoint_track",
    "viewpoint_tracks",
]

logger = logging.getLogger(__name__)

#: Extra clearance [m] between a viewpoint cell's centre and an actor, on top of the
#: actor's and the drone's radii: a camera is never placed on top of someone.
ACTOR_MARGIN = 0.1
#: Sight lines are checked with this sideways margin [m] (see ``Grid.line_of_sight``): a
#: viewpoint whose sight line only grazes an obstacle is lost as soon as the camera flies
#: a few centimetres off the cell centre, as every dynamically feasible flight does.
SIGHT_MARGIN = 0.2
#: Filter reasons, in the order the filters run; each rejected point counts once, under
#: the first filter it fails.
REJECT_REASONS = ("outside", "blocked", "altitude", "range", "actor", "occluded", "duplicate")


@dataclass(frozen=True, slots=True, kw_only=True)
class Viewpoint:
    """One candidate camera position for one actor, on one grid cell.

    Parameters
    ----------
    actor : int
        Index of the filmed actor in ``scene.actors``.
    yaw : float
        Lattice bearing [rad] from the actor to the camera, counter-clockwise from +x.
    tilt : float
        Lattice elevation [rad] above the horizontal.
    distance : float
        Lattice distance [m] from the actor along the line of sight.
    vertex : int
        Grid vertex the lattice point projects onto.
    position : tuple of float
        ``(x, y, z)`` [m]: the centre of ``vertex`` and the altitude
        ``distance * sin(tilt)``.
    offset : tuple of float
        ``(dx, dy)`` [m]: cell centre minus the actor's position at planning time. The
        viewpoint moves with its actor: at time ``t`` it wants ``actor(t) + offset``.
    bearing : float
        Actual bearing [rad] from the actor to the cell centre, in ``(-pi, pi]``; the
        assignment's yaw diversity is measured on it.
    quality : float
        Score in ``[0, 1]``, see :func:`make_viewpoints`.
    covers : tuple of int
        Every actor (its own included), ascending, that a camera at the cell centre, yawed
        at its own actor, films at planning time under the coverage rule of scene.md.
    window : tuple of bool
        Per future sample (``future_xy`` of :func:`make_viewpoints`), whether the
        viewpoint carried along with its actor still films it there (empty without
        future samples); the quality's ``f`` is their share.
    """

    actor: int
    yaw: float
    tilt: float
    distance: float
    vertex: int
    position: tuple[float, float, float]
    offset: tuple[float, float]
    bearing: float
    quality: float
    covers: tuple[int, ...]
    window: tuple[bool, ...] = ()

    def target(self, actor_xy: Sequence[float]) -> tuple[float, float]:
        """Desired point ``actor_xy + offset`` [m] for the actor standing at ``actor_xy``."""
        return (float(actor_xy[0]) + self.offset[0], float(actor_xy[1]) + self.offset[1])


@dataclass(frozen=True, slots=True, kw_only=True)
class ViewpointSet:
    """The viewpoints of all actors at one planning time, with filter statistics.

    Parameters
    ----------
    t : float
        Planning time [s].
    viewpoints : tuple of Viewpoint
        Survivors, ordered by actor, then lattice (or ring) order.
    candidates : int
        Lattice points considered (actors x points per actor).
    per_actor : tuple of int
        Survivors per actor.
    rejected : tuple of (str, int)
        Rejections per reason, one pair for each of :data:`REJECT_REASONS`, in that order.
        ``sum(counts) + len(viewpoints) == candidates``.
    """

    t: float
    viewpoints: tuple[Viewpoint, ...]
    candidates: int
    per_actor: tuple[int, ...]
    rejected: tuple[tuple[str, int], ...]

    @property
    def n_actors(self) -> int:
        """Number of actors the set was built for."""
        return len(self.per_actor)

    def of_actor(self, actor: int) -> tuple[Viewpoint, ...]:
        """The viewpoints filming ``actor``, in set order."""
        return tuple(v for v in self.viewpoints if v.actor == actor)

    def rejected_for(self, reason: str) -> int:
        """Number of points rejected for ``reason`` (one of :data:`REJECT_REASONS`)."""
        for r, n in self.rejected:
            if r == reason:
                return n
        raise KeyError(reason)


# --------------------------------------------------------------------------- lattice
def lattice(lattice: Lattice) -> np.ndarray:
    """The spherical lattice around an actor, as offsets from the actor.

    Point ``k = (i_yaw * n_tilt + i_tilt) * n_dist + i_dist`` has yaw
    ``2 pi i_yaw / yaw_bins``, tilt ``tilt_deg[i_tilt]`` and distance
    ``distances[i_dist]``, converted as in the paper:
    ``dx = d cos(tilt) cos(yaw)``, ``dy = d cos(tilt) sin(yaw)``, ``dz = d sin(tilt)``.

    Parameters
    ----------
    lattice : Lattice
        Yaw bins, tilts [deg] and distances [m].

    Returns
    -------
    numpy.ndarray
        Read-only ``(K, 6)`` array of rows ``yaw [rad], tilt [rad], distance [m],
        dx [m], dy [m], dz [m]`` with ``K = lattice.size``.

    Examples
    --------
    >>> pts = lattice(Lattice())
    >>> pts.shape
    (576, 6)
    >>> [round(float(c), 3) for c in pts[1]]   # yaw 0, tilt 10 deg, 3 m
    [0.0, 0.175, 3.0, 2.954, 0.0, 0.521]
    """
    yaw = 2.0 * np.pi * np.arange(lattice.yaw_bins) / lattice.yaw_bins
    tilt = np.radians(np.asarray(lattice.tilt_deg, dtype=float))
    dist = np.asarray(lattice.distances, dtype=float)
    y, t, d = np.meshgrid(yaw, tilt, dist, indexing="ij")
    y, t, d = y.ravel(), t.ravel(), d.ravel()
    horizontal = d * np.cos(t)
    out = np.column_stack([y, t, d, horizontal * np.cos(y), horizontal * np.sin(y), d * np.sin(t)])
    out.setflags(write=False)
    return out


def shot_preference(tilt: float, horizontal: float, scene: Scene) -> float:
    """Shot-type preference in ``[0.25, 1]``: mid tilts and mid distances are preferred.

    With ``u_tilt`` the tilt's place in the lattice's tilt span and ``u_range`` the
    horizontal distance's place in ``[camera.min_range, camera.max_range]`` (both clipped to
    ``[0, 1]``, ``0.5`` for an empty span), the preference is
    ``p(u_tilt) * p(u_range)`` with ``p(u) = 1 - (2u - 1)^2 / 2``: 1 in the middle, 1/2 at
    either end, so no shot type is ruled out, only ranked.

    Parameters
    ----------
    tilt : float
        Elevation [rad].
    horizontal : float
        Horizontal camera-actor distance [m].
    scene : Scene
        Supplies the lattice tilts and the camera range.
    """
    lo, hi = math.radians(min(scene.lattice.tilt_deg)), math.radians(max(scene.lattice.tilt_deg))
    cam = scene.camera
    return _pref(_unit(tilt, lo, hi)) * _pref(_unit(horizontal, cam.min_range, cam.max_range))


def _unit(x: float, lo: float, hi: float) -> float:
    if hi - lo <= 0.0:
        return 0.5
    return min(1.0, max(0.0, (x - lo) / (hi - lo)))


def _pref(u: float) -> float:
    return 1.0 - 0.5 * (2.0 * u - 1.0) ** 2


def future_positions(
    scene: Scene, t: float, n_samples: int = 5, spacing: float = 2.0
) -> np.ndarray:
    """Actor positions at ``t + spacing * s`` for ``s = 1 .. n_samples`` (the paper: 5 x 2 s).

    Parameters
    ----------
    scene : Scene
    t : float
        Planning time [s].
    n_samples : int
        Number of later samples.
    spacing : float
        Time between samples [s].

    Returns
    -------
    numpy.ndarray
        ``(n_actors, n_samples, 2)`` positions [m], from the actors' scripted waypoints.
    """
    times = t + spacing * np.arange(1, n_samples + 1)
    return np.stack([a.positions(times) for a in scene.actors]).reshape(
        len(scene.actors), n_samples, 2
    )


# --------------------------------------------------------------------------- selection
def make_viewpoints(
    scene: Scene,
    t: float,
    actor_xy: np.ndarray,
    passable: np.ndarray,
    future_xy: np.ndarray | None = None,
) -> ViewpointSet:
    """Candidate viewpoints of every actor from the spherical lattice.

    Each lattice point (see :func:`lattice`) is placed at ``actor + (dx, dy)`` and dropped
    by the first of these filters it fails, each counted in ``rejected``:

    1. ``outside``: the point lies outside the map;
    2. ``blocked``: its cell is not ``passable``;
    3. ``altitude``: ``dz`` is outside ``scene.drones.altitude``;
    4. ``range``: the horizontal distance from the cell *centre* to the actor is outside
       ``[camera.min_range, camera.max_range]``;
    5. ``actor``: the centre is closer than ``radius + drones.radius + ACTOR_MARGIN`` to
       any actor;
    6. ``occluded``: no line of sight from the centre to the actor (exact grid traversal,
       with the sideways margin ``SIGHT_MARGIN``);
    7. ``duplicate``: another point of the same actor on the same cell has a higher
       quality (equal quality: the earlier lattice point is kept).

    The quality of a survivor is ``f * shot_preference(tilt, h)``, ``h`` its horizontal
    distance, where ``f`` is the fraction of the ``S`` future samples at which the moving
    viewpoint ``future_xy[a, s] + offset`` still lies in a passable cell whose centre is in
    range of, and in line of sight to, ``future_xy[a, s]``; ``f = 1`` without
    ``future_xy``. Both factors are in ``[0, 1]``, so the quality is too.

    Parameters
    ----------
    scene : Scene
        Grid, drones (radius, altitude band), actors (radii), camera and lattice.
    t : float
        Planning time [s] (recorded in the result).
    actor_xy : numpy.ndarray
        ``(n_actors, 2)`` actor positions [m] at ``t``.
    passable : numpy.ndarray
        Flat bool mask over vertices of the cells a drone may occupy, normally
        ``scene.grid.clear_of_obstacles(scene.drones.radius)``.
    future_xy : numpy.ndarray, optional
        ``(n_actors, S, 2)`` predicted actor positions [m] at later sample times, e.g.
        :func:`future_positions`.

    Returns
    -------
    ViewpointSet

    Raises
    ------
    SceneError
        If an array has the wrong shape or holds non-finite values.

    Examples
    --------
    >>> from filmplan.grid import Grid
    >>> from filmplan.scene import Actor, Drones, Scene
    >>> g = Grid.from_rows(["." * 12] * 12)
    >>> s = Scene(name="x", grid=g, drones=Drones(ids=("d1",), starts=[[0.5, 0.5]]),
    ...           actors=(Actor(id="a", waypoints=[[0, 6.5, 6.5]]),))
    >>> vps = make_viewpoints(s, 0.0, [[6.5, 6.5]], g.clear_of_obstacles(0.25))
    >>> vps.candidates, vps.per_actor[0] > 0
    (576, True)
    """
    return _select(scene, t, actor_xy, passable, future_xy, lattice(scene.lattice))


def ring_viewpoints(
    scene: Scene,
    t: float,
    actor_xy: np.ndarray,
    passable: np.ndarray,
    n_ring: int = 12,
    radius: float | None = None,
) -> ViewpointSet:
    """The paper's baseline: ``n_ring`` points on a horizontal ring around each actor.

    Point ``k`` has bearing ``2 pi k / n_ring``, horizontal radius ``radius`` and the
    altitude in the middle of ``scene.drones.altitude``; its lattice coordinates are
    ``yaw = bearing``, ``tilt = atan2(z, radius)``, ``distance = hypot(radius, z)``. The
    filters and the quality are those of :func:`make_viewpoints` (without future samples).

    Parameters
    ----------
    scene, t, actor_xy, passable
        As in :func:`make_viewpoints`.
    n_ring : int
        Points per ring.
    radius : float, optional
        Horizontal ring radius [m]; default the middle of the camera range.

    Returns
    -------
    ViewpointSet

    Raises
    ------
    SceneError
        If ``n_ring < 1``, ``radius <= 0`` or an array is malformed.
    """
    if isinstance(n_ring, bool) or not isinstance(n_ring, int) or n_ring < 1:
        raise SceneError(f"ring_viewpoints: n_ring must be a positive integer, got {n_ring!r}")
    cam = scene.camera
    r = 0.5 * (cam.min_range + cam.max_range) if radius is None else float(radius)
    if not (r > 0 and math.isfinite(r)):
        raise SceneError(f"ring_viewpoints: radius must be positive, got {radius!r}")
    z = 0.5 * (scene.drones.altitude[0] + scene.drones.altitude[1])
    yaw = 2.0 * np.pi * np.arange(n_ring) / n_ring
    coords = np.column_stack(
        [
            yaw,
            np.full(n_ring, math.atan2(z, r)),
            np.full(n_ring, math.hypot(r, z)),
            r * np.cos(yaw),
            r * np.sin(yaw),
            np.full(n_ring, z),
        ]
    )
    return _select(scene, t, actor_xy, passable, None, coords)


def _check_inputs(
    scene: Scene, actor_xy: np.ndarray, passable: np.ndarray, future_xy: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    n = len(scene.actors)
    xy = np.asarray(actor_xy, dtype=float)
    if xy.shape != (n, 2):
        raise SceneError(f"actor_xy must have shape ({n}, 2) for {n} actors, got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise SceneError("actor_xy must hold finite positions")
    ok = np.asarray(passable)
    if ok.shape != (scene.grid.n_vertices,) or ok.dtype != bool:
        raise SceneError(
            f"passable must be a flat bool mask of {scene.grid.n_vertices} vertices, "
            f"got {ok.dtype} array of shape {ok.shape}"
        )
    fut = None
    if future_xy is not None:
        fut = np.asarray(future_xy, dtype=float)
        if fut.ndim != 3 or fut.shape[0] != n or fut.shape[2] != 2:
            raise SceneError(f"future_xy must have shape ({n}, S, 2), got {fut.shape}")
        if not np.all(np.isfinite(fut)):
            raise SceneError("future_xy must hold finite positions")
    return xy, ok, fut


def _select(
    scene: Scene,
    t: float,
    actor_xy: np.ndarray,
    passable: np.ndarray,
    future_xy: np.ndarray | None,
    coords: np.ndarray,
) -> ViewpointSet:
    xy, ok, fut = _check_inputs(scene, actor_xy, passable, future_xy)
    grid, cam = scene.grid, scene.camera
    n, k_pts = len(scene.actors), len(coords)
    alt_lo, alt_hi = scene.drones.altitude
    keep_out = np.array([a.radius for a in scene.actors]) + scene.drones.radius + ACTOR_MARGIN
    counts = dict.fromkeys(REJECT_REASONS, 0)
    s = grid.cell_size
    dz = coords[:, 5]
    high_or_low = ~((alt_lo <= dz) & (dz <= alt_hi))
    # Per actor, (quality, lattice index, vertex, cell centre) of each vertex's best point.
    kept: list[list[tuple[float, int, int, float, float]]] = []
    window: dict[tuple[int, int], tuple[bool, ...]] = {}
    for a in range(n):
        ax, ay = float(xy[a, 0]), float(xy[a, 1])
        # Filters 1-5 on every lattice point at once.
        cells, v, inside = grid.vertices_of(np.column_stack([ax + coords[:, 3], ay + coords[:, 4]]))
        i, j = cells[:, 0], cells[:, 1]
        blocked = inside & ~ok[v]
        high = inside & ~blocked & high_or_low
        counts["outside"] += int(np.count_nonzero(~inside))
        counts["blocked"] += int(np.count_nonzero(blocked))
        counts["altitude"] += int(np.count_nonzero(high))
        idx = np.flatnonzero(inside & ~blocked & ~high_or_low)
        cx, cy = (i[idx] + 0.5) * s, (j[idx] + 0.5) * s
        h = np.array(
            [math.hypot(x - ax, y - ay) for x, y in zip(cx.tolist(), cy.tolist(), strict=True)]
        )
        fits = (cam.min_range <= h) & (h <= cam.max_range)
        counts["range"] += int(np.count_nonzero(~fits))
        idx, cx, cy, h = idx[fits], cx[fits], cy[fits], h[fits]
        near = np.hypot(cx[:, None] - xy[None, :, 0], cy[:, None] - xy[None, :, 1]) < keep_out
        far = ~near.any(axis=1)
        counts["actor"] += int(np.count_nonzero(~far))
        idx, cx, cy, h = idx[far], cx[far], cy[far], h[far]
        # Filter 6: one sight line per vertex.
        verts, first = np.unique(v[idx], return_index=True)
        at = np.broadcast_to([ax, ay], (len(verts), 2))
        seen = grid.lines_of_sight(np.column_stack([cx[first], cy[first]]), at, SIGHT_MARGIN)
        clear = seen[np.searchsorted(verts, v[idx])]
        counts["occluded"] += int(np.count_nonzero(~clear))
        idx, cx, cy, h = idx[clear], cx[clear], cy[clear], h[clear]
        verts, first = np.unique(v[idx], return_index=True)
        offsets = np.column_stack([cx[first] - ax, cy[first] - ay])
        holds = (
            np.ones((len(verts), 0), dtype=bool)
            if fut is None
            else _future_holds(scene, ok, fut[a], offsets)
        )
        share = dict(
            zip(
                verts.tolist(),
                holds.mean(axis=1) if holds.shape[1] else [1.0] * len(verts),
                strict=True,
            )
        )
        window.update(
            zip(((a, u) for u in verts.tolist()), map(tuple, holds.tolist()), strict=True)
        )
        best: dict[int, tuple[float, int, int, float, float]] = {}
        for k, x, y, hk in zip(idx.tolist(), cx.tolist(), cy.tolist(), h.tolist(), strict=True):
            u = int(v[k])
            quality = share[u] * shot_preference(float(coords[k, 1]), hk, scene)
            if u not in best or best[u][0] < quality:
                best[u] = (quality, k, u, x, y)
        counts["duplicate"] += len(idx) - len(best)
        kept.append(sorted(best.values(), key=lambda e: e[1]))
    covers = _covers(grid, cam, xy, kept)
    viewpoints: list[Viewpoint] = []
    for a, entries in enumerate(kept):
        ax, ay = float(xy[a, 0]), float(xy[a, 1])
        for quality, k, u, x, y in entries:
            yaw, tilt, dist = (float(c) for c in coords[k, :3])
            viewpoints.append(
                Viewpoint(
                    actor=a,
                    yaw=yaw,
                    tilt=tilt,
                    distance=dist,
                    vertex=u,
                    position=(x, y, float(coords[k, 5])),
                    offset=(x - ax, y - ay),
                    bearing=math.atan2(y - ay, x - ax),
                    quality=quality,
                    covers=covers[(a, u)],
                    window=window[(a, u)],
                )
            )
    out = ViewpointSet(
        t=float(t),
        viewpoints=tuple(viewpoints),
        candidates=n * k_pts,
        per_actor=tuple(len(e) for e in kept),
        rejected=tuple((r, counts[r]) for r in REJECT_REASONS),
    )
    logger.debug(
        "viewpoints at t=%g: %d of %d kept, per actor %s, rejected %s",
        t,
        len(viewpoints),
        out.candidates,
        out.per_actor,
        out.rejected,
    )
    return out


def _covers(
    grid: Grid, cam: Camera, xy: np.ndarray, kept: list[list[tuple[float, int, int, float, float]]]
) -> dict[tuple[int, int], tuple[int, ...]]:
    """Per (actor, vertex) of a kept viewpoint, the actors a camera on the vertex's
    centre yawed at that actor films (scene.md coverage: range, field of view, an exact
    sight line), with one batch of sight lines for all of them."""
    framed: dict[tuple[int, int], list[int]] = {}
    actors = xy.tolist()
    for own, entries in enumerate(kept):
        for *_, u, cx, cy in entries:
            yaw = math.atan2(xy[own, 1] - cy, xy[own, 0] - cx)
            framed[(own, u)] = [
                b
                for b, (bx, by) in enumerate(actors)
                if cam.min_range <= math.hypot(bx - cx, by - cy) <= cam.max_range
                and (
                    b == own
                    or abs(wrap_angle(math.atan2(by - cy, bx - cx) - yaw))
                    <= cam.half_fov + FOV_TOLERANCE
                )
            ]
    pairs = sorted({(u, b) for (_, u), bs in framed.items() for b in bs})
    p = grid.centers()[[u for u, _ in pairs]] if pairs else np.zeros((0, 2))
    seen = dict(zip(pairs, grid.lines_of_sight(p, xy[[b for _, b in pairs]]).tolist(), strict=True))
    return {key: tuple(b for b in bs if seen[(key[1], b)]) for key, bs in framed.items()}


def _future_holds(
    scene: Scene, ok: np.ndarray, future: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """``(offsets, samples)``: whether the viewpoint, carried along with the actor, is
    still usable at each future sample: a passable cell whose centre is in range of the
    actor, with a sight line (margin ``SIGHT_MARGIN``)."""
    grid, cam, s = scene.grid, scene.camera, scene.grid.cell_size
    f = np.broadcast_to(future[None], (len(offsets), *future.shape))
    cells, w, inside = grid.vertices_of(f + offsets[:, None, :])
    rows, cols = np.nonzero(inside & ok[w])
    c = (cells[rows, cols] + 0.5) * s
    at = f[rows, cols]
    fits = np.array(
        [
            cam.min_range <= math.hypot(cx - fx, cy - fy) <= cam.max_range
            for (cx, cy), (fx, fy) in zip(c.tolist(), at.tolist(), strict=True)
        ],
        dtype=bool,
    )
    good = np.zeros((len(offsets), len(future)), dtype=bool)
    if fits.any():
        seen = grid.lines_of_sight(c[fits], at[fits], SIGHT_MARGIN)
        good[rows[fits][seen], cols[fits][seen]] = True
    return good


# --------------------------------------------------------------------------- tracks
def viewpoint_track(
    grid: Grid,
    vp: Viewpoint,
    actor_future_xy: np.ndarray,
    passable: np.ndarray,
    blocked_vertices: Sequence[frozenset[int]] | None = None,
    camera: Camera | None = None,
) -> tuple[int, ...]:
    """The vertex track of a moving viewpoint that a drone can follow, one move a step.

    ``g[0] = vp.vertex``. For step ``k + 1`` the options are ``g[k]`` (wait) and its free
    4-neighbours (grid order E, W, N, S) that are ``passable``, not in
    ``blocked_vertices[k + 1]`` (cells held by actors; a missing or short sequence holds
    its last entry, none means nothing is blocked) and not a swap with a blocked cell
    (moving to a cell blocked at ``k`` while ``g[k]`` is blocked at ``k + 1``). Among them
    the cell containing the desired point ``actor_future_xy[k + 1] + vp.offset`` is taken
    if present; otherwise the one whose centre is nearest to it (Euclidean; ties by the
    option order). The track therefore equals the ideal one, ``vertex_of(desired)``,
    whenever that is followable, and chases it one cell per step when it is not (an actor
    faster than the drones). With no option at all the drone waits.

    With ``camera`` given, the track keeps filming where it can: an option from which
    the actor at step ``k + 1`` is in horizontal range with a clear line of sight is
    preferred to one from which it is not (the ideal cell first, then the nearest), so
    an obstacle passing between the actor and the ideal cell makes the drone side-step
    instead of staring at the obstacle.

    Parameters
    ----------
    grid : Grid
    vp : Viewpoint
    actor_future_xy : numpy.ndarray
        ``(S, 2)`` positions [m] of ``vp``'s actor at steps ``k = 0 .. S-1``.
    passable : numpy.ndarray
        Flat bool mask of cells a drone may occupy.
    blocked_vertices : sequence of frozenset of int, optional
        Per step, the vertices a drone must not enter.
    camera : Camera, optional
        Range [m] used to prefer cells that film the actor.

    Returns
    -------
    tuple of int
        ``S`` vertices, consecutive ones equal or 4-adjacent.

    Raises
    ------
    SceneError
        If ``actor_future_xy`` or ``passable`` is malformed.
    """
    blocked = list(blocked_vertices) if blocked_vertices is not None else []
    fut, ok = _track_inputs(grid, actor_future_xy, passable)
    return _tracks(grid, [vp], [fut], ok, blocked, camera, apart=False)[0]


def _track_inputs(
    grid: Grid, actor_future_xy: np.ndarray, passable: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    fut = np.asarray(actor_future_xy, dtype=float)
    if fut.ndim != 2 or fut.shape[1] != 2 or len(fut) == 0 or not np.all(np.isfinite(fut)):
        raise SceneError(
            f"actor_future_xy must be a finite (S, 2) array with S >= 1, got shape {fut.shape}"
        )
    ok = np.asarray(passable)
    if ok.shape != (grid.n_vertices,) or ok.dtype != bool:
        raise SceneError(
            f"passable must be a flat bool mask of {grid.n_vertices} vertices, got shape {ok.shape}"
        )
    return fut, ok


def _tracks(
    grid: Grid,
    vps: Sequence[Viewpoint],
    futures: Sequence[np.ndarray],
    ok: np.ndarray,
    blocked: list[frozenset[int]],
    camera: Camera | None,
    *,
    apart: bool,
) -> tuple[tuple[int, ...], ...]:
    """The tracks of :func:`viewpoint_track`, built step by step for all viewpoints
    together (so each step's sight lines go in one batch); with ``apart`` track ``i``
    also avoids the cells of tracks ``0 .. i-1`` (:func:`viewpoint_tracks`)."""
    empty: frozenset[int] = frozenset()

    def blocked_at(k: int) -> frozenset[int]:
        return blocked[min(k, len(blocked) - 1)] if blocked else empty

    tracks = [[vp.vertex] for vp in vps]
    for k in range(len(futures[0]) - 1):
        actors = [(float(f[k + 1, 0]), float(f[k + 1, 1])) for f in futures]
        films = _filming(grid, camera, ok, [t[-1] for t in tracks], actors) if camera else None
        taken_now: set[int] = set()  # cells of the tracks before, at k and k + 1
        taken_next: set[int] = set()
        for i, (vp, track) in enumerate(zip(vps, tracks, strict=True)):
            cur = track[-1]
            b_now, b_next = blocked_at(k), blocked_at(k + 1)
            if apart:
                b_now, b_next = b_now | taken_now, b_next | taken_next
            tx, ty = actors[i][0] + vp.offset[0], actors[i][1] + vp.offset[1]
            options = [
                c
                for c in (cur, *grid.neighbours(cur))
                if ok[c] and c not in b_next and not (c != cur and c in b_now and cur in b_next)
            ]
            nxt = cur
            if films is not None:
                options = [c for c in options if films[i][c]] or options
            ideal = grid.vertex_of(tx, ty)
            if ideal in options:
                nxt = ideal
            elif options:
                best_d = math.inf
                for c in options:
                    cx, cy = grid.center(c)
                    d = (cx - tx) ** 2 + (cy - ty) ** 2
                    if d < best_d:
                        nxt, best_d = c, d
            track.append(nxt)
            taken_now.add(cur)
            taken_next.add(nxt)
    return tuple(tuple(t) for t in tracks)


def _filming(
    grid: Grid,
    camera: Camera,
    ok: np.ndarray,
    cells: Sequence[int],
    actors: Sequence[tuple[float, float]],
) -> list[dict[int, bool]]:
    """Per track, for its cell ``cells[i]`` and the passable neighbours, whether a
    camera on the cell's centre, yawed at ``actors[i]``, has it in range and in sight."""
    out: list[dict[int, bool]] = []
    pairs: list[tuple[int, int]] = []  # (track, cell) in range: their sight lines
    for i, cur in enumerate(cells):
        ax, ay = actors[i]
        row: dict[int, bool] = {}
        for c in (cur, *grid.neighbours(cur)):
            if ok[c]:
                cx, cy = grid.center(c)
                row[c] = camera.min_range <= math.hypot(ax - cx, ay - cy) <= camera.max_range
                if row[c]:
                    pairs.append((i, c))
        out.append(row)
    if pairs:
        seen = grid.lines_of_sight(
            grid.centers()[[c for _, c in pairs]], np.array([actors[i] for i, _ in pairs])
        )
        for (i, c), clear in zip(pairs, seen.tolist(), strict=True):
            out[i][c] = clear
    return out


def viewpoint_tracks(
    grid: Grid,
    vps: Sequence[Viewpoint],
    actor_future_xy: Sequence[np.ndarray],
    passable: np.ndarray,
    blocked_vertices: Sequence[frozenset[int]] | None = None,
    camera: Camera | None = None,
) -> tuple[tuple[int, ...], ...]:
    """Tracks of several viewpoints that stay apart: :func:`viewpoint_track` in order,
    each treating the tracks before it as moving obstacles.

    Two actors' viewpoints can want the same cell later on (their actors converge), so
    independent tracks may meet; here track ``i`` avoids, at every step, the cells of
    tracks ``0 .. i-1`` and swaps with them. The tracks are then pairwise vertex-disjoint
    at every step (ends included) unless a drone is boxed in with no option but to wait
    where another track arrives. The first track equals its independent one.

    Parameters
    ----------
    grid : Grid
    vps : sequence of Viewpoint
        Viewpoints on distinct vertices, in priority order (e.g. by drone).
    actor_future_xy : sequence of numpy.ndarray
        Per viewpoint, the ``(S, 2)`` positions [m] of its actor at steps ``0 .. S-1``
        (one common ``S``).
    passable : numpy.ndarray
        Flat bool mask of cells a drone may occupy.
    blocked_vertices : sequence of frozenset of int, optional
        As in :func:`viewpoint_track`, shared by all.
    camera : Camera, optional
        As in :func:`viewpoint_track`.

    Returns
    -------
    tuple of tuple of int
        One track per viewpoint.

    Raises
    ------
    SceneError
        If the inputs disagree in length or two viewpoints share a vertex.
    """
    if len(actor_future_xy) != len(vps):
        raise SceneError(f"got {len(vps)} viewpoints but {len(actor_future_xy)} actor tracks")
    starts = [v.vertex for v in vps]
    if len(set(starts)) != len(starts):
        raise SceneError(f"viewpoints must lie on distinct vertices, got {starts}")
    if not vps:
        return ()
    steps = len(actor_future_xy[0])
    if any(len(f) != steps for f in actor_future_xy):
        raise SceneError("actor tracks must all have the same number of steps")
    base = list(blocked_vertices) if blocked_vertices is not None else []
    inputs = [_track_inputs(grid, f, passable) for f in actor_future_xy]
    futures = [f for f, _ in inputs]
    return _tracks(grid, vps, futures, inputs[0][1], base, camera, apart=True)
