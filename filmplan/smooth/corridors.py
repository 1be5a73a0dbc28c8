"""Safe corridors: axis-aligned free boxes around the segments of a grid route.

Each move ``route[k] -> route[k + 1]`` (or wait) of a route gets one box. The box starts as
the bounding box of the move's two cells and grows one row or column of cells at a time,
in the order -x, +x, -y, +y, round robin, while the new cells are inside the map and free
and at most ``max_grow`` cells per side. It is then shrunk by the drone radius, so a disc
of that radius centred anywhere in the box touches only free cells. This is the grid
version of the safe flight corridors of Hönig et al. (T-RO 2018) and Liu et al. (RA-L 2017).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from filmplan.errors import SceneError
from filmplan.grid import Grid

__all__ = ["Box", "check_route", "free_box", "safe_boxes"]

#: One corridor box ``(lo_xy, hi_xy)``: two read-only ``(2,)`` arrays [m].
Box = tuple[np.ndarray, np.ndarray]


class NoFreeBox(Exception):
    """No free box holds the given cells: their bounding box has a blocked cell.

    An answer of :func:`free_box`, not an input error, so it is no ``FilmplanError``:
    a caller that probes for a box catches it; one that was sure of a box lets it
    propagate as the defect it then is (the command line does not turn it into a
    one-line input error).
    """


def check_route(grid: Grid, route: Sequence[int]) -> list[int]:
    """The route's vertices as ints; raises :class:`SceneError` unless it has two steps or
    more, each a free cell of ``grid``, and every move is a 4-connected one or a wait."""
    verts = [int(v) for v in route]
    if len(verts) < 2:
        raise SceneError(f"route must have at least 2 steps, got {len(verts)}")
    for k, v in enumerate(verts):
        if not 0 <= v < grid.n_vertices:
            raise SceneError(
                f"route[{k}] = {v} is not a vertex of the {grid.width}x{grid.height} grid"
            )
        if grid.blocked.ravel()[v]:
            raise SceneError(f"route[{k}] = {v} is a blocked cell {grid.cell(v)}")
    for k in range(len(verts) - 1):
        (i0, j0), (i1, j1) = grid.cell(verts[k]), grid.cell(verts[k + 1])
        if abs(i0 - i1) + abs(j0 - j1) > 1:
            raise SceneError(
                f"route[{k}] -> route[{k + 1}] ({(i0, j0)} -> {(i1, j1)}) is not a "
                "4-connected move or a wait"
            )
    return verts


def safe_boxes(grid: Grid, route: Sequence[int], radius: float, *, max_grow: int = 2) -> list[Box]:
    """Free axis-aligned boxes, one per move of ``route``.

    Parameters
    ----------
    grid : Grid
        The occupancy grid.
    route : sequence of int
        Vertices, one per step (row 0 the start, waits explicit); consecutive vertices
        must be equal or 4-adjacent free cells.
    radius : float
        Drone collision radius [m]; must be below half a cell so the shrunk box still
        holds the cell centres.
    max_grow : int, optional
        Most cells a box grows on each side beyond the move's two cells.

    Returns
    -------
    list of (numpy.ndarray, numpy.ndarray)
        ``len(route) - 1`` boxes ``(lo_xy, hi_xy)`` [m]. Every box, grown by ``radius``,
        covers only free cells, and contains the centres of both cells of its move.

    Raises
    ------
    SceneError
        If the route is too short, leaves the grid, enters a blocked cell or jumps, or
        if ``radius`` is negative or not below half a cell.

    Examples
    --------
    >>> g = Grid.from_rows(["...", ".@.", "..."])
    >>> lo, hi = safe_boxes(g, [0, 1], radius=0.25)[0]
    >>> lo.tolist(), hi.tolist()
    ([0.25, 0.25], [2.75, 0.75])
    """
    if not (0.0 <= radius < 0.5 * grid.cell_size):
        raise SceneError(
            f"radius must be in [0, cell_size/2) = [0, {0.5 * grid.cell_size:g}) m, got {radius!r}"
        )
    if max_grow < 0:
        raise SceneError(f"max_grow must be >= 0, got {max_grow}")
    verts = check_route(grid, route)
    return [
        free_box(grid, {a, b}, radius, max_grow=max_grow)
        for a, b in zip(verts[:-1], verts[1:], strict=True)
    ]


def free_box(grid: Grid, cells: set[int], radius: float, *, max_grow: int = 2) -> Box:
    """The free box grown from the bounding box of ``cells`` and shrunk by ``radius``.

    Parameters
    ----------
    grid : Grid
    cells : set of int
        Vertices whose bounding box (in cells) must be free.
    radius : float
        Shrink [m].
    max_grow : int
        Most cells the box grows per side.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``(lo_xy, hi_xy)`` [m], read-only.

    Raises
    ------
    NoFreeBox
        If the bounding box of ``cells`` holds a blocked cell.
    """
    free = ~grid.blocked
    w, h, s = grid.width, grid.height, grid.cell_size
    ij = [grid.cell(int(v)) for v in cells]
    lo_i, hi_i = min(i for i, _ in ij), max(i for i, _ in ij)
    lo_j, hi_j = min(j for _, j in ij), max(j for _, j in ij)
    if not free[lo_j : hi_j + 1, lo_i : hi_i + 1].all():
        raise NoFreeBox(f"the bounding box of cells {sorted(ij)} holds a blocked cell")
    grown = [0, 0, 0, 0]
    blocked_side = [False, False, False, False]
    while not all(blocked_side):
        for side in range(4):
            if blocked_side[side] or grown[side] >= max_grow:
                blocked_side[side] = True
                continue
            if side == 0:
                ok = lo_i - 1 >= 0 and free[lo_j : hi_j + 1, lo_i - 1].all()
            elif side == 1:
                ok = hi_i + 1 < w and free[lo_j : hi_j + 1, hi_i + 1].all()
            elif side == 2:
                ok = lo_j - 1 >= 0 and free[lo_j - 1, lo_i : hi_i + 1].all()
            else:
                ok = hi_j + 1 < h and free[hi_j + 1, lo_i : hi_i + 1].all()
            if not ok:
                blocked_side[side] = True
                continue
            grown[side] += 1
            if side == 0:
                lo_i -= 1
            elif side == 1:
                hi_i += 1
            elif side == 2:
                lo_j -= 1
            else:
                hi_j += 1
    lo = np.array([lo_i * s + radius, lo_j * s + radius])
    hi = np.array([(hi_i + 1) * s - radius, (hi_j + 1) * s - radius])
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi
