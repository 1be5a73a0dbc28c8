"""The planning grid: occupancy, cell <-> world conversion, distances, line of sight.

This is the one place that converts between world coordinates and cells (STYLE.md).
Cell ``(i, j)`` is column ``i`` (x) and row ``j`` (y) and covers
``[i*s, (i+1)*s) x [j*s, (j+1)*s)`` for cell size ``s``. Every search works on the
integer *vertex* ``v = j * width + i``.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from filmplan.errors import SceneError

__all__ = [
    "Grid",
    "UNREACHABLE",
    "BLOCKED_SYMBOLS",
    "FREE_SYMBOLS",
    "MAX_MOVINGAI_CELLS",
    "bfs",
    "wrap_angle",
]

#: Distance-map value for a cell that cannot be reached.
UNREACHABLE = 1 << 30
#: MovingAI symbols for blocked cells; ``.`` (and ``G``, ``S``) are free.
BLOCKED_SYMBOLS = frozenset("@TOW")
FREE_SYMBOLS = frozenset(".GS")


def wrap_angle(angle: Any) -> Any:
    """``angle`` [rad] (a float or an array) wrapped to ``[-pi, pi)``: the one angle wrap
    of the package (bearings, camera headings, yaw separations).

    Examples
    --------
    >>> round(wrap_angle(3 * math.pi / 2), 6), round(float(wrap_angle(np.array(-math.pi))), 6)
    (-1.570796, -3.141593)
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def bfs(neighbours: Sequence[Sequence[int]], source: int) -> list[int]:
    """Exact distances [steps] from ``source`` over a graph's ``neighbours`` lists (a
    vertex may list itself); :data:`UNREACHABLE` where there is no path. The one
    breadth-first search of the package: grids, environments and PIBT use it.

    Examples
    --------
    >>> bfs([[1], [0, 2], [1], []], 0)
    [0, 1, 2, 1073741824]
    """
    dist = [UNREACHABLE] * len(neighbours)
    dist[source] = 0
    queue = deque([source])
    while queue:
        u = queue.popleft()
        du = dist[u] + 1
        for w in neighbours[u]:
            if dist[w] == UNREACHABLE:
                dist[w] = du
                queue.append(w)
    return dist


#: Largest map, in cells, that :meth:`Grid.from_movingai` reads by default (4096 x 4096).
MAX_MOVINGAI_CELLS = 4096 * 4096
#: Longest header line of a MovingAI map [bytes].
_HEADER_LINE = 256


def _text(raw: bytes, path: Path, line: int) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(
            f"{path}: line {line} is not UTF-8 text (0x{raw[exc.start]:02x} at column "
            f"{exc.start + 1})"
        ) from None


def _movingai_header(f: BinaryIO, path: Path) -> tuple[int, int, int]:
    """Read a MovingAI header up to its ``map`` line: ``(width, height, lines read)``."""
    header: dict[str, str] = {}
    line = 0
    while True:
        raw = f.readline(_HEADER_LINE + 1)
        line += 1
        if not raw:
            raise SceneError(f"{path}: no 'map' line before the map body")
        if len(raw) > _HEADER_LINE:
            raise SceneError(
                f"{path}: line {line}: header line longer than {_HEADER_LINE} characters"
            )
        words = _text(raw, path, line).split()
        if not words:
            continue
        if words[0] == "map":
            break
        if len(words) != 2:
            raise SceneError(f"{path}: line {line}: header line must be 'key value'")
        header[words[0]] = words[1]
    try:
        height, width = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise SceneError(f"{path}: header needs integer 'height' and 'width'") from None
    if height < 1 or width < 1:
        raise SceneError(
            f"{path}: header 'height' and 'width' must be at least 1, got height {height}, "
            f"width {width}"
        )
    return width, height, line


