"""The reach-limited upper bound on coverage: which (actor, sample) pairs any plan at
all could film.

A pair (actor ``a``, sample time ``t``) is *coverable* when some drone could at ``t``
be at a point ``p`` of a free cell with

* ``|p - s| <= reach(t)``: ``s`` the drone's start, ``reach(t)`` the farthest a drone
  gets in ``t`` seconds along a straight line from rest at ``max_speed`` and
  ``max_accel`` (obstacles and the other drones ignored, so reach is over-estimated);
* ``min_range <= |p - x| <= max_range``, ``x`` the actor's position at ``t``;
* a clear sight line from ``p`` to ``x``; the yaw is free (some yaw frames the actor).

Every pair the coverage rule (:func:`filmplan.metrics.coverage_mask`) counts is
coverable, so coverage <= the bound. The bound never says "not coverable" by
approximation: the plane is cut into square *patches* (``subdivision`` a side per map
cell). Of a patch in reach, only the box around its points in reach is tested (the
bounding box of its intersection with the starts' discs: the whole patch once reach is
long), and it counts when each condition holds at *some* point of that box (its nearest
or farthest point, each condition on its own); it is hidden only when every direction
from ``x`` into the box passes, before reaching it, through the interior of a blocked
cell, which the sight-line rule of :meth:`filmplan.grid.Grid.line_of_sight`
calls blocked. Directions are tested in bins of ``2 pi / BINS``: a bin is in a blocked
cell's shadow only if it lies strictly inside the angle the cell subtends, and only
beyond the greatest distance at which a ray of the bin enters the cell. Each of these is
a sufficient condition for "hidden", none a necessary one, so the bound errs upward only.

The module shares no code with the planner: it reads the map's blocked cells, the drones'
starts and bounds and the camera's range, and nothing the planner computes.

:func:`assignment_bound` is tighter and slower, for analysis: per sample, each drone is
at one point with one yaw, so it films only the actors one patch and one yaw bin may
film (docs/coverage-bound.md).
"""

from __future__ import annotations

import math

import numpy as np

from filmplan.grid import Grid
from filmplan.scene import FOV_TOLERANCE, Camera, Drones

__all__ = ["BINS", "YAW_BINS", "assignment_bound", "coverage_bound", "coverable_by", "reach"]

#: Direction bins of the shadow test (a quarter of a degree each).
BINS = 1440
#: Yaw bins of :func:`assignment_bound` (a camera's yaw is known to within one).
YAW_BINS = 24
#: Actors a sample's configurations can hold as bits; beyond, the sample is bounded by
#: its coverable actors.
_MAX_BITS = 62
#: Slack [m, rad] by which every test leans towards "coverable" (floating point).
_EPS = 1e-9


def reach(t: np.ndarray | float, max_speed: float, max_accel: float) -> np.ndarray:
    """Farthest distance [m] from rest in ``t`` [s] along a straight line with speed at
    most ``max_speed`` and acceleration at most ``max_accel``.

    >>> reach(np.array([0.0, 1.0, 3.0]), 2.0, 2.0).tolist()
    [0.0, 1.0, 5.0]
    >>> reach(np.array([0.0, 1.0]), 2.0, math.inf).tolist()  # no acceleration bound
    [0.0, 2.0]
    """
    t = np.maximum(np.asarray(t, dtype=float), 0.0)
    if math.isinf(max_accel):
        return np.asarray(max_speed * t)
    t_full = max_speed / max_accel
    return np.where(
        t <= t_full,
        0.5 * max_accel * t**2,
        0.5 * max_speed * t_full + max_speed * (t - t_full),
    )


