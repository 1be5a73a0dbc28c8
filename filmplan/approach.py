"""The approach: goal tracks that film on their way to the viewpoint.

The assignment gives a drone a viewpoint, and :func:`filmplan.viewpoints.viewpoint_tracks`
carries that viewpoint along with its actor over the horizon. Searched as they are,
routes reach those tracks by the shortest way, and a drone films nothing until it is on
its track: the ground it crosses is chosen by the search's tie-breaking, and behind an
obstacle more often than not.

Here each assigned drone's goal track starts at the drone instead. It is the walk, one
move a step, from the drone's cell to its viewpoint's track by the end of the horizon,
that films its actor at the most steps, and, among those, leaves the viewpoint's track
for the fewest steps (:func:`approach_track`). A camera films its actor from a cell when
the cell's centre is in horizontal range of the actor and has a clear sight line to it
(the viewpoints' margin, :data:`filmplan.viewpoints.SIGHT_MARGIN`); yaw is taken free.
The walk keeps out of the cells the actors hold and of the moves they block, and, drone
by drone (:func:`approach_tracks`), out of the tracks of the drones before it, so the
route search (Conflict-Based Search on goal tracks, unchanged) mostly finds them
conflict-free as they are.

With ``share`` (``approach: share``), a second pass walks each drone again around every
other drone's track: a step at which it does not film its actor is worth ``value``
(``planner.share_value``, 0.75) of one that does where the drone films, from there, an
actor no other drone films then (each drone's camera is counted on one actor a step:
its own where it films it, else the first unfilmed one it films), so that a drone still
on its way, or out of its own actor's sight, films the actors nobody else does (the
assignment's viewpoint may frame several). That walk may also end up to ``lag`` steps
(``planner.share_lag``) farther from its viewpoint's track than the nearest it can be,
each step behind costing a quarter of a step that films nothing: a drone on its way
lingers where it films what nobody else does (docs/filming.md, "Sharing walks that may
fall behind").

The walk is a shortest path in space-time by dynamic programming over the steps: every
cell a drone can be at, step by step, holds the least cost of a walk to it, and one
backward pass reads the walk. Only cells a drone can reach by then and still leave in
time for the track's end are looked at, and their sight lines go in one batch. The
programme's steps, and the pairing of each step's cells with its points, are loops
compiled by numba (:func:`_forward`, :func:`_pending`, :func:`_filming`): in numpy they
were many small array operations whose cost was mostly per call. The sight lines found
are kept for the next re-plan (:class:`Sights`), whose actors' tracks overlap this one's.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Collection, Sequence
from typing import Any

import numpy as np

from filmplan.grid import UNREACHABLE, Grid
from filmplan.obstacles import Blocks
from filmplan.scene import Camera
from filmplan.viewpoints import SIGHT_MARGIN

#: Moves in the order their ties are broken: wait, then the grid's E, W, N, S.
_MOVES = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))
_NONE = np.iinfo(np.int64).max // 4


def moves(grid: Grid) -> np.ndarray:
    """``(n_vertices, 5)``: for each vertex ``v``, the vertex a move into ``v`` comes from,
    per move of :data:`_MOVES` (wait first); -1 where that cell is off the map or an
    obstacle (the move set of every route search on the grid, run backwards: moves are
    symmetric)."""
    w, h = grid.width, grid.height
    jj, ii = np.divmod(np.arange(grid.n_vertices), w)
    free = ~grid.blocked.ravel()
    out = np.full((grid.n_vertices, len(_MOVES)), -1, dtype=np.int64)
    for j, (di, dj) in enumerate(_MOVES):
        a, b = ii - di, jj - dj
        inside = (a >= 0) & (a < w) & (b >= 0) & (b < h)
        u = np.where(inside, b * w + a, 0)
        out[:, j] = np.where(inside & free & free[u], u, -1)
    return out


def step_moves(into: np.ndarray, passable: np.ndarray, blocks: Blocks, steps: int) -> np.ndarray:
    """``(steps, n_vertices, 5)`` bool: per step ``k = 1 .. steps`` (entry ``k - 1``),
    whether the move of ``into`` arriving at ``v`` at ``k`` is allowed: ``v`` passable and not
    held by an actor at ``k``, the move not blocked from ``k - 1`` (a blocked edge,
    either way), and no swap with an actor (leaving a cell an actor enters at ``k`` for
    one it left). A walk ends at step ``steps`` and stays, so the last entry also keeps
    out the cells a drone may not stay on from then on (held or a blocked wait at a
    later step; past their ends, the blocks' last entries hold)."""
    blocked_v, blocked_e = blocks

    def at(seq: Sequence, k: int) -> frozenset:
        return seq[min(k, len(seq) - 1)] if seq else frozenset()

    n = into.shape[0]
    valid = (into >= 0) & passable[:, None] & passable[np.maximum(into, 0)]
    source = np.maximum(into, 0)
    out = []
    for k in range(1, steps + 1):
        ok = valid.copy()
        now = np.zeros(n, dtype=bool)
        now[list(at(blocked_v, k))] = True
        before = np.zeros(n, dtype=bool)
        before[list(at(blocked_v, k - 1))] = True
        ok[now] = False
        # Swaps: the source is held at k and the target was held at k - 1.
        ok[:, 1:] &= ~(before[:, None] & now[source[:, 1:]])
        edges = np.array(sorted(at(blocked_e, k - 1)), dtype=np.int64).reshape(-1, 2)
        # Blocked both ways, as the route search reads them.
        for u, v in (edges[:, 0], edges[:, 1]), (edges[:, 1], edges[:, 0]):
            rows, js = np.nonzero(into[v] == u[:, None])
            ok[v[rows], js] = False
        out.append(ok)
    if out:
        for k in range(steps + 1, max(len(blocked_v), len(blocked_e) + 1, steps + 1) + 1):
            stay = sorted(at(blocked_v, k) | {u for u, v in at(blocked_e, k - 1) if u == v})
            out[-1][stay] = False
    return np.stack(out) if out else np.zeros((0, *into.shape), dtype=bool)


def approach_track(
    grid: Grid,
    camera: Camera,
    into: np.ndarray,
    allowed: np.ndarray,
    start: int,
    first: int | None,
    goal: Sequence[int],
    actor_track: np.ndarray,
    reach: np.ndarray,
    taken_ends: Collection[int] = (),
    back: np.ndarray | None = None,
    others: Sequence[np.ndarray] | None = None,
    known: Sights | None = None,
    lag: int = 0,
    value: float = 0.5,
) -> tuple[int, ...] | None:
    """The walk from ``start`` (step 0) to ``goal``'s cell at the last step that films
    the actor at the most steps, then leaves ``goal`` for the fewest; None if none exists.

    When the drone cannot be on ``goal``'s last cell at the last step (too far, or the
    cell taken then), the walk ends on the nearest cell to it (grid distance) it can be
    at instead; when no cell it can reach is connected to that one, None.

    Parameters
    ----------
    grid : Grid
    camera : Camera
        Its horizontal range.
    into : numpy.ndarray
        :func:`moves` of ``grid``.
    allowed : numpy.ndarray
        ``(H, n_vertices, 5)``: per step ``1 .. H``, the allowed moves
        (:func:`step_moves`, with the cells and moves of the drones before taken out).
    start : int
        The drone's vertex at step 0.
    first : int or None
        The vertex at step 1 (a committed first move), or None.
    goal : sequence of int
        The goal track, one vertex a step (a shorter one holds its last vertex).
    actor_track : numpy.ndarray
        ``(H + 1, 2)`` positions [m] of the actor at steps ``0 .. H``.
    reach : numpy.ndarray
        A lower bound on each vertex's distance [steps] from ``start`` (a committed
        first move counted), to skip the cells the drone cannot be at.
    taken_ends : collection of int
        Cells the walk may not end on (the other drones' final goals: the route search
        needs them distinct).
    back : numpy.ndarray, optional
        The grid's distance map of ``goal``'s last cell (computed when not given).
    others : sequence of numpy.ndarray, optional
        Per step ``1 .. H``, ``(c, 2)`` positions [m] of other actors: a step that does
        not film the actor is worth ``value`` of one that does where the cell films one
        of them.
    known : Sights, optional
        The sight lines found so far, read and added to.
    lag : int
        Steps by which the walk may end farther from ``goal``'s last cell than the
        nearest cell it can be at, each costing ``(H + 1) // 2`` in the walk's units (a
        step that films nothing costs ``2 (H + 1)`` with ``others``, ``H + 1`` without).
        Where no walk ends that near, the walk is the one ``lag`` 0 gives.
    value : float
        With ``others``, what a step filming one of them is worth, as a share of a step
        filming the actor (0 to 1): it costs ``1 - value`` of a step that films nothing,
        rounded down in the walk's units.

    Returns
    -------
    tuple of int or None
        ``H + 1`` vertices, consecutive ones equal or 4-adjacent, from ``start`` to
        ``goal``'s cell (or the nearest the drone can reach) at step ``H``.
    """
    H = len(allowed)
    if back is None:
        back = grid.distance_maps([int(goal[min(H, len(goal) - 1)])])[0]
    # The walk ends as near the goal track's end as the drone can be by then: ``short``
    # steps from it (0: on it). Where actors or the drones before keep every such cell
    # taken at the last step, it ends as near as it can.
    short = int(back[reach <= H].min(initial=UNREACHABLE))
    if short >= UNREACHABLE:
        return None
    # No end the drone can be at is more than 2 H steps farther than the nearest.
    for slack in (short + min(lag, 2 * H), UNREACHABLE):
        cells = [np.flatnonzero((reach <= k) & (back <= H - k + slack)) for k in range(1, H + 1)]
        if first is not None:
            cells[0] = cells[0][cells[0] == first]
        cells[-1] = np.setdiff1d(cells[-1], np.fromiter(taken_ends, dtype=np.int64))
        # What a step costs where the cell does not film the own actor: more than leaving
        # the goal track at every step; with ``others``, 1 - value of that where it films
        # one (in units of half of it, so that value 0.5 costs H + 1 exactly).
        own = [actor_track[k][None] for k in range(1, H + 1)]
        films = _films(grid, camera, cells, own, known)
        if others is None:
            misses = [np.where(f, 0, H + 1) for f in films]
        else:
            more = _films(grid, camera, cells, others, known)
            other = int(2 * (H + 1) * (1.0 - value))
            misses = [
                np.where(f, 0, np.where(g, other, 2 * (H + 1)))
                for f, g in zip(films, more, strict=True)
            ]
        behind = (short, (H + 1) // 2) if lag and slack < UNREACHABLE else None
        walk = _walk(into, allowed, start, goal, cells, misses, back, behind)
        if walk is not None:
            return walk
    return None


def _walk(
    into: np.ndarray,
    allowed: np.ndarray,
    start: int,
    goal: Sequence[int],
    cells: Sequence[np.ndarray],
    misses: Sequence[np.ndarray],
    back: np.ndarray,
    behind: tuple[int, int] | None = None,
) -> tuple[int, ...] | None:
    """The least-cost walk of :func:`approach_track` through ``cells`` (per step, the
    vertices it may be at; ``misses``, what being on each costs for what it films, to
    which a step off the goal track adds 1), ending on the cell nearest the goal's end
    (``back``) it can be at; None if it can be at none by the last step. With ``behind``
    ``(nearest, price)``, it ends where its cost plus ``price`` per step of ``back``
    beyond ``nearest`` is least instead (the nearer end on ties)."""
    H = len(allowed)
    lens = np.array([len(at) for at in cells], dtype=np.int64)
    cost, parents = _compiled_forward()(
        into,
        np.asarray(allowed, dtype=np.bool_),
        start,
        np.concatenate([np.asarray(at, dtype=np.int64) for at in cells]),
        np.concatenate([[0], np.cumsum(lens)]),
        np.concatenate([np.asarray(c, dtype=np.int64) for c in misses]),
        np.array([goal[min(k, len(goal) - 1)] for k in range(1, H + 1)], dtype=np.int64),
    )
    ends = cells[-1][cost[cells[-1]] < _NONE]
    if not len(ends):
        return None
    if behind is None:
        walk = [int(ends[np.lexsort((cost[ends], back[ends]))[0]])]
    else:
        total = cost[ends] + behind[1] * np.maximum(back[ends] - behind[0], 0)
        walk = [int(ends[np.lexsort((back[ends], total))[0]])]
    for parent in parents[::-1]:
        walk.append(int(parent[walk[-1]]))
    return tuple(reversed(walk))


@functools.cache
def _compiled_forward() -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """:func:`_forward` compiled by numba and cached on disk (a walk's steps are many
    small array operations, whose cost in numpy was mostly per call)."""
    import numba

    return numba.njit(cache=True)(_forward)


def _forward(
    into: np.ndarray,
    allowed: np.ndarray,
    start: int,
    cells: np.ndarray,
    bounds: np.ndarray,
    misses: np.ndarray,
    goal: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled; the walk tests check it
    """:func:`_walk`'s dynamic programme: per step ``k = 1 .. H``, each cell
    ``cells[bounds[k - 1]:bounds[k]]`` takes the least cost of the cells a move of
    ``allowed[k - 1]`` arrives from (ties: the first move of :data:`_MOVES`) plus its
    ``misses`` entry and 1 off ``goal[k - 1]``. Returns the last step's costs
    ``(n_vertices,)`` (``_NONE``: not reachable) and ``(H, n_vertices)`` parents."""
    H, n = allowed.shape[0], into.shape[0]
    cost = np.full(n, _NONE, dtype=np.int64)
    cost[start] = 0
    parents = np.full((H, n), -1, dtype=np.int64)
    for k in range(H):
        fresh = np.full(n, _NONE, dtype=np.int64)
        for i in range(bounds[k], bounds[k + 1]):
            v = cells[i]
            best, parent = _NONE, into[v, 0]
            for j in range(into.shape[1]):
                if allowed[k, v, j]:
                    u = into[v, j]
                    c = cost[max(u, 0)]
                    if c < best:
                        best, parent = c, u
            if best < _NONE:
                fresh[v] = best + misses[i] + (1 if v != goal[k] else 0)
            parents[k, v] = parent
        cost = fresh
    return cost, parents


class Sights:
    """What :func:`_films` has found, per target point: row ``index[x, y]`` of ``table``
    ``(rows, n_vertices)`` int8 says whether the centre of each cell films the point (1),
    does not (0) or is not known yet (-1). A point's sight lines do not depend on which
    drone asks, nor when, so one re-plan's walks and counts share one (mutable).

    On a fixed map and camera they do not depend on the re-plan either: with
    ``previous`` (the last re-plan's), a point it had is taken over with what it knew.
    The actors' tracks of consecutive re-plans overlap, so most points recur; only one
    re-plan back is kept, so memory stays that of two re-plans' points."""

    def __init__(self, n_vertices: int, previous: Sights | None = None):
        self.index: dict[tuple[float, float], int] = {}
        self.points = np.zeros((0, 2))
        self.table = np.full((0, n_vertices), -1, dtype=np.int8)
        if previous is not None:
            previous.previous = None
        self.previous: Sights | None = previous

    def rows(self, points: np.ndarray) -> np.ndarray:
        """The rows of ``points`` ``(c, 2)`` [m], adding the new ones (all unknown)."""
        out = np.empty(len(points), dtype=np.int64)
        fresh: list[list[float]] = []
        old: list[tuple[int, int]] = []  # (row here, row in previous)
        before = {} if self.previous is None else self.previous.index
        for i, xy in enumerate(points.tolist()):
            key = (xy[0], xy[1])
            row = self.index.get(key)
            if row is None:
                row = self.index[key] = len(self.index)
                fresh.append(xy)
                if key in before:
                    old.append((row, before[key]))
            out[i] = row
        if fresh:
            used = len(self.index) - len(fresh)
            if len(self.index) > len(self.table):  # grow by doubling
                size = max(2 * len(self.table), len(self.index), 8)
                table = np.full((size, self.table.shape[1]), -1, dtype=np.int8)
                table[: len(self.table)] = self.table
                points = np.zeros((size, 2))
                points[:used] = self.points[:used]
                self.table, self.points = table, points
            self.points[used : used + len(fresh)] = fresh
            if old:
                here, there = np.array(old).T
                self.table[here] = self.previous.table[there]  # type: ignore[union-attr]
        return out


def _films(
    grid: Grid,
    camera: Camera,
    cells: Sequence[np.ndarray],
    targets: Sequence[np.ndarray],
    known: Sights | None = None,
) -> list[np.ndarray]:
    """Per step ``k = 1 .. H``, whether a camera on each of ``cells[k - 1]``'s centres
    films one of the points ``targets[k - 1]`` (``(c, 2)`` [m]: horizontal range, sight
    line with the viewpoints' margin), with one batch of the sight lines ``known`` does
    not hold yet (which then holds them too)."""
    known = Sights(grid.n_vertices) if known is None else known
    lens = np.array([len(at) for at in cells], dtype=np.int64)
    counts = np.array([len(pts) for pts in targets], dtype=np.int64)
    at = np.concatenate([np.asarray(c, dtype=np.int64) for c in cells]) if lens.sum() else None
    if at is None or not counts.sum():
        return [np.zeros(n, dtype=bool) for n in lens]
    rows = known.rows(np.concatenate([np.asarray(t, dtype=float).reshape(-1, 2) for t in targets]))
    bounds = np.concatenate([[0], np.cumsum(lens)])
    first = np.concatenate([[0], np.cumsum(counts)])
    pending, filming = _compiled_pairs()
    r, u = pending(at, bounds, rows, first, known.table)
    if len(r):
        c, x = grid.centers()[u], known.points[r]
        gap = np.hypot(c[:, 0] - x[:, 0], c[:, 1] - x[:, 1])
        near = (gap >= camera.min_range) & (gap <= camera.max_range)
        seen = np.zeros(len(r), dtype=np.int8)
        if near.any():
            seen[near] = grid.lines_of_sight(c[near], x[near], SIGHT_MARGIN)
        known.table[r, u] = seen
    return np.split(filming(at, bounds, rows, first, known.table), bounds[1:-1])


@functools.cache
def _compiled_pairs() -> tuple[Callable[..., tuple[np.ndarray, np.ndarray]], Callable[..., Any]]:
    """:func:`_pending` and :func:`_filming` compiled by numba and cached on disk."""
    import numba

    return numba.njit(cache=True)(_pending), numba.njit(cache=True)(_filming)


def _pending(
    at: np.ndarray, bounds: np.ndarray, rows: np.ndarray, first: np.ndarray, table: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled; the walk tests check it
    """The (row, cell) pairs of :func:`_films` that ``table`` does not know (-1), each
    once (marked -2 until the caller fills them in): step ``s`` pairs each of its cells
    ``at[bounds[s]:bounds[s + 1]]`` with each of its points ``rows[first[s]:first[s + 1]]``."""
    total = 0
    for s in range(len(bounds) - 1):
        total += (bounds[s + 1] - bounds[s]) * (first[s + 1] - first[s])
    out_r = np.empty(total, dtype=np.int64)
    out_v = np.empty(total, dtype=np.int64)
    m = 0
    for s in range(len(bounds) - 1):
        for i in range(bounds[s], bounds[s + 1]):
            v = at[i]
            for p in range(first[s], first[s + 1]):
                r = rows[p]
                if table[r, v] == -1:
                    table[r, v] = -2
                    out_r[m], out_v[m] = r, v
                    m += 1
    return out_r[:m], out_v[:m]


def _filming(
    at: np.ndarray, bounds: np.ndarray, rows: np.ndarray, first: np.ndarray, table: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled; the walk tests check it
    """Per cell of :func:`_pending`'s pairs, whether ``table`` says it films one of its
    step's points."""
    hit = np.zeros(len(at), dtype=np.bool_)
    for s in range(len(bounds) - 1):
        for i in range(bounds[s], bounds[s + 1]):
            for p in range(first[s], first[s + 1]):
                if table[rows[p], at[i]] > 0:
                    hit[i] = True
                    break
    return hit


def approach_tracks(
    grid: Grid,
    camera: Camera,
    passable: np.ndarray,
    starts: Sequence[int],
    firsts: Sequence[int | None] | None,
    goals: Sequence[Sequence[int]],
    actors: Sequence[int | None],
    actor_tracks: np.ndarray,
    blocks: Blocks,
    reach: np.ndarray,
    share: bool = False,
    lag: int = 0,
    value: float = 0.5,
    known: Sights | None = None,
) -> tuple[list[tuple[int, ...]], tuple[bool, ...]]:
    """Each drone with an actor to approach gets :func:`approach_track` as its goal track,
    drone by drone, each keeping out of the cells of the tracks before it and of the
    hovering drones' (from the step each drone can be on them) and of swaps with them,
    and ending on no other drone's final goal; the others keep theirs. With ``share``,
    each walk is walked again, in drone order, around every other drone's track, also
    filming the actors no other drone films (module notes).

    Parameters
    ----------
    grid, camera, passable
        The map, the camera and the cells a drone may occupy.
    starts : sequence of int
        The drones' vertices at step 0.
    firsts : sequence of int or None, or None
        Committed first moves (None: none).
    goals : sequence of sequence of int
        The goal tracks from the assignment (:func:`filmplan.simulate.goal_tracks`).
    actors : sequence of int or None
        Per drone, the actor it films on its way (None: it keeps its goal track).
    actor_tracks : numpy.ndarray
        ``(n, H + 1, 2)`` positions [m] of the actors over the horizon.
    blocks : Blocks
        The actors' blocked vertices and moves (:func:`filmplan.obstacles.actor_blocks`).
    reach : numpy.ndarray
        ``(m, n_vertices)`` lower bounds on each drone's distance [steps] to each vertex.
    share : bool
        Walk again to film, on the way, the actors no other drone films.
    lag : int
        With ``share``, the steps by which each second walk may end farther from its
        goal than it could (:func:`approach_track`'s ``lag``).
    value : float
        With ``share``, what a step filming an actor no other drone films is worth to a
        second walk, as a share of a step filming its own (:func:`approach_track`).
    known : Sights, optional
        The sight lines found so far (a new :class:`Sights` of ``grid`` when not given:
        the online loop passes one taking over the last re-plan's), read and added to.

    Returns
    -------
    goals : list of tuple of int
    approached : tuple of bool
        Per drone, whether its goal track is now its approach.
    """
    H = actor_tracks.shape[1] - 1
    into = moves(grid)
    base = step_moves(into, np.asarray(passable, dtype=bool), blocks, H)
    allowed = base.copy() if share else base
    out = [tuple(int(v) for v in g) for g in goals]
    for d, g in enumerate(out):
        if actors[d] is None:
            _take(into, allowed, g, reach[d])
    approached = [False] * len(out)
    backs = grid.distance_maps([g[min(H, len(g) - 1)] for g in out])
    if known is None:  # every walk and count of this re-plan shares them
        known = Sights(grid.n_vertices)

    def walk(
        d: int, allowed: np.ndarray, others: Sequence[np.ndarray] | None = None
    ) -> tuple[int, ...] | None:
        """Drone ``d``'s walk through ``allowed``, ending on no other drone's end."""
        return approach_track(
            grid,
            camera,
            into,
            allowed,
            int(starts[d]),
            None if firsts is None else firsts[d],
            goals[d],
            actor_tracks[actors[d]],
            reach[d],
            {int(h[-1]) for e, h in enumerate(out) if e != d},
            backs[d],
            others,
            known,
            0 if others is None else lag,
            value,
        )

    for d in range(len(out)):
        if actors[d] is not None:
            got = walk(d, allowed)
            if got is not None:
                out[d] = got
                approached[d] = True
            _take(into, allowed, out[d], reach[d])
    if not share:
        return out, tuple(approached)
    # Second pass: each walked drone, in order, walked again around every other drone's
    # track, a step that does not film its own actor worth ``value`` of one that does
    # where it films an actor no other drone films then. A drone that cannot come within
    # range of such an actor (its cells at step k lie within k cells of its start) keeps
    # its walk.
    n = actor_tracks.shape[0]
    filmed = np.stack(
        [_filmed(grid, camera, t, actors[d], actor_tracks, known=known) for d, t in enumerate(out)]
    )
    here = grid.centers()[np.asarray(starts, dtype=np.int64)]
    steps = np.arange(1, H + 1)
    for d in range(len(out)):
        if not approached[d]:
            continue
        # (H, n): the actors another drone films at each step, and those it could reach.
        by_others = np.zeros((H, n), dtype=bool)
        for e in range(len(out)):
            if e != d:
                k = np.flatnonzero(filmed[e, 1:] >= 0)
                by_others[k, filmed[e, 1 + k]] = True
        gap = np.hypot(*(actor_tracks[:, 1:] - here[d]).transpose(2, 0, 1)).T  # (H, n)
        near = gap <= camera.max_range + grid.cell_size * (steps[:, None] + 1)
        wanted = ~by_others & near
        wanted[:, actors[d]] = False
        if not wanted.any():
            continue
        ids = [np.flatnonzero(row) for row in wanted]
        mine = base.copy()
        for e, track in enumerate(out):
            if e != d:
                _take(into, mine, track, reach[e])
        got = walk(d, mine, [actor_tracks[i, k] for k, i in enumerate(ids, 1)])
        if got is not None:
            out[d] = got
            filmed[d] = _filmed(grid, camera, got, actors[d], actor_tracks, ids, known)
    return out, tuple(approached)


def _filmed(
    grid: Grid,
    camera: Camera,
    track: Sequence[int],
    actor: int | None,
    actor_tracks: np.ndarray,
    others: Sequence[np.ndarray] = (),
    known: Sights | None = None,
) -> np.ndarray:
    """``(H + 1,)``: per step, the actor a camera on ``track`` is counted on: its own
    ``actor`` where it films it, else the first of ``others[k - 1]`` (actor indices) it
    films, else -1 (and -1 at step 0)."""
    H = actor_tracks.shape[1] - 1
    out = np.full(H + 1, -1, dtype=np.int64)
    if actor is None:
        return out
    # One cell and one target per (step, candidate), the own actor first.
    cand = [(k, a) for k in range(1, H + 1) for a in (actor, *(others[k - 1] if others else ()))]
    cells = [np.array([track[min(k, len(track) - 1)]]) for k, _ in cand]
    films = _films(grid, camera, cells, [actor_tracks[a, k][None] for k, a in cand], known)
    for (k, a), f in zip(cand, films, strict=True):
        if f[0] and out[k] < 0:
            out[k] = a
    return out


def _take(into: np.ndarray, allowed: np.ndarray, track: Sequence[int], reach: np.ndarray) -> None:
    """Take ``track``'s cells and the swaps with it out of ``allowed`` (:func:`step_moves`),
    from the step the drone can be on them (``reach``)."""
    k = np.arange(1, len(allowed) + 1)
    path = np.asarray(track, dtype=np.int64)
    v, u = path[np.minimum(k, len(path) - 1)], path[np.minimum(k - 1, len(path) - 1)]
    on = reach[v] <= k
    allowed[k[on] - 1, v[on]] = False
    swap = on & (u != v)
    row, j = np.nonzero(into[u[swap]] == v[swap][:, None])
    allowed[k[swap][row] - 1, u[swap][row], j] = False
