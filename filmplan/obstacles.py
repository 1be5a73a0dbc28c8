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
    for actor in actors:
        reach = actor.radius + drone_radius
        # Closing speed bound between cuts: drone at most one cell per step, actor its top speed.
        margin = 0.5 * (s + actor.max_speed * dt) / substeps
        ts = np.minimum(t0 + dt * np.arange(steps + 2), t_end)
        xy = actor.positions(ts)
        for k in range(steps + 1):
            a0, a1 = xy[k], xy[k + 1]
            window = reach + s + float(np.hypot(*(a1 - a0))) + margin
            near = np.flatnonzero(passable & (np.hypot(*(centers - 0.5 * (a0 + a1)).T) <= window))
            cell0, cell1 = grid.vertex_of(*a0), grid.vertex_of(*a1)
            if k > 0:
                d0 = np.hypot(*(centers[near] - a0).T)
                vert[k].update(int(v) for v in near[d0 < reach])
                if cell0 is not None:
                    vert[k].add(cell0)
            path = (
                actor.positions(ts[k] + frac * (ts[k + 1] - ts[k]))
                if ts[k + 1] > ts[k]
                else (np.repeat(a0[None, :], substeps + 1, axis=0))
            )
            # Every move (u, v) out of a near cell, waits included, checked at once.
            is_near = np.zeros(len(passable), dtype=bool)
            is_near[near] = True
            uv = all_moves[is_near[all_moves[:, 0]]]
            if not len(uv):
                continue
            cu, cv = centers[uv[:, 0]], centers[uv[:, 1]]
            drone = cu[:, None, :] + frac[None, :, None] * (cv - cu)[:, None, :]
            gap = np.min(np.hypot(drone[..., 0] - path[:, 0], drone[..., 1] - path[:, 1]), axis=1)
            hit = gap < reach + margin
            if cell0 is not None and cell1 is not None and cell0 != cell1:
                hit |= (uv[:, 0] == cell1) & (uv[:, 1] == cell0)
            edge[k].update(map(tuple, uv[hit].tolist()))
    # Past the horizon nothing is known and nothing is executed: the actors are released,
    # so a drone's cost-to-go is not made infinite by an actor predicted to stand in a
    # doorway at the horizon's end. (The empty entry is held forever.)
    vert.append(set())
    edge.append(set())
    return tuple(frozenset(b) for b in vert), tuple(frozenset(b) for b in edge)