def coverage_bound(
    grid: Grid,
    camera: Camera,
    drones: Drones,
    actors: np.ndarray,
    *,
    subdivision: int = 2,
    linear: bool = False,
) -> np.ndarray:
    """``(n, T)`` bool: which (actor, sample) pairs are coverable (module notes).

    Parameters
    ----------
    grid : Grid
        The map (only its blocked cells and cell size are read).
    camera : Camera
        Only ``min_range`` and ``max_range`` are read (the yaw is free).
    drones : Drones
        Starts, ``max_speed`` and ``max_accel``; each drone starts at rest at ``t = 0``.
    actors : numpy.ndarray
        ``(n, T, 3)`` samples ``[t, x, y]``, as in ``plan.json``.
    subdivision : int
        Patches per map cell side; more patches, a tighter bound, a slower one.
    linear : bool
        For linear flight (``planner.trajectory: linear``, the paper's model), which
        starts at the centre of each start's cell and changes velocity at once: reach
        from those centres at ``max_speed`` with no acceleration bound.

    Returns
    -------
    numpy.ndarray

    Examples
    --------
    >>> from filmplan.scene import Camera, Drones
    >>> g = Grid.from_rows(["......", "......", "......"])
    >>> d = Drones(ids=("d1",), starts=np.array([[0.5, 0.5]]))
    >>> actor = np.array([[[0.0, 5.5, 1.5], [10.0, 5.5, 1.5]]])
    >>> coverage_bound(g, Camera(min_range=1.0, max_range=2.0), d, actor).tolist()
    [[False, True]]
    """
    if subdivision < 1:
        raise ValueError(f"subdivision must be >= 1, got {subdivision}")
    actors = np.asarray(actors, dtype=float)
    n, T = actors.shape[:2]
    out = np.zeros((n, T), dtype=bool)
    if n == 0 or T == 0 or len(drones.starts) == 0:
        return out
    starts, accel = _starts(grid, drones, linear)
    world = _World(grid, subdivision, starts, camera)
    radius = reach(actors[..., 0], drones.max_speed, accel)
    for a in range(n):
        # A point seen to qualify exactly is tried first at the next sample (it usually
        # still does: reach only grows and the actor moves little); else the patches.
        witness: np.ndarray | None = None
        for k in range(T):
            x, r = actors[a, k, 1:3], float(radius[a, k])
            if witness is not None and world.sees(witness, x, r):
                out[a, k] = True
                continue
            patch = world.search(x, r)
            out[a, k] = patch >= 0
            witness = world.centre(patch) if patch >= 0 else None
    return out


def coverable_by(
    grid: Grid,
    camera: Camera,
    drones: Drones,
    actors: np.ndarray,
    *,
    pairs: np.ndarray | None = None,
    subdivision: int = 2,
    linear: bool = False,
) -> np.ndarray:
    """``(m, n, T)`` bool: per drone, the (actor, sample) pairs it alone could film by
    the tests of :func:`coverage_bound` (a patch within *its* reach, in range, not
    hidden), so a drone that films a pair is marked for it. For analysis: which drones
    could have filmed a pair no camera films.

    Parameters
    ----------
    grid, camera, drones, actors, subdivision, linear
        As for :func:`coverage_bound`.
    pairs : numpy.ndarray, optional
        ``(n, T)`` bool: only these pairs are tested (the others stay False).

    Examples
    --------
    >>> from filmplan.scene import Drones
    >>> g = Grid.from_rows(["." * 20])
    >>> d = Drones(ids=("near", "far"), starts=np.array([[4.5, 0.5], [19.5, 0.5]]))
    >>> coverable_by(g, Camera(), d, np.array([[[0.0, 0.5, 0.5]]]))[:, 0, 0].tolist()
    [True, False]
    """
    actors = np.asarray(actors, dtype=float)
    n, T = actors.shape[:2]
    out = np.zeros((len(drones.starts), n, T), dtype=bool)
    if not out.size:
        return out
    starts, accel = _starts(grid, drones, linear)
    world = _World(grid, subdivision, starts, camera)
    radius = reach(actors[..., 0], drones.max_speed, accel)
    todo = np.ones((n, T), dtype=bool) if pairs is None else np.asarray(pairs, dtype=bool)
    for a, k in zip(*np.nonzero(todo), strict=True):
        r = float(radius[a, k])
        out[:, a, k] = world.able(world.visible(actors[a, k, 1:3], r)[0], r)
    return out


