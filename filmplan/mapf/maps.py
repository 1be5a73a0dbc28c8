"""Benchmark maps of the MovingAI room, maze and warehouse families, drawn from a seed.

The MAPF benchmark (Stern et al., "Multi-agent pathfinding: definitions, variants, and
benchmarks", SoCS 2019) names its map families by their parameters; these generators
draw maps with the same parameters, so the MAPF harness runs on those kinds of map
without downloads:

- :func:`room_map` (``room-32-32-4``): square rooms of ``room - 1`` cells a side between
  one-cell walls, every room reachable (a random spanning tree of doors) and each other
  pair of neighbouring rooms joined by a door with probability ``extra_doors``; a door is
  one random cell of the wall the two rooms share.
- :func:`maze_map` (``maze-32-32-2``): a perfect maze (one path between any two cells,
  by a randomised depth-first search) with corridors ``corridor`` cells wide and
  one-cell walls; 32 = 11 corridors of 2 and 10 walls.
- :func:`warehouse_map` (``warehouse-10-20-10-2-1``): ``rows`` x ``columns`` shelves,
  each ``shelf_length`` x ``shelf_depth`` cells, ``aisle`` cells apart and from the
  border, with an open ``margin`` left and right (the stations' area); 162 x 62 with
  the defaults, the benchmark's map being 161 x 63.

They are drawn in the style of the benchmark's maps, not copies of its files.
:func:`movingai_map` and :func:`random_scenario` write the ``.map`` and ``.scen`` text
that :meth:`filmplan.grid.Grid.from_movingai` and
:func:`filmplan.mapf.movingai.read_scenario` read.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from filmplan.errors import SceneError
from filmplan.grid import UNREACHABLE, Grid

__all__ = [
    "FAMILIES",
    "maze_map",
    "movingai_map",
    "random_scenario",
    "room_map",
    "warehouse_map",
]


def _check(name: str, value: int, least: int) -> None:
    if not (isinstance(value, int | np.integer) and value >= least):
        raise SceneError(f"{name} must be an integer >= {least}, got {value!r}")


def room_map(
    width: int = 32, height: int = 32, room: int = 4, *, seed: int = 0, extra_doors: float = 0.5
) -> Grid:
    """Rooms ``room - 1`` cells a side (the last row and column of rooms take what is
    left) between one-cell walls, with doors (module notes).

    Examples
    --------
    >>> g = room_map(seed=1)
    >>> g.width, g.height, len(set(g.components()[g.free_vertices()].tolist()))
    (32, 32, 1)
    """
    for name, value, least in (("width", width, 3), ("height", height, 3), ("room", room, 2)):
        _check(name, value, least)
    if not 0.0 <= extra_doors <= 1.0:
        raise SceneError(f"extra_doors must lie in [0, 1], got {extra_doors!r}")
    rng = np.random.default_rng(seed)
    blocked = np.zeros((height, width), dtype=bool)
    walls_x = list(range(room - 1, width - 1, room))
    walls_y = list(range(room - 1, height - 1, room))
    blocked[:, walls_x] = True
    blocked[walls_y, :] = True
    # Rooms by (column, row): the cells [lo, hi) each spans along each axis.
    xs = list(zip([0, *(w + 1 for w in walls_x)], [*walls_x, width], strict=True))
    ys = list(zip([0, *(w + 1 for w in walls_y)], [*walls_y, height], strict=True))
    nx, ny = len(xs), len(ys)

    def door(a: tuple[int, int], b: tuple[int, int]) -> None:
        (ca, ra), (cb, rb) = a, b
        if ra == rb:  # side by side: a cell of the vertical wall between them
            x = walls_x[min(ca, cb)]
            lo, hi = ys[ra]
            blocked[int(rng.integers(lo, hi)), x] = False
        else:
            y = walls_y[min(ra, rb)]
            lo, hi = xs[ca]
            blocked[y, int(rng.integers(lo, hi))] = False

    pairs = [((c, r), (c + 1, r)) for r in range(ny) for c in range(nx - 1)]
    pairs += [((c, r), (c, r + 1)) for r in range(ny - 1) for c in range(nx)]
    order = rng.permutation(len(pairs))
    parent = {(c, r): (c, r) for c in range(nx) for r in range(ny)}

    def root(x: tuple[int, int]) -> tuple[int, int]:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    # A random spanning tree (Kruskal on a random order), then extra doors.
    extra = []
    for k in order:
        a, b = pairs[int(k)]
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[ra] = rb
            door(a, b)
        else:
            extra.append((a, b))
    for a, b in extra:
        if rng.random() < extra_doors:
            door(a, b)
    return Grid(blocked=blocked)


def maze_map(width: int = 32, height: int = 32, corridor: int = 2, *, seed: int = 0) -> Grid:
    """A perfect maze with corridors ``corridor`` cells wide and one-cell walls (module
    notes); cells beyond the last whole corridor are wall.

    Examples
    --------
    >>> g = maze_map(seed=1)
    >>> g.width, g.height, len(set(g.components()[g.free_vertices()].tolist()))
    (32, 32, 1)
    """
    for name, value, least in (
        ("width", width, 1),
        ("height", height, 1),
        ("corridor", corridor, 1),
    ):
        _check(name, value, least)
    pitch = corridor + 1
    nx, ny = (width + 1) // pitch, (height + 1) // pitch
    if nx < 1 or ny < 1:
        raise SceneError(f"a {width} x {height} map has no room for a corridor {corridor} wide")
    rng = np.random.default_rng(seed)
    blocked = np.ones((height, width), dtype=bool)

    def open_cell(c: int, r: int) -> None:
        blocked[r * pitch : r * pitch + corridor, c * pitch : c * pitch + corridor] = False

    seen = np.zeros((ny, nx), dtype=bool)
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    seen[start[1], start[0]] = True
    open_cell(*start)
    stack = [start]
    while stack:
        c, r = stack[-1]
        nexts = [
            (c + dc, r + dr)
            for dc, dr in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= c + dc < nx and 0 <= r + dr < ny and not seen[r + dr, c + dc]
        ]
        if not nexts:
            stack.pop()
            continue
        c2, r2 = nexts[int(rng.integers(len(nexts)))]
        seen[r2, c2] = True
        open_cell(c2, r2)
        # Knock down the wall between the two corridor cells.
        if r2 == r:
            x = max(c, c2) * pitch - 1
            blocked[r * pitch : r * pitch + corridor, x] = False
        else:
            y = max(r, r2) * pitch - 1
            blocked[y, c * pitch : c * pitch + corridor] = False
        stack.append((c2, r2))
    return Grid(blocked=blocked)


def warehouse_map(
    shelf_length: int = 10,
    rows: int = 20,
    columns: int = 10,
    shelf_depth: int = 1,
    aisle: int = 2,
    margin: int = 20,
) -> Grid:
    """``rows`` x ``columns`` shelves ``shelf_length`` x ``shelf_depth`` cells, ``aisle``
    cells apart and from the border, open ``margin`` cells left and right (no seed: the
    layout is regular).

    Examples
    --------
    >>> g = warehouse_map()
    >>> g.width, g.height, int(g.blocked.sum())
    (162, 62, 2000)
    """
    for name, value, least in (
        ("shelf_length", shelf_length, 1),
        ("rows", rows, 1),
        ("columns", columns, 1),
        ("shelf_depth", shelf_depth, 1),
        ("aisle", aisle, 1),
        ("margin", margin, 0),
    ):
        _check(name, value, least)
    width = 2 * margin + columns * shelf_length + (columns + 1) * aisle
    height = rows * shelf_depth + (rows + 1) * aisle
    blocked = np.zeros((height, width), dtype=bool)
    for r in range(rows):
        y = aisle + r * (shelf_depth + aisle)
        for c in range(columns):
            x = margin + aisle + c * (shelf_length + aisle)
            blocked[y : y + shelf_depth, x : x + shelf_length] = True
    return Grid(blocked=blocked)


#: The families by name: their benchmark name and ``seed -> map`` with the benchmark's
#: parameters (the warehouse's layout is regular: its seed is unused).
FAMILIES: dict[str, tuple[str, Callable[[int], Grid]]] = {
    "room": ("room-32-32-4", lambda seed: room_map(seed=seed)),
    "maze": ("maze-32-32-2", lambda seed: maze_map(seed=seed)),
    "warehouse": ("warehouse-10-20-10-2-1", lambda seed: warehouse_map()),
}


def movingai_map(grid: Grid) -> str:
    """The MovingAI ``.map`` text of ``grid`` (``.`` free, ``@`` blocked)."""
    rows = "\n".join(grid.to_rows())
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n{rows}\n"


def random_scenario(grid: Grid, agents: int, map_name: str, *, seed: int = 0) -> str:
    """The MovingAI ``.scen`` text of ``agents`` random agents on ``grid``: distinct
    starts and distinct goals in the largest free component, each row with its
    4-connected shortest-path length (the benchmark's files give the 8-connected one;
    filmplan reads the column but plans 4-connected).

    Raises
    ------
    SceneError
        If the largest free component has fewer than ``agents`` cells.
    """
    _check("agents", agents, 1)
    free = grid.free_vertices()
    labels = grid.components()
    ids, counts = np.unique(labels[free], return_counts=True)
    comp = free[labels[free] == ids[np.argmax(counts)]] if len(ids) else free
    if len(comp) < agents:
        raise SceneError(
            f"the map's largest free component has {len(comp)} cells, fewer than {agents} agents"
        )
    rng = np.random.default_rng(seed)
    starts = rng.choice(comp, size=agents, replace=False)
    goals = rng.choice(comp, size=agents, replace=False)
    lines = ["version 1"]
    for s, g in zip(starts.tolist(), goals.tolist(), strict=True):
        dist = grid.distance_map(int(g))
        assert dist[s] < UNREACHABLE  # one component
        (sx, sy), (gx, gy) = grid.cell(int(s)), grid.cell(int(g))
        row = [0, map_name, grid.width, grid.height, sx, sy, gx, gy, f"{float(dist[s]):.8f}"]
        lines.append("\t".join(str(c) for c in row))
    return "\n".join(lines) + "\n"