@dataclass(frozen=True, slots=True, kw_only=True)
class Grid:
    """A 2D occupancy grid of square cells.

    Parameters
    ----------
    blocked : numpy.ndarray
        Boolean array of shape ``(height, width)``; ``blocked[j, i]`` is cell ``(i, j)``.
        Stored read-only.
    cell_size : float
        Side of a cell [m].

    Examples
    --------
    >>> g = Grid.from_rows(["..@", "..."], cell_size=1.0)
    >>> g.width, g.height, g.is_free(2, 0), g.is_free(2, 1)
    (3, 2, False, True)
    >>> g.vertex_of(2.5, 1.2), g.center(g.vertex(2, 1))
    (5, (2.5, 1.5))
    """

    blocked: np.ndarray
    cell_size: float = 1.0
    _neighbours: tuple[tuple[int, ...], ...] = field(init=False, repr=False, compare=False)
    #: ``blocked`` flattened row by row (``j * width + i``), for the sight-line loop.
    _blocked_flat: tuple[bool, ...] = field(init=False, repr=False, compare=False)
    #: The same as an array, for the compiled one (:func:`_clear_rows`).
    _blocked_array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        blocked = np.array(self.blocked, dtype=bool, copy=True)
        if blocked.ndim != 2 or blocked.size == 0:
            raise ValueError("Grid.blocked must be a non-empty 2D array")
        if not (self.cell_size > 0 and math.isfinite(self.cell_size)):
            raise ValueError(f"Grid.cell_size must be positive, got {self.cell_size}")
        blocked.setflags(write=False)
        object.__setattr__(self, "blocked", blocked)
        object.__setattr__(self, "cell_size", float(self.cell_size))
        object.__setattr__(self, "_neighbours", self._build_neighbours())
        object.__setattr__(self, "_blocked_flat", tuple(blocked.ravel().tolist()))
        object.__setattr__(self, "_blocked_array", np.ascontiguousarray(blocked.ravel()))

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_rows(cls, rows: list[str] | tuple[str, ...], cell_size: float = 1.0) -> Grid:
        """Grid from text rows, row ``j = 0`` first; symbols as in MovingAI maps."""
        if not rows or any(len(r) != len(rows[0]) for r in rows) or not rows[0]:
            raise ValueError("rows must be non-empty and of equal length")
        bad = {c for r in rows for c in r} - BLOCKED_SYMBOLS - FREE_SYMBOLS
        if bad:
            raise ValueError(f"unknown map symbols {sorted(bad)}")
        blocked = np.array([[c in BLOCKED_SYMBOLS for c in r] for r in rows], dtype=bool)
        return cls(blocked=blocked, cell_size=cell_size)

    @classmethod
    def from_movingai(
        cls, path: str | Path, cell_size: float = 1.0, *, max_cells: int | None = MAX_MOVINGAI_CELLS
    ) -> Grid:
        """Read a MovingAI ``.map`` file (``type``, ``height``, ``width``, ``map``, rows).

        The file is read line by line, each line bounded, and the header's size is checked
        against ``max_cells`` before the body is read, so neither an absurd header nor a
        huge file is read into memory.

        Parameters
        ----------
        path : str or Path
            The map file (ASCII / UTF-8 text).
        cell_size : float
            Side of a cell [m].
        max_cells : int or None
            Largest ``width * height`` read (default :data:`MAX_MOVINGAI_CELLS`); None
            reads any size (the scene loader checks its own limits first).

        Raises
        ------
        SceneError
            If the file is missing or not text, its header or body is malformed, or the
            map has more than ``max_cells`` cells.
        """
        path = Path(path)
        try:
            with open(path, "rb") as f:
                width, height, line = _movingai_header(f, path)
                if max_cells is not None and width * height > max_cells:
                    raise SceneError(
                        f"{path}: map of {width} x {height} = {width * height} cells is larger "
                        f"than the {max_cells} cells filmplan reads from a MovingAI file"
                    )
                rows = []
                for _ in range(height):
                    raw = f.readline(width + 3)
                    line += 1
                    symbols = raw.rstrip(b"\r\n")
                    if len(symbols) != width:
                        got = "no row" if not raw else f"{len(symbols)} symbols"
                        more = " or more" if len(raw) == width + 3 and raw[-1:] != b"\n" else ""
                        raise SceneError(
                            f"{path}: body must be {height} rows of {width} symbols "
                            f"(line {line} has {got}{more})"
                        )
                    row = _text(symbols, path, line)
                    rows.append(row)
        except OSError as exc:
            raise SceneError(f"{path}: cannot read map file ({exc.strerror or exc})") from None
        try:
            return cls.from_rows(rows, cell_size)
        except ValueError as exc:
            raise SceneError(f"{path}: {exc}") from None

    @staticmethod
    def movingai_size(path: str | Path) -> tuple[int, int]:
        """``(width, height)`` from a MovingAI ``.map`` file's header, without its body.

        Raises
        ------
        SceneError
            If the file cannot be read or its header is malformed.
        """
        path = Path(path)
        try:
            with open(path, "rb") as f:
                width, height, _ = _movingai_header(f, path)
        except OSError as exc:
            raise SceneError(f"{path}: cannot read map file ({exc.strerror or exc})") from None
        return width, height

    @classmethod
    def random(
        cls,
        width: int,
        height: int,
        obstacle_density: float,
        rng: np.random.Generator,
        cell_size: float = 1.0,
    ) -> Grid:
        """A grid with exactly ``round(density * width * height)`` blocked cells, uniformly."""
        n = width * height
        blocked = np.zeros(n, dtype=bool)
        blocked[rng.choice(n, size=round(obstacle_density * n), replace=False)] = True
        return cls(blocked=blocked.reshape(height, width), cell_size=cell_size)

    def to_rows(self) -> tuple[str, ...]:
        """Text rows (``.`` free, ``@`` blocked), row ``j = 0`` first."""
        return tuple("".join("@" if b else "." for b in row) for row in self.blocked)

    # ----------------------------------------------------------------- indexing
    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.blocked.shape[1])

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.blocked.shape[0])

    @property
    def n_vertices(self) -> int:
        """Number of cells, free or not."""
        return int(self.blocked.size)

    def vertex(self, i: int, j: int) -> int:
        """Vertex index of cell ``(i, j)``."""
        return j * self.width + i

    def cell(self, v: int) -> tuple[int, int]:
        """Cell ``(i, j)`` of vertex ``v``."""
        j, i = divmod(v, self.width)
        return i, j

    def in_bounds(self, i: int, j: int) -> bool:
        """Whether ``(i, j)`` is a cell of the map."""
        return 0 <= i < self.width and 0 <= j < self.height

    def is_free(self, i: int, j: int) -> bool:
        """Whether ``(i, j)`` is inside the map and not blocked."""
        return self.in_bounds(i, j) and not self.blocked[j, i]

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The cell containing world point ``(x, y)`` [m] (may lie outside the map)."""
        return math.floor(x / self.cell_size), math.floor(y / self.cell_size)

    def cells_of(self, points: np.ndarray) -> np.ndarray:
        """The cells ``(i, j)`` containing the world points ``(..., 2)`` [m] (integer
        array of the same shape; cells may lie outside the map)."""
        return np.floor(np.asarray(points) / self.cell_size).astype(int)

    def vertices_of(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For world points ``(..., 2)`` [m]: their cells (as :meth:`cells_of`), their
        vertices (0 for a point outside the map) and whether each lies in the map.

        >>> g = Grid.from_rows(["...", "..."])
        >>> cells, verts, inside = g.vertices_of(np.array([[2.5, 1.2], [3.5, 0.5]]))
        >>> verts.tolist(), inside.tolist()
        ([5, 0], [True, False])
        """
        cells = self.cells_of(points)
        return cells, *self.cell_vertices(cells[..., 0], cells[..., 1])

    def cell_vertices(self, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For cells ``(i, j)`` (integer-valued arrays of one shape, maybe outside the
        map): their vertices (``int64``, 0 for a cell outside) and whether each is in it.

        >>> Grid.from_rows(["...", "..."]).cell_vertices(np.array([2, 3]), np.array([1, 0]))
        (array([5, 0]), array([ True, False]))
        """
        inside = (i >= 0) & (i < self.width) & (j >= 0) & (j < self.height)
        return np.where(inside, j * self.width + i, 0).astype(np.int64), inside

    def vertex_of(self, x: float, y: float) -> int | None:
        """Vertex containing ``(x, y)`` [m], or None outside the map."""
        i, j = self.cell_of(x, y)
        return self.vertex(i, j) if self.in_bounds(i, j) else None

    def center(self, v: int) -> tuple[float, float]:
        """World coordinates [m] of the centre of vertex ``v``."""
        i, j = self.cell(v)
        return ((i + 0.5) * self.cell_size, (j + 0.5) * self.cell_size)

    def centers(self) -> np.ndarray:
        """``(n_vertices, 2)`` array of cell centres [m], indexed by vertex."""
        jj, ii = np.divmod(np.arange(self.n_vertices), self.width)
        return np.column_stack([(ii + 0.5) * self.cell_size, (jj + 0.5) * self.cell_size])

    # ----------------------------------------------------------------- graph
    def _build_neighbours(self) -> tuple[tuple[int, ...], ...]:
        w, h = self.width, self.height
        free = ~self.blocked
        out: list[tuple[int, ...]] = []
        for v in range(w * h):
            j, i = divmod(v, w)
            if not free[j, i]:
                out.append(())
                continue
            nb = []
            # Fixed order (E, W, N, S) keeps every search deterministic.
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < w and 0 <= b < h and free[b, a]:
                    nb.append(b * w + a)
            out.append(tuple(nb))
        return tuple(out)

    def neighbours(self, v: int) -> tuple[int, ...]:
        """Free 4-connected neighbours of vertex ``v`` (no wait move)."""
        return self._neighbours[v]

    def free_vertices(self) -> np.ndarray:
        """Vertex indices of all free cells, ascending."""
        return np.flatnonzero(~self.blocked.ravel())

    def distance_map(self, source: int) -> np.ndarray:
        """Exact 4-connected shortest-path distances [steps] from ``source`` by BFS.

        Returns an ``int64`` array indexed by vertex; unreachable or blocked cells hold
        :data:`UNREACHABLE`.
        """
        dist = np.full(self.n_vertices, UNREACHABLE, dtype=np.int64)
        if not self._neighbours[source] and self.blocked.ravel()[source]:
            return dist
        dist[:] = bfs(self._neighbours, source)
        return dist

    def distance_maps(self, sources: Sequence[int]) -> np.ndarray:
        """:meth:`distance_map` of each of ``sources`` at once, ``(len(sources),
        n_vertices)`` ``int64`` (one breadth-first search per source in scipy's
        compiled graph routines: the same exact step counts).

        Examples
        --------
        >>> g = Grid.from_rows([".@.", "..."])
        >>> d = g.distance_maps([0, 1])
        >>> d[0].tolist(), bool((d[1] == UNREACHABLE).all())  # from a free and a blocked cell
        ([0, 1073741824, 4, 1, 2, 3], True)
        """
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import shortest_path

        out = np.full((len(sources), self.n_vertices), UNREACHABLE, dtype=np.int64)
        free = [
            k for k, v in enumerate(sources) if not self.blocked.ravel()[v] or self._neighbours[v]
        ]
        if free:
            nbrs = self._neighbours
            rows = np.repeat(np.arange(self.n_vertices), [len(w) for w in nbrs])
            cols = np.fromiter((w for ws in nbrs for w in ws), dtype=np.int64, count=len(rows))
            graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(self.n_vertices,) * 2)
            steps = shortest_path(graph, unweighted=True, indices=[int(sources[k]) for k in free])
            out[free] = np.where(np.isinf(steps), UNREACHABLE, steps).astype(np.int64)
        return out

    def components(self) -> np.ndarray:
        """Label of the 4-connected free component of each vertex (-1 for blocked)."""
        label = np.full(self.n_vertices, -1, dtype=np.int64)
        for s in self.free_vertices():
            if label[s] >= 0:
                continue
            label[self.distance_map(int(s)) < UNREACHABLE] = s
        return label

    # ----------------------------------------------------------------- geometry
    def clear_of_obstacles(self, radius: float) -> np.ndarray:
        """Flat bool mask: free cells whose centred disc of ``radius`` [m] meets no blocked
        cell and stays inside the map."""
        s = self.cell_size
        ok = ~self.blocked.ravel().copy()
        reach = math.ceil(radius / s)
        blocked_cells = np.argwhere(self.blocked)  # (j, i)
        for v in np.flatnonzero(ok):
            j, i = divmod(int(v), self.width)
            cx, cy = (i + 0.5) * s, (j + 0.5) * s
            if (
                cx - radius < 0
                or cy - radius < 0
                or cx + radius > self.width * s
                or (cy + radius > self.height * s)
            ):
                ok[v] = False
                continue
            if reach == 0 or blocked_cells.size == 0:
                continue
            near = blocked_cells[
                (np.abs(blocked_cells[:, 0] - j) <= reach)
                & (np.abs(blocked_cells[:, 1] - i) <= reach)
            ]
            for bj, bi in near:
                # Distance from the centre to the closed square of the blocked cell.
                dx = max(bi * s - cx, 0.0, cx - (bi + 1) * s)
                dy = max(bj * s - cy, 0.0, cy - (bj + 1) * s)
                if dx * dx + dy * dy < radius * radius:
                    ok[v] = False
                    break
        return ok

    def segment_cells(
        self, p: tuple[float, float], q: tuple[float, float]
    ) -> list[tuple[int, int]]:
        """Every cell that contains a point of the segment ``p``-``q`` [m], in order.

        Exact traversal: the segment is cut at every grid line it crosses, and the cell of
        each cut point and of each piece between cuts is taken, with the half-open cell
        convention of scene.md (a segment through a corner touches the corner's cell).
        """
        cells: list[tuple[int, int]] = []
        for c in self._walk(p, q):
            if c not in cells:
                cells.append(c)
        return cells

    def _walk(self, p: tuple[float, float], q: tuple[float, float]) -> Iterator[tuple[int, int]]:
        """The cells of :meth:`segment_cells` in order, a cell again each time it recurs."""
        s = self.cell_size
        (px, py), (qx, qy) = p, q
        dx, dy = qx - px, qy - py
        ts = [0.0, 1.0]
        for a, d in ((px, dx), (py, dy)):
            if d != 0.0:
                lo, hi = sorted((a / s, (a + d) / s))
                for k in range(math.floor(lo) + 1, math.ceil(hi)):
                    ts.append((k * s - a) / d)
        ts.sort()
        # Cut points and the midpoints between them; the cut points themselves are
        # computed on the exact grid line so the half-open rule is applied exactly.
        last = len(ts) - 1
        for n, t in enumerate(ts):
            for tt in (t, 0.5 * (t + ts[n + 1])) if n < last else (t,):
                x, y = px + tt * dx, py + tt * dy
                if dx != 0.0 and abs(x / s - round(x / s)) < 1e-9:
                    x = round(x / s) * s
                if dy != 0.0 and abs(y / s - round(y / s)) < 1e-9:
                    y = round(y / s) * s
                yield math.floor(x / s), math.floor(y / s)

    def line_of_sight(
        self, p: tuple[float, float], q: tuple[float, float], margin: float = 0.0
    ) -> bool:
        """True when the segment ``p``-``q`` [m] crosses no blocked cell and stays in the map.

        With ``margin`` [m] > 0, the two segments shifted sideways by ``margin`` must be
        clear as well: a sight line that survives a camera (and an actor) off its spot
        by about that much, rather than one that grazes an obstacle's corner.

        Examples
        --------
        >>> g = Grid.from_rows(["...", ".@.", "..."])
        >>> g.line_of_sight((0.5, 0.5), (2.5, 0.5)), g.line_of_sight((0.5, 0.5), (2.5, 2.5))
        (True, False)
        >>> g.line_of_sight((0.5, 0.5), (2.5, 0.5), margin=0.6)  # the shifted line hits '@'
        False
        """
        lines = [(p, q)]
        if margin > 0.0:
            dx, dy = q[0] - p[0], q[1] - p[1]
            n = math.hypot(dx, dy)
            if n > 0.0:
                ox, oy = -dy / n * margin, dx / n * margin
                lines += [
                    ((p[0] + ox, p[1] + oy), (q[0] + ox, q[1] + oy)),
                    ((p[0] - ox, p[1] - oy), (q[0] - ox, q[1] - oy)),
                ]
        width, height, blocked = self.width, self.height, self._blocked_flat
        for a, b in lines:
            # The first blocked cell ends the walk: the inner loop of every sight line.
            for i, j in self._walk(a, b):
                if not (0 <= i < width and 0 <= j < height) or blocked[j * width + i]:
                    return False
        return True

    def lines_of_sight(self, p: np.ndarray, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """:meth:`line_of_sight` of many segments at once: ``p``, ``q`` are ``(B, 2)``
        [m], the result ``(B,)`` bool, element by element what :meth:`line_of_sight`
        returns (the same traversal with the same floating-point operations, compiled by
        numba; the route stage makes many small batches, whose cost on numpy arrays was
        mostly per call).

        Examples
        --------
        >>> g = Grid.from_rows(["...", ".@.", "..."])
        >>> g.lines_of_sight([[0.5, 0.5], [0.5, 0.5]], [[2.5, 0.5], [2.5, 2.5]]).tolist()
        [True, False]
        """
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        clear = self._clear(p, q)
        if margin <= 0.0 or not clear.any():
            return clear
        # The shifted segments only where the segment itself is clear.
        rows = np.flatnonzero(clear)
        p, q = p[rows], q[rows]
        d = q - p
        n = np.array([math.hypot(x, y) for x, y in d.tolist()])
        moved = n > 0.0
        n = np.where(moved, n, 1.0)
        off = np.where(moved[:, None], np.column_stack([-d[:, 1] / n, d[:, 0] / n]) * margin, 0.0)
        shifted = self._clear(
            np.concatenate([p + off, p - off]), np.concatenate([q + off, q - off])
        )
        clear[rows] = shifted.reshape(2, len(rows)).all(axis=0)
        return clear

    def _clear(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Whether each segment ``p[b]``-``q[b]`` crosses no blocked cell and stays in
        the map: :meth:`_walk` per row, compiled (:func:`_clear_rows`)."""
        if not len(p):
            return np.zeros(0, dtype=bool)
        return _compiled_clear_rows()(
            np.ascontiguousarray(p, dtype=np.float64),
            np.ascontiguousarray(q, dtype=np.float64),
            self._blocked_array,
            self.width,
            self.height,
            float(self.cell_size),
        )


@functools.cache
def _compiled_clear_rows() -> Callable[..., np.ndarray]:
    """:func:`_clear_rows` compiled by numba and cached on disk, numba imported on first
    use (the commands that walk no sight line do not wait for it)."""
    import numba

    return numba.njit(cache=True)(_clear_rows)


def _clear_rows(
    p: np.ndarray, q: np.ndarray, blocked: np.ndarray, width: int, height: int, s: float
) -> np.ndarray:  # pragma: no cover - compiled; tests hold it equal to Grid._walk
    """:meth:`Grid._walk` on each segment ``p[b]``-``q[b]``, with the same floating-point
    operations, stopping at the first blocked cell or cell outside the map."""
    B = p.shape[0]
    out = np.ones(B, dtype=np.bool_)
    x_max, y_max = (width + 1) * s, (height + 1) * s
    # With both ends within a cell of the map, a segment crosses at most the width + 3
    # and height + 3 grid lines from one cell off it to one cell off the other side (one
    # more at each end for rounding): the cut parameters, with 0 and 1, fit here.
    ts = np.empty(width + height + 8)
    for b in range(B):
        px, py = p[b, 0], p[b, 1]
        dx, dy = q[b, 0] - px, q[b, 1] - py
        # An end more than a cell off the map (or not finite) is a cell outside it, where
        # the walk starts or ends; past this, every cell index is small.
        if not (
            -s <= px <= x_max
            and -s <= q[b, 0] <= x_max
            and -s <= py <= y_max
            and -s <= q[b, 1] <= y_max
        ):
            out[b] = False
            continue
        ts[0], ts[1], n = 0.0, 1.0, 2
        for a, d in ((px, dx), (py, dy)):
            if d != 0.0:
                lo, hi = min(a / s, (a + d) / s), max(a / s, (a + d) / s)
                for k in range(math.floor(lo) + 1, math.ceil(hi)):
                    ts[n] = (k * s - a) / d
                    n += 1
        cuts = np.sort(ts[:n])
        for m in range(2 * n - 1):
            t = cuts[m // 2] if m % 2 == 0 else 0.5 * (cuts[m // 2] + cuts[m // 2 + 1])
            x, y = px + t * dx, py + t * dy
            if dx != 0.0 and abs(x / s - np.rint(x / s)) < 1e-9:
                x = np.rint(x / s) * s
            if dy != 0.0 and abs(y / s - np.rint(y / s)) < 1e-9:
                y = np.rint(y / s) * s
            i, j = math.floor(x / s), math.floor(y / s)
            if not (0 <= i < width and 0 <= j < height) or blocked[j * width + i]:
                out[b] = False
                break
    return out