def assignment_bound(
    grid: Grid,
    camera: Camera,
    drones: Drones,
    actors: np.ndarray,
    *,
    subdivision: int = 2,
    yaw_bins: int = YAW_BINS,
    linear: bool = False,
    coverable: np.ndarray | None = None,
) -> np.ndarray:
    """``(T,)`` int: per sample, at most how many actors the cameras can film at once,
    each drone at one point with one yaw (a tighter bound than :func:`coverage_bound`'s
    count of coverable actors, which lets one drone be everywhere in its reach at once).

    Each drone picks a *configuration*: a free patch within its own reach (the patch's
    nearest point) and a yaw bin of ``2 pi / yaw_bins``. The configuration may film an
    actor when the pair's tests of :func:`coverage_bound` hold for the patch (range,
    not hidden) and some direction from a point of the patch to the actor lies within
    half the field of view of some yaw of the bin. A real camera at a point ``p`` with
    yaw ``psi`` films only actors its configuration (``p``'s patch, ``psi``'s bin) may
    film, so the largest number of actors the drones' configurations together may film,
    an integer program per sample (scipy's HiGHS; its dual bound, rounded down, is
    taken), is at least the number the cameras film. It is at most the count of
    coverable actors, which it is when the drones can film those actors one each (a
    matching, no program solved) or a sample has more than 62 of them.

    Parameters
    ----------
    grid, camera, drones, actors, subdivision, linear
        As for :func:`coverage_bound` (``camera.fov_deg`` is read too).
    yaw_bins : int
        Yaw bins; more, a tighter bound, a slower one.
    coverable : numpy.ndarray, optional
        :func:`coverage_bound` of the same arguments, when at hand.

    Returns
    -------
    numpy.ndarray

    Examples
    --------
    One drone between two actors 8 m apart films one of them at a time; the coverable
    count says two.

    >>> from filmplan.scene import Camera, Drones
    >>> g = Grid.from_rows(["." * 12] * 3)
    >>> d = Drones(ids=("d1",), starts=np.array([[6.0, 1.5]]))
    >>> actors = np.array([[[0.0, 2.0, 1.5]], [[0.0, 10.0, 1.5]]])
    >>> coverage_bound(g, Camera(), d, actors).sum(axis=0).tolist()
    [2]
    >>> assignment_bound(g, Camera(), d, actors).tolist()
    [1]
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    if yaw_bins < 1:
        raise ValueError(f"yaw_bins must be >= 1, got {yaw_bins}")
    actors = np.asarray(actors, dtype=float)
    if coverable is None:
        coverable = coverage_bound(
            grid, camera, drones, actors, subdivision=subdivision, linear=linear
        )
    out = coverable.sum(axis=0).astype(np.int64)
    if not out.size or len(drones.starts) == 0:
        return out
    starts, accel = _starts(grid, drones, linear)
    world = _World(grid, subdivision, starts, camera)
    from_each = world.from_each  # (m, P)
    radius = reach(actors[:, :, 0].max(axis=0), drones.max_speed, accel)
    width = 2 * np.pi / yaw_bins
    bin_mid = width * (np.arange(yaw_bins) + 0.5)
    bin_half = 0.5 * width + camera.half_fov + FOV_TOLERANCE
    for k in np.nonzero((out >= 2) & (out <= _MAX_BITS))[0]:
        act = np.nonzero(coverable[:, k])[0]
        r = float(radius[k])
        seen = [world.visible(actors[a, k, 1:3], r) for a in act]
        # Per drone and actor: some patch in the drone's own reach may film the actor.
        edge = np.array([world.able(s[0], r) for s in seen]).T
        matched = maximum_bipartite_matching(csr_matrix(edge.T), perm_type="column") >= 0
        if matched.sum() == len(act):
            continue
        # Per patch and yaw bin, the actors that configuration may film, as bits.
        patches = np.unique(np.concatenate([s[0] for s in seen]))
        bits = np.zeros((len(patches), yaw_bins), dtype=np.int64)
        for i, (index, mid, half) in enumerate(seen):
            row = np.searchsorted(patches, index)
            gap = np.abs((mid[:, None] - bin_mid[None] + np.pi) % (2 * np.pi) - np.pi)
            bits[row] |= np.where(gap <= half[:, None] + bin_half + _EPS, np.int64(1) << i, 0)
        options = []
        for d in range(len(starts)):
            masks = np.unique(bits[from_each[d, patches] <= r + _EPS])
            masks = masks[masks != 0]
            # Keep the configurations no other one contains.
            inside = (masks[:, None] & masks[None, :]) == masks[:, None]
            options.append(masks[inside.sum(axis=1) == 1])
        out[k] = min(out[k], _most_filmed(options, len(act)))
    return out


def _most_filmed(options: list[np.ndarray], n: int) -> int:
    """An upper bound (the integer program's dual bound, rounded down) on how many of
    ``n`` actors the drones film, drone ``d`` choosing one of the actor sets (bit masks)
    ``options[d]`` or none."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    z = np.concatenate(options)
    owner = np.repeat(np.arange(len(options)), [len(o) for o in options])
    if not len(z):
        return 0
    holds = ((z[None, :] >> np.arange(n)[:, None]) & 1).astype(float)  # (n, Z)
    # Variables: y (n, actor filmed) then z; y_a <= sum of the chosen sets holding a.
    A = np.block(
        [
            [np.eye(n), -holds],
            [np.zeros((len(options), n)), (owner[None, :] == np.arange(len(options))[:, None])],
        ]
    )
    ub = np.concatenate([np.zeros(n), np.ones(len(options))])
    res = milp(
        c=np.concatenate([-np.ones(n), np.zeros(len(z))]),
        constraints=LinearConstraint(A, -np.inf, ub),
        integrality=np.concatenate([np.zeros(n), np.ones(len(z))]),
        bounds=Bounds(0.0, 1.0),
    )
    if res.status != 0 or res.mip_dual_bound is None or not np.isfinite(res.mip_dual_bound):
        return n
    return min(n, math.floor(-float(res.mip_dual_bound) + 1e-6))


def _starts(grid: Grid, drones: Drones, linear: bool) -> tuple[np.ndarray, float]:
    """The points reach is measured from and the acceleration bound it is measured with
    (for linear flight the starts' cell centres and none)."""
    starts = np.asarray(drones.starts, dtype=float)
    if linear:
        return (np.floor(starts / grid.cell_size) + 0.5) * grid.cell_size, math.inf
    return starts, drones.max_accel


class _World:
    """The map's patches and blocked cells, looked up by the window around an actor."""

    def __init__(self, grid: Grid, subdivision: int, starts: np.ndarray, camera: Camera):
        self.camera, self.size, self.starts = camera, grid.cell_size, starts
        self.blocked = np.asarray(grid.blocked, dtype=bool)  # (H, W), [j, i]
        side = grid.cell_size / subdivision
        H, W = self.blocked.shape
        j, i, u, v = np.meshgrid(
            np.arange(H),
            np.arange(W),
            np.arange(subdivision),
            np.arange(subdivision),
            indexing="ij",
        )
        lo = np.stack([i * grid.cell_size + u * side, j * grid.cell_size + v * side], axis=-1)
        self.lo = lo.reshape(H, W, -1, 2)  # patches of every cell
        self.index = np.arange(self.lo.shape[0] * W * subdivision**2).reshape(H, W, -1)
        self.hi = self.lo + side
        flat_lo, flat_hi = self.lo.reshape(-1, 2), self.hi.reshape(-1, 2)
        # Per drone and patch, the least distance from its start to the patch; per patch,
        # the least over the drones, and the least over them of the greatest distance (in
        # reach beyond that, some drone may be anywhere in the patch).
        near, far = zip(*(_box_distances(flat_lo, flat_hi, s) for s in starts), strict=True)
        self.from_each = np.stack(near)
        self.from_start = self.from_each.min(axis=0).reshape(H, W, -1)
        self.whole = np.min(far, axis=0)

    def window(self, x: np.ndarray) -> tuple[slice, slice]:
        """The rows and columns of the cells within ``max_range`` (and a cell) of ``x``."""
        s, (H, W) = self.size, self.blocked.shape
        r = self.camera.max_range + s
        cols = slice(max(0, math.floor((x[0] - r) / s)), min(W, math.floor((x[0] + r) / s) + 1))
        rows = slice(max(0, math.floor((x[1] - r) / s)), min(H, math.floor((x[1] + r) / s) + 1))
        return rows, cols

    def blocked_cells(self, rows: slice, cols: slice) -> tuple[np.ndarray, np.ndarray]:
        bj, bi = np.nonzero(self.blocked[rows, cols])
        lo = np.column_stack([bi + cols.start, bj + rows.start]).astype(float) * self.size
        return lo, lo + self.size

    def candidates(self, x: np.ndarray, radius: float) -> tuple[np.ndarray, ...]:
        """The free patches within ``radius`` of a start and in range of ``x``: their
        indices, the boxes of the points of each a drone may reach (:meth:`in_reach`)
        and their least distances from ``x`` (each range test at the box's nearest or
        farthest point)."""
        cam = self.camera
        rows, cols = self.window(x)
        index = self.index[rows, cols][~self.blocked[rows, cols]].reshape(-1)
        index = index[self.from_start.reshape(-1)[index] <= radius + _EPS]
        lo, hi = self.in_reach(index, radius)
        near, far = _box_distances(lo, hi, x)
        keep = (near <= cam.max_range + _EPS) & (far >= cam.min_range - _EPS)
        return index[keep], lo[keep], hi[keep], near[keep]

    def in_reach(self, index: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Per patch, a box holding every point of it within ``radius`` of some start:
        the smallest box around the patch's intersections with the starts' discs (each
        the exact bounding box of a convex set), so that early in the shot, while reach
        is shorter than a patch, a patch is tested only where a drone can be."""
        lo, hi = self.lo.reshape(-1, 2)[index], self.hi.reshape(-1, 2)[index]
        r = radius + _EPS
        part = self.whole[index] > r  # the others lie wholly in some drone's reach
        if not part.any():
            return lo, hi
        p_lo, p_hi, s = lo[part][None], hi[part][None], self.starts[:, None]  # (m, P, 2)
        gap = np.maximum(np.maximum(p_lo - s, s - p_hi), 0.0)  # per axis
        # Within the disc, a point's offset along one axis is at most this, given the
        # least offset along the other that the patch allows.
        half = np.sqrt(np.maximum(r * r - gap[..., ::-1] ** 2, 0.0))
        meets = (self.from_each[:, index[part]] <= r)[..., None]
        box_lo = np.where(meets, np.maximum(p_lo, s - half), np.inf).min(axis=0)
        box_hi = np.where(meets, np.minimum(p_hi, s + half), -np.inf).max(axis=0)
        lo, hi = lo.copy(), hi.copy()
        lo[part], hi[part] = box_lo, np.maximum(box_hi, box_lo)
        return lo, hi

    def search(self, x: np.ndarray, radius: float) -> int:
        """The index of a free patch in reach, in range of ``x`` and not hidden, or -1."""
        cam = self.camera
        index, lo, hi, near = self.candidates(x, radius)
        if not len(index):
            return -1
        # Of the patches that qualify, the one whose centre is likeliest to qualify
        # exactly at the next samples too (in reach, mid-range, away from shadows).
        centre = 0.5 * (lo + hi)
        gap = np.hypot(*(centre - x).T)
        start = np.min(np.linalg.norm(centre[:, None] - self.starts[None], axis=-1), axis=1)
        prefer = -np.abs(gap - 0.5 * (cam.min_range + cam.max_range)) - 100.0 * (start > radius)
        best = _visible(x, lo, hi, near, *self.blocked_cells(*self.window(x)), prefer=prefer)
        return int(index[best]) if best >= 0 else -1

    def visible(self, x: np.ndarray, radius: float) -> tuple[np.ndarray, ...]:
        """The candidate patches (:meth:`candidates`) not hidden from ``x``: their indices
        and, per patch, the middle and half-width [rad] of an interval holding every
        direction from a point of it to ``x`` (the whole circle for a patch holding
        ``x``)."""
        index, lo, hi, near = self.candidates(x, radius)
        mid, half = np.zeros(len(index)), np.full(len(index), np.pi)
        away = near > _EPS
        if away.any():
            margin = _margins(
                x, lo[away], hi[away], near[away], *self.blocked_cells(*self.window(x))
            )
            start, end = _angles(lo[away], hi[away], x)
            mid[away], half[away] = 0.5 * (start + end) + np.pi, 0.5 * (end - start)
            seen = np.ones(len(index), dtype=bool)
            seen[away] = margin >= -_EPS
            index, mid, half = index[seen], mid[seen], half[seen]
        return index, mid, half

    def able(self, index: np.ndarray, radius: float) -> np.ndarray:
        """``(m,)`` bool: which drones have one of the patches ``index`` within ``radius``
        of their own start."""
        return np.asarray((self.from_each[:, index] <= radius + _EPS).any(axis=1))

    def centre(self, patch: int) -> np.ndarray:
        return 0.5 * (self.lo.reshape(-1, 2)[patch] + self.hi.reshape(-1, 2)[patch])

    def sees(self, p: np.ndarray, x: np.ndarray, radius: float) -> bool:
        """Whether the point ``p`` (in a free cell) qualifies exactly: in reach, in range
        of ``x``, and the segment to ``x`` meets no blocked cell, not even its boundary
        (so every point of it lies in a free cell: the sight-line rule calls it clear)."""
        cam = self.camera
        gap = float(np.hypot(*(x - p)))
        if not (cam.min_range <= gap <= cam.max_range):
            return False
        if float(np.min(np.hypot(*(self.starts - p).T))) > radius:
            return False
        lo, hi = self.blocked_cells(*self.window(x))
        d = x - p
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - p) / d, (hi - p) / d
        inside = (lo <= p) & (p <= hi)  # a zero component: the slab holds p or never
        t_in = np.where(d != 0.0, np.minimum(t1, t2), np.where(inside, -np.inf, np.inf))
        t_out = np.where(d != 0.0, np.maximum(t1, t2), np.where(inside, np.inf, -np.inf))
        enter = np.maximum(np.maximum(t_in[:, 0], t_in[:, 1]), 0.0)
        leave = np.minimum(np.minimum(t_out[:, 0], t_out[:, 1]), 1.0)
        return not bool((enter <= leave + _EPS).any())


def _box_distances(lo: np.ndarray, hi: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, ...]:
    """Least and greatest distance [m] from ``x`` to each box ``[lo, hi]``."""
    near = np.maximum(np.maximum(lo - x, x - hi), 0.0)
    far = np.maximum(np.abs(lo - x), np.abs(hi - x))
    return np.hypot(near[:, 0], near[:, 1]), np.hypot(far[:, 0], far[:, 1])


def _angles(lo: np.ndarray, hi: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closed angle interval ``[start, end]`` [rad] each box (not containing ``x``)
    subtends from ``x``, ``end - start < pi``, ``start`` in ``[-pi, pi)``."""
    centre = 0.5 * (lo + hi) - x
    mid = np.arctan2(centre[:, 1], centre[:, 0])
    rel = []
    for cx, cy in (
        (lo[:, 0], lo[:, 1]),
        (hi[:, 0], lo[:, 1]),
        (lo[:, 0], hi[:, 1]),
        (hi[:, 0], hi[:, 1]),
    ):
        ang = np.arctan2(cy - x[1], cx - x[0]) - mid
        rel.append((ang + np.pi) % (2 * np.pi) - np.pi)
    rel_a = np.stack(rel)
    start = mid + rel_a.min(axis=0)
    end = mid + rel_a.max(axis=0)
    shift = np.floor((start + np.pi) / (2 * np.pi)) * 2 * np.pi
    return start - shift, end - shift


def _visible(
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    near: np.ndarray,
    blocked_lo: np.ndarray,
    blocked_hi: np.ndarray,
    *,
    prefer: np.ndarray | None = None,
) -> int:
    """The position of a patch ``[lo, hi]`` (least distance ``near`` from ``x``) not in
    the shadow of the blocked cells ``[blocked_lo, blocked_hi]``, or -1: of several,
    the one with the highest ``prefer`` plus its distance (up to a metre) from a shadow.

    A ray from ``x`` in a direction strictly inside the angle a blocked cell subtends
    enters the cell's interior just after its entry distance, so every point of the ray
    beyond that distance is hidden. Per bin, the shadow starts at the least, over the
    cells whose angle holds the whole bin, of the greatest entry distance in the bin
    (at the bin's two edges or at a corner of the cell inside it).
    """
    if (near <= _EPS).any():
        return int(np.argmax(near <= _EPS))  # it holds the actor: a zero-length sight line
    margin = _margins(x, lo, hi, near, blocked_lo, blocked_hi)
    score = np.minimum(margin, 1.0) + (0.0 if prefer is None else prefer)
    score = np.where(margin >= -_EPS, score, -np.inf)
    best = int(np.argmax(score))
    return best if np.isfinite(score[best]) else -1


def _margins(
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    near: np.ndarray,
    blocked_lo: np.ndarray,
    blocked_hi: np.ndarray,
) -> np.ndarray:
    """Per patch ``[lo, hi]`` (none holding ``x``), the largest shadow distance over the
    bins it meets less its least distance ``near``: below ``-_EPS``, it is hidden."""
    shadow = np.full(BINS, np.inf)
    width = 2 * np.pi / BINS
    b_near, _ = _box_distances(blocked_lo, blocked_hi, x)
    use = (b_near > _EPS) & (b_near < near.max())
    p_start, p_end = _angles(lo, hi, x)
    if use.any():
        c_lo, c_hi = blocked_lo[use], blocked_hi[use]
        start, end = _angles(c_lo, c_hi, x)
        # Bins lying strictly inside (start, end): from the first bin starting after
        # ``start`` to the last one ending before ``end`` (unwrapped, then modulo).
        first = np.floor((start + _EPS + np.pi) / width).astype(np.int64) + 1
        last = np.ceil((end - _EPS + np.pi) / width).astype(np.int64) - 2
        count = np.maximum(last - first + 1, 0)
        if count.any():
            np.minimum.at(shadow, *_shadow_rows(x, c_lo, c_hi, start, first, count, width))
    first = np.floor((p_start + np.pi) / width).astype(np.int64)
    length = np.floor((p_end + np.pi) / width).astype(np.int64) - first + 1
    # A patch is hidden when every bin it meets is shadowed nearer than the patch:
    # the largest shadow distance over its bins (a cyclic range maximum) below ``near``.
    return _range_max(shadow, first % BINS, length) - near


def _shadow_rows(
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    start: np.ndarray,
    first: np.ndarray,
    count: np.ndarray,
    width: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The bins (modulo ``BINS``) each box ``[lo, hi]`` shadows wholly (``count`` from
    ``first``, unwrapped) and per bin an upper bound [m] of the distance at which a ray
    from ``x`` in a direction of the bin enters the box. The entry distance is
    continuous and, between the directions of the box's corners, greatest at an end, so
    its maximum over a bin is at a bin edge or in the direction of a corner in the bin."""
    rows = int(count.sum())
    owner = np.repeat(np.arange(len(first)), count)
    offset = np.arange(rows) - np.repeat(np.cumsum(count) - count, count)
    b = first[owner] + offset
    # Entry distances at every bin edge (each bin's lower edge, plus its box's last upper
    # edge), then per bin the larger of its two edges.
    edges = np.concatenate([b, first + count])
    edge_owner = np.concatenate([owner, np.arange(len(first))])
    at_edge = _entry(x, lo[edge_owner], hi[edge_owner], -np.pi + edges * width)
    upper = np.arange(rows) + 1
    some = count > 0
    upper[(np.cumsum(count) - 1)[some]] = rows + np.arange(len(first))[some]
    depth = np.maximum(at_edge[:rows], at_edge[upper])
    # The corners: in the box's unwrapped frame, the bin holding each corner's direction.
    base = np.cumsum(count) - count
    for cx, cy in (
        (lo[:, 0], lo[:, 1]),
        (hi[:, 0], lo[:, 1]),
        (lo[:, 0], hi[:, 1]),
        (hi[:, 0], hi[:, 1]),
    ):
        ang = start + (np.arctan2(cy - x[1], cx - x[0]) - start) % (2 * np.pi)
        k = np.floor((ang + np.pi) / width).astype(np.int64) - first
        inside = (k >= 0) & (k < count)
        if inside.any():
            e = _entry(x, lo[inside], hi[inside], ang[inside])
            np.maximum.at(depth, base[inside] + k[inside], e)
    return b % BINS, depth + _EPS


def _entry(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Distance [m] at which the ray from ``x`` at ``angle`` enters the box ``[lo, hi]``
    (slabs; the ray is known to hit it)."""
    d = np.column_stack([np.cos(angle), np.sin(angle)])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - x) / d, (hi - x) / d
    t = np.where(d != 0.0, np.minimum(t1, t2), -np.inf)
    return np.maximum(t[:, 0], t[:, 1])


def _range_max(values: np.ndarray, first: np.ndarray, length: np.ndarray) -> np.ndarray:
    """``max(values[b % len(values)] for b in first .. first + length - 1)`` per row,
    ``first < len(values)``, ``length <= len(values)`` (a sparse table)."""
    size = len(values)
    table = [np.concatenate([values, values])]
    span = 1
    while 2 * span <= size:
        prev = table[-1]
        table.append(np.maximum(prev[:-span], prev[span:]))
        span *= 2
    level = np.floor(np.log2(np.maximum(length, 1))).astype(np.int64)
    out = np.empty(len(first))
    for lv in np.unique(level):
        rows = level == lv
        f, n = first[rows], length[rows]
        out[rows] = np.maximum(table[lv][f], table[lv][f + n - (1 << lv)])
    return out
