"""Actors as moving obstacles for the route search.

Turns the actors' predicted motion over a horizon into the space-time blocks that the
MAPF environment understands: vertex blocks ``(v, k)`` and move blocks ``(u, v, k)`` (the
move from step ``k`` to ``k + 1``, waits ``u == v`` included). A block is set when

- the drone disc at the centre of ``v`` at step ``k`` would meet an actor disc, or an
  actor stands in that cell (a drone never shares a cell with an actor);
- the drone flying in a straight line from the centre of ``u`` to the centre of ``v``
  during the step would meet an actor disc at any instant, or the move swaps cells with
  an actor.

The in-step check is exact up to a stated margin: the step is cut into ``substeps`` and
the clearance is widened by the largest distance the drone and the actor can close between
two cuts, so a move that passes is collision-free at every instant, not only at samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from filmplan.grid import Grid
from filmplan.scene import Actor

__all__ = ["Blocks", "actor_blocks"]

#: Per step, the vertices and the moves the actors block (what
#: :class:`~filmplan.mapf.GridEnvironment` takes as ``blocked_vertices``, ``blocked_edges``).
Blocks = tuple[tuple[frozenset[int], ...], tuple[frozenset[tuple[int, int]], ...]]


def actor_blocks(
    grid: Grid,
    actors: Sequence[Actor],
    t0: float,
    dt: float,
    steps: int,
    drone_radius: float,
    passable: np.ndarray,
    substeps: int = 16,
) -> Blocks:
    """Space-time blocks caused by actors over ``steps`` steps from ``t0``.

    Parameters
    ----------
    grid : Grid
    actors : tuple of Actor
    t0 : float
        Time of step 0 [s].
    dt : float
        Step length [s].
    steps : int
        Horizon in steps. Entry ``steps`` of the move blocks treats the actors as standing
        still after ``t0 + steps * dt``; after that the actors block nothing (see Returns).
    drone_radius : float
        [m].
    passable : numpy.ndarray
        Flat bool mask of cells drones may use; only moves between passable cells matter.
    substeps : int
        Cuts per step for the in-step clearance check.

    Returns
    -------
    blocked_vertices : tuple of frozenset of int
        ``steps + 2`` entries, entry ``k`` the vertices blocked at step ``k``. Entry 0 is
        empty (the drones' positions at ``t0`` are given, not chosen), and so is the last,
        which the route search holds for every later step.
    blocked_edges : tuple of frozenset of (int, int)
        ``steps + 2`` entries, entry ``k`` the moves ``(u, v)`` blocked from ``k`` to
        ``k + 1`` (entry ``steps`` with the actors standing still; the last empty).
    """
    s = grid.cell_size
    centers = grid.centers()
    vert: list[set[int]] = [set() for _ in range(steps + 1)]
    edge: list[set[tuple[int, int]]] = [set() for _ in range(steps + 1)]
    frac = np.linspace(0.0, 1.0, substeps + 1)
    t_end = t0 + steps * dt
    # The moves (u, v) between passable cells, waits included, by u then grid order.
    all_moves = np.array(
        [
            (u, v)
            for u in np.flatnonzero(passable).tolist()
            for v in (u, *grid.neighbours(u))
            if passable[v]
        ],
        dtype=np.int64,
    ).reshape(-1, 2)
    first_move = np.searchsorted(all_moves[:, 0], np.arange(len(passable)))
    n_moves = np.searchsorted(all_moves[:, 0], np.arange(len(passable)), side="right") - first_move
    for actor in actors:
        reach = actor.radius + drone_radius
        # Closing speed bound between cuts: drone at most one cell per step, actor its top speed.
        margin = 0.5 * (s + actor.max_speed * dt) / substeps
        ts = np.minimum(t0 + dt * np.arange(steps + 2), t_end)
        xy = actor.positions(ts)
        # Every step k at once (rows), with the arithmetic of one step at a time.
        a0, a1 = xy[:-1], xy[1:]
        # A move out of cell u can meet the actor only if u's centre is within
        # reach + margin + s of some point p of the actor's path in the step, and p is
        # within half the path's length (at most max_speed * step) of the midpoint of
        # a0 and a1: half the length bounds an actor that turns within the step, where
        # the chord alone does not.
        chord = np.hypot(a1[:, 0] - a0[:, 0], a1[:, 1] - a0[:, 1])
        window = reach + s + np.maximum(chord, 0.5 * actor.max_speed * np.diff(ts)) + margin
        mid = 0.5 * (a0 + a1)
        # Distances only to the cells of a box around each step's midpoint that holds
        # every cell within the window (a cell outside is farther than the window in x or
        # y alone); the same values as to all cells, at a fraction of the cost.
        r = int(math.ceil(float(window.max()) / s)) + 1
        di, dj = (x.ravel() for x in np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1)))
        ci = np.floor(mid[:, 0] / s).astype(np.int64)[:, None] + di[None, :]
        cj = np.floor(mid[:, 1] / s).astype(np.int64)[:, None] + dj[None, :]
        box, inside = grid.cell_vertices(ci, cj)
        c = centers[box]
        d_mid = np.hypot(c[..., 0] - mid[:, 0, None], c[..., 1] - mid[:, 1, None])
        near = inside & passable[box] & (d_mid <= window[:, None])  # (steps + 1, box)
        d0 = np.hypot(c[..., 0] - a0[:, 0, None], c[..., 1] - a0[:, 1, None])
        cells = [(grid.vertex_of(*xy[k]), grid.vertex_of(*xy[k + 1])) for k in range(steps + 1)]
        for k in range(1, steps + 1):
            vert[k].update(box[k][near[k] & (d0[k] < reach)].tolist())
            here = cells[k][0]
            if here is not None:
                vert[k].add(here)
        # The actor's path within each step, and every move (u, v) out of a near cell,
        # waits included, against it.
        path = actor.positions(
            (ts[:-1, None] + frac[None, :] * (ts[1:] - ts[:-1])[:, None]).ravel()
        )
        path = path.reshape(steps + 1, substeps + 1, 2)
        ks, slot = np.nonzero(near)
        us = box[ks, slot]
        count = n_moves[us]
        row = np.repeat(np.arange(len(us)), count)
        ks = ks[row]
        uv = all_moves[
            first_move[us][row] + np.arange(len(row)) - np.repeat(np.cumsum(count) - count, count)
        ]
        cu, cv = centers[uv[:, 0]], centers[uv[:, 1]]
        drone = cu[:, None, :] + frac[None, :, None] * (cv - cu)[:, None, :]
        gap = np.min(
            np.hypot(drone[..., 0] - path[ks, :, 0], drone[..., 1] - path[ks, :, 1]), axis=1
        )
        hit = gap < reach + margin
        c0 = np.array([-1 if c is None or d is None else c for c, d in cells])
        c1 = np.array([-1 if c is None or d is None else d for c, d in cells])
        swap = (c0[ks] != c1[ks]) & (c0[ks] >= 0)
        hit |= swap & (uv[:, 0] == c1[ks]) & (uv[:, 1] == c0[ks])
        for k, u, v in zip(ks[hit].tolist(), *uv[hit].T.tolist(), strict=True):
            edge[k].add((u, v))
    # Past the horizon nothing is known and nothing is executed: the actors are released,
    # so a drone's cost-to-go is not made infinite by an actor predicted to stand in a
    # doorway at the horizon's end. (The empty entry is held forever.)
    vert.append(set())
    edge.append(set())
    return tuple(frozenset(b) for b in vert), tuple(frozenset(b) for b in edge)
