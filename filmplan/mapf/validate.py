"""Independent check of multi-agent paths: the oracle every planner test trusts.

This module deliberately shares no code with the planners (it imports only the grid):
it recomputes adjacency from cell coordinates, walks time step by step, and reports
every broken rule as one line of text. Rules (docs/formats/mapf.md, plus the filming loop):

- a path starts on its agent's start and ends on its last goal-track vertex;
- every step is a wait or a move to one of the 4 neighbouring cells;
- every vertex is inside the map, free and passable;
- no two agents share a vertex at a step, no two agents swap along an edge;
- no agent is on a vertex of ``blocked_vertices[k]`` at step ``k`` nor moves along an
  edge of ``blocked_edges[k]`` (either direction) from ``k`` to ``k + 1``; past the end
  of either sequence its last entry holds forever.

After its path ends an agent stays on its last vertex forever; the rules apply to that
too. :func:`validate_on` checks the same rules on any environment's graph, from the
environment's description (its move lists, obstacles and first moves), first moves
included.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from collections.abc import Set as AbstractSet
from typing import TYPE_CHECKING

import numpy as np

from filmplan.grid import Grid

if TYPE_CHECKING:
    from filmplan.mapf.env import Environment

__all__ = ["validate_paths", "validate_on", "join_times"]


def _at(path: Sequence[int], k: int) -> int:
    return path[k] if k < len(path) else path[-1]


def _held(entries: Sequence[frozenset], k: int) -> frozenset:
    return entries[k] if k < len(entries) else entries[-1]


def validate_paths(
    grid: Grid,
    starts: Sequence[int],
    goals: Sequence[Sequence[int]],
    paths: Sequence[Sequence[int]],
    *,
    blocked_vertices: Sequence[Iterable[int]] = (),
    blocked_edges: Sequence[Iterable[tuple[int, int]]] = (),
    passable: Sequence[bool] | np.ndarray | None = None,
) -> list[str]:
    """Every rule the paths break, one message each; empty when they are valid.

    Parameters
    ----------
    grid : Grid
        The map; vertex ``v = j * width + i``.
    starts : sequence of int
        Start vertex of each agent.
    goals : sequence of sequence of int
        Goal track of each agent (a static goal is a track of length 1).
    paths : sequence of sequence of int
        One vertex per step from ``k = 0`` per agent.
    blocked_vertices, blocked_edges : sequence, optional
        Moving obstacles, indexed by step ``k`` (see module docstring).
    passable : array_like of bool, optional
        Flat mask of the cells agents may use; default every free cell.

    Returns
    -------
    list of str
        Messages such as ``"agent 0: jump from (0, 0) to (2, 0) at step 0"``.

    Examples
    --------
    >>> g = Grid.from_rows(["..."])
    >>> validate_paths(g, [0, 2], [[2], [0]], [[0, 1, 2], [2, 1, 0]])
    ['agents 0 and 1: both on (1, 0) at step 1']
    """
    width, n = grid.width, grid.n_vertices
    free = ~np.asarray(grid.blocked, dtype=bool).ravel()
    if passable is not None:
        free = free & np.asarray(passable, dtype=bool).ravel()
    bv = [frozenset(int(v) for v in s) for s in blocked_vertices]
    be = [frozenset((int(u), int(v)) for u, v in s) for s in blocked_edges]

    def cell(v: int) -> tuple[int, int]:
        return (v % width, v // width)

    errors: list[str] = []
    if not len(starts) == len(goals) == len(paths):
        counts = f"{len(starts)} starts, {len(goals)} goal tracks and {len(paths)} paths"
        return [f"{counts} differ in number"]
    for a, path in enumerate(paths):
        if len(path) == 0:
            errors.append(f"agent {a}: empty path")
    if errors:
        return errors
    for a, path in enumerate(paths):
        if any(not 0 <= int(v) < n for v in path):
            errors.append(f"agent {a}: vertex outside the map")
    if errors:
        return errors

    # Past every path's end and both obstacle sequences' ends nothing changes any more,
    # so the last of these steps stands for all later ones.
    horizon = max(max(len(p) for p in paths), len(bv), len(be))
    for a, (path, start, track) in enumerate(zip(paths, starts, goals, strict=True)):
        if path[0] != start:
            errors.append(f"agent {a}: starts on {cell(path[0])}, not on its start {cell(start)}")
        if len(track) == 0:
            errors.append(f"agent {a}: empty goal track")
        elif path[-1] != track[-1]:
            errors.append(f"agent {a}: ends on {cell(path[-1])}, not on its goal {cell(track[-1])}")
        for k, v in enumerate(path):
            if not free[v]:
                errors.append(f"agent {a}: on blocked or non-passable cell {cell(v)} at step {k}")
        for k in range(len(path) - 1):
            (i0, j0), (i1, j1) = cell(path[k]), cell(path[k + 1])
            if abs(i0 - i1) + abs(j0 - j1) > 1:
                errors.append(f"agent {a}: jump from {(i0, j0)} to {(i1, j1)} at step {k}")
        for k in range(horizon):
            v = _at(path, k)
            if bv and v in _held(bv, k):
                errors.append(f"agent {a}: on moving obstacle at {cell(v)} at step {k}")
            w = _at(path, k + 1)
            if be:  # waits (v == w) included
                edges = _held(be, k)
                if (v, w) in edges or (w, v) in edges:
                    errors.append(
                        f"agent {a}: moves {cell(v)} -> {cell(w)} along a blocked edge at step {k}"
                    )
    return errors + _pair_errors(paths, horizon, cell)


def _pair_errors(
    paths: Sequence[Sequence[int]],
    horizon: int,
    name: Callable[[int], object],
    near: Sequence[AbstractSet[int]] | None = None,
    sweeps: Mapping[tuple[int, int], AbstractSet[tuple[int, int]]] | None = None,
) -> list[str]:
    """The rules between two agents: one vertex, a swap, and the conflict relation
    (``near``, ``sweeps``) when given; vertices written by ``name``."""
    errors = []
    for a in range(len(paths)):
        for b in range(a + 1, len(paths)):
            pa, pb = paths[a], paths[b]
            for k in range(horizon):
                va, vb = _at(pa, k), _at(pb, k)
                if va == vb:
                    errors.append(f"agents {a} and {b}: both on {name(va)} at step {k}")
                elif _at(pa, k + 1) == vb and _at(pb, k + 1) == va:
                    errors.append(f"agents {a} and {b}: swap {name(va)} <-> {name(vb)} at step {k}")
                if near is not None and vb in near[va]:
                    errors.append(f"agents {a} and {b}: on conflicting {va} and {vb} at step {k}")
                ma, mb = (va, _at(pa, k + 1)), (vb, _at(pb, k + 1))
                if sweeps is not None and mb in sweeps.get(ma, ()):
                    errors.append(f"agents {a} and {b}: conflicting moves {ma}, {mb} at step {k}")
    return errors


def validate_on(env: Environment, paths: Sequence[Sequence[int]]) -> list[str]:
    """Every rule of ``env`` the paths break, one message each; empty when valid.

    The rules of any :class:`~filmplan.mapf.env.Environment`, read from its description
    alone (not from a solver): one path per agent from its start to its final goal, each
    step a move of :attr:`~filmplan.mapf.env.Environment.moves` (or a wait), off the
    moving obstacles, the first moves kept, no two agents on one vertex or swapping, and
    none on vertices or making moves that the conflict relation forbids together.

    Examples
    --------
    >>> from filmplan.mapf.env import GraphEnvironment
    >>> env = GraphEnvironment([[1], [0, 2], [1]], starts=[0, 2], goals=[[2], [0]])
    >>> validate_on(env, [[0, 1, 2], [2, 1, 0]])
    ['agents 0 and 1: both on 1 at step 1']
    """
    if len(paths) != env.n_agents or any(len(p) == 0 for p in paths):
        return [f"{env.n_agents} agents need {env.n_agents} non-empty paths, got {len(paths)}"]
    moves, bv, be = env.moves, env.blocked_vertices, env.blocked_edges
    near, sweeps = env.vertex_conflicts, env.edge_conflicts
    n = env.n_vertices
    errors: list[str] = []
    horizon = max(max(len(p) for p in paths), len(bv), len(be), 2)
    for a, path in enumerate(paths):
        if any(not 0 <= int(v) < n for v in path):
            errors.append(f"agent {a}: vertex outside the graph")
            continue
        if path[0] != env.starts[a]:
            errors.append(f"agent {a}: starts on {path[0]}, not on {env.starts[a]}")
        if path[-1] != env.goals[a][-1]:
            errors.append(f"agent {a}: ends on {path[-1]}, not on {env.goals[a][-1]}")
        first = env.first_moves[a]
        if first is not None and _at(path, 1) != first:
            errors.append(f"agent {a}: at {_at(path, 1)} at step 1, committed to {first}")
        for k in range(horizon):
            v, w = _at(path, k), _at(path, k + 1)
            if w not in moves[v]:
                errors.append(f"agent {a}: {v} -> {w} at step {k} is not a move")
            if bv and v in _held(bv, k):
                errors.append(f"agent {a}: on moving obstacle at {v} at step {k}")
            if be and (v, w) in _held(be, k):
                errors.append(f"agent {a}: {v} -> {w} along a blocked edge at step {k}")
    return errors + _pair_errors(paths, horizon, str, near, sweeps)


def join_times(goals: Sequence[Sequence[int]], paths: Sequence[Sequence[int]]) -> list[int | None]:
    """Cost of each path: the first step from which it is on its goal track for good.

    Parameters
    ----------
    goals : sequence of sequence of int
        Goal track of each agent; past its end the goal is its last vertex.
    paths : sequence of sequence of int
        Path of each agent; past its end the agent is on its last vertex.

    Returns
    -------
    list of (int or None)
        Join time [steps] of each agent; None if its path never joins the track.

    Examples
    --------
    >>> join_times([[2], [5, 4, 3]], [[0, 1, 2, 2], [5, 4, 3]])
    [2, 0]
    """
    out: list[int | None] = []
    for track, path in zip(goals, paths, strict=True):
        end = max(len(track), len(path)) - 1
        if _at(path, end) != _at(track, end):
            out.append(None)
            continue
        k = end
        while k > 0 and _at(path, k - 1) == _at(track, k - 1):
            k -= 1
        out.append(k)
    return out
