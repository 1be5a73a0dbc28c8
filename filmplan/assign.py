"""Task assignment: which drone films which actor from which viewpoint.

:func:`assign_ilp` solves the assignment exactly as an integer program (cvxpy, solved by
HiGHS): it covers as many actors as possible, then uses as many drones as possible, then
minimises the summed per-drone cost, with the cameras on one actor spread out in bearing.
:func:`assign_ring_greedy` is the paper's [1]_ greedy scheme on the 12-point rings, kept
as a baseline. :func:`assignment_problems` is the independent validator of either result.

This is the only module that imports cvxpy.

References
----------
.. [1] A. Rauniyar, J. Li, S. Scherer, "Enhancing Multi-Drone Coordination for Filming
   Group Behaviours in Dynamic Environments": ``X* = argmin C(X)`` subject to
   ``coverage(X) = n``; spare agents take diverse viewpoints.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from filmplan.errors import BackendError, SceneError
from filmplan.grid import UNREACHABLE, Grid, wrap_angle
from filmplan.scene import PlannerSettings
from filmplan.viewpoints import Viewpoint, ViewpointSet

__all__ = [
    "Assignment",
    "assign_ilp",
    "assign_ring_greedy",
    "assignment_problems",
    "bearing_conflict",
    "pair_cost",
    "yaw_cliques",
]

logger = logging.getLogger(__name__)

_TWO_PI = 2.0 * math.pi
# Bearing separations are compared with this slack [rad], so that an exact tie (two
# symmetric cells exactly ``min_yaw_separation_deg`` apart) counts as separated however
# atan2 rounds; the ILP, the greedy and the validator all use it.
_ANGLE_TOL = 1e-9


@dataclass(frozen=True, slots=True, kw_only=True)
class Assignment:
    """Drones to viewpoints, with the solver's statistics.

    Parameters
    ----------
    method : str
        ``"ilp"`` or ``"ring-greedy"``.
    viewpoint : tuple of (Viewpoint or None)
        Per drone, its viewpoint (None: unassigned).
    actor : tuple of (int or None)
        Per drone, the actor its viewpoint films.
    covered : tuple of int
        Actors, ascending, in the ``covers`` of some chosen viewpoint.
    status : str
        cvxpy status of the HiGHS solve: ``"optimal"``; ``"user_limit"`` when the time
        limit stopped it and its best incumbent is returned; ``"user_limit_greedy"`` when it
        stopped without an incumbent (or a worse one than the greedy fallback) and that
        fallback is returned. ``"greedy"`` for :func:`assign_ring_greedy`;
        ``"no_viewpoints"`` when no drone can reach any viewpoint.
    objective : float or None
        The maximised weighted objective (see :func:`assign_ilp`); None without a solve.
    cost : float
        Sum of :func:`pair_cost` over the assigned drones [m].
    solve_time_s : float
        HiGHS run time (ILP) or the greedy's wall time [s].
    n_variables, n_constraints : int
        Size of the integer program (0 for the greedy).
    """

    method: str
    viewpoint: tuple[Viewpoint | None, ...]
    actor: tuple[int | None, ...]
    covered: tuple[int, ...]
    status: str
    objective: float | None = None
    cost: float = 0.0
    solve_time_s: float = 0.0
    n_variables: int = 0
    n_constraints: int = 0

    @property
    def n_assigned(self) -> int:
        """Number of drones with a viewpoint."""
        return sum(v is not None for v in self.viewpoint)

    @property
    def vertices(self) -> tuple[int | None, ...]:
        """Per drone, the vertex of its viewpoint."""
        return tuple(None if v is None else v.vertex for v in self.viewpoint)


# --------------------------------------------------------------------------- shared rules
def pair_cost(
    vp: Viewpoint,
    steps: int,
    cell_size: float,
    settings: PlannerSettings,
    previous_actor: int | None,
) -> float:
    """Cost [m] of sending one drone to ``vp``.

    ``cell_size * steps + quality_weight * (1 - quality)``, plus ``switch_penalty`` when
    the drone filmed another actor at the previous plan (none if it was unassigned).

    Parameters
    ----------
    vp : Viewpoint
    steps : int
        Grid shortest-path distance [steps] from the drone to ``vp.vertex``.
    cell_size : float
        Cell side [m].
    settings : PlannerSettings
    previous_actor : int or None
        The drone's actor in the previous assignment.
    """
    cost = cell_size * float(steps) + settings.quality_weight * (1.0 - vp.quality)
    if previous_actor is not None and previous_actor != vp.actor:
        cost += settings.switch_penalty
    return cost


def intercept_steps(
    grid: Grid, viewpoints: Sequence[Viewpoint], tracks: np.ndarray, dist: np.ndarray
) -> np.ndarray:
    """Steps until each drone can be on each viewpoint's moving point: ``(m, V)``.

    A viewpoint moves with its actor (``actor(t) + offset``). A drone ``dist[d, w]`` steps
    from the cell ``w`` that point lies in at step ``j`` can be there at step ``j`` when
    ``dist <= j`` (waiting if early), so it can join the viewpoint's track at the first
    such ``j``: the time to catch the viewpoint, not the distance to where it is now (a
    view that comes towards the drone is caught sooner, one that runs away later). Steps
    whose point lies outside the map or in a cell the drone cannot reach do not count.
    When no step of the horizon ``H`` qualifies the catch lies beyond it, and the pair
    costs ``max(H + 1, dist[d, w_j])`` for the last step ``j`` that counts (where the
    viewpoint is when the horizon ends, as if it stopped there); with no step left at
    all it is ``UNREACHABLE``.

    Parameters
    ----------
    grid : Grid
    viewpoints : sequence of Viewpoint
    tracks : numpy.ndarray
        ``(n, H + 1, 2)`` the actors' positions [m] at the next ``H + 1`` steps, the
        first at planning time.
    dist : numpy.ndarray
        ``(m, n_vertices)`` shortest-path distances [steps] from the drones.

    >>> g = Grid.from_rows(["......"])
    >>> vp = Viewpoint(actor=0, yaw=0.0, tilt=0.0, distance=1.0, vertex=1, position=(1.5, 0.5, 1.0),
    ...                offset=(1.0, 0.0), bearing=0.0, quality=1.0, covers=(0,))
    >>> walking = np.array([[[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [3.5, 0.5]]])
    >>> dist = g.distance_maps([5])  # a drone ahead of the walking actor
    >>> int(dist[0, 1]), intercept_steps(g, [vp], walking, dist).tolist()
    (4, [[2]])
    """
    vp_list = list(viewpoints)
    m = dist.shape[0]
    if not vp_list:
        return np.zeros((m, 0), dtype=np.int64)
    actor = np.array([v.actor for v in vp_list], dtype=np.int64)
    offset = np.array([v.offset for v in vp_list], dtype=float)
    _, verts, inside = grid.vertices_of(tracks[actor] + offset[:, None, :])  # (V, H + 1)
    h = tracks.shape[1] - 1
    when = np.arange(h + 1, dtype=np.int64)
    out = np.empty((m, len(vp_list)), dtype=np.int64)
    for d in range(m):
        steps = np.where(inside, dist[d, verts], UNREACHABLE)  # (V, H + 1)
        caught = steps <= when
        # Not caught within the horizon: the steps to where the viewpoint is at its
        # last step inside the map and in reach.
        valid = steps < UNREACHABLE
        last = h - np.argmax(valid[:, ::-1], axis=1)
        later = np.maximum(h + 1, steps[np.arange(len(vp_list)), last])
        out[d] = np.where(caught.any(axis=1), caught.argmax(axis=1), later)
    return np.minimum(out, UNREACHABLE)


def missed_steps(viewpoints: Sequence[Viewpoint], reach: np.ndarray) -> np.ndarray:
    """Steps of the horizon a drone on each viewpoint would not film its actor: ``(m, V)``.

    Those before it catches the viewpoint (``reach``, e.g. :func:`intercept_steps`) and,
    after, those at which the viewpoint carried along with its actor does not hold
    (``Viewpoint.window``, its sample ``s`` at step ``s + 1``). ``UNREACHABLE`` stays.

    >>> from filmplan.viewpoints import Viewpoint
    >>> vp = Viewpoint(actor=0, yaw=0.0, tilt=0.0, distance=1.0, vertex=1, position=(1.5, 0.5, 1.0),
    ...                offset=(1.0, 0.0), bearing=0.0, quality=0.5, covers=(0,),
    ...                window=(True, False, True, False))
    >>> missed_steps([vp], np.array([[0], [3], [6]])).tolist()
    [[2], [4], [6]]
    """
    reach = np.asarray(reach, dtype=np.int64)
    windows = np.array([v.window for v in viewpoints], dtype=bool).reshape(len(viewpoints), -1)
    h = windows.shape[1]
    # after[v, j]: steps from j + 1 to the horizon's end at which viewpoint v fails.
    after = np.zeros((len(viewpoints), h + 1), dtype=np.int64)
    after[:, :h] = np.cumsum(~windows[:, ::-1], axis=1)[:, ::-1]
    cols = np.arange(len(viewpoints))[None, :]
    misses = after[cols, np.clip(reach, 1, h + 1) - 1]
    return np.where(reach >= UNREACHABLE, UNREACHABLE, reach + misses)


def _gap(a: float, b: float) -> float:
    """Counter-clockwise angle [rad] from bearing ``a`` to bearing ``b``, in ``[0, 2 pi)``."""
    g = (b - a) % _TWO_PI
    return 0.0 if g >= _TWO_PI else g


def bearing_conflict(a: float, b: float, separation: float) -> bool:
    """Whether bearings ``a`` and ``b`` [rad] are closer than ``separation`` [rad] around
    the circle (the pairwise rule the clique constraints encode)."""
    limit = separation - _ANGLE_TOL
    return _gap(a, b) < limit or _gap(b, a) < limit


def yaw_cliques(bearings: Sequence[float], separation: float) -> tuple[frozenset[int], ...]:
    """Maximal windows ``[b_i, b_i + separation)`` (circular) of mutually conflicting bearings.

    (Separations are compared with a 1e-9 rad slack in favour of "separated", here, in
    :func:`bearing_conflict` and in :func:`assignment_problems` alike.)

    Choosing a set ``S`` of the bearings with at most one in each window is *exactly*
    choosing them pairwise ``separation`` apart, for ``0 <= separation <= pi``: two chosen
    bearings in one window differ by less than ``separation``; and if chosen ``u, w``
    conflict, with ``w`` at most ``separation`` counter-clockwise of ``u`` (the ``u`` that is
    "behind"), both lie in ``u``'s window. Windows contained in another are dropped
    (implied), as are single-element ones.

    Parameters
    ----------
    bearings : sequence of float
        Bearings [rad].
    separation : float
        Minimum separation [rad].

    Returns
    -------
    tuple of frozenset of int
        Index sets, each to be constrained to at most one chosen element.

    Examples
    --------
    >>> [sorted(c) for c in yaw_cliques([0.0, 0.5, 1.0, 6.0], 0.6)]
    [[0, 1], [1, 2], [0, 3]]
    """
    b = np.asarray(bearings, dtype=float)
    # _gap(b_i, b_j) for every pair, with its arithmetic (numpy's % is Python's on floats).
    gap = (b[None, :] - b[:, None]) % _TWO_PI
    inside = np.where(gap >= _TWO_PI, 0.0, gap) < separation - _ANGLE_TOL
    big = np.flatnonzero(inside.sum(axis=1) >= 2)
    win = inside[big].astype(np.int64)
    # Window w is implied by o when w < o, or when w == o and o comes first.
    common = win @ win.T
    size = win.sum(axis=1)
    subset = common == size[:, None]  # subset[w, o]: w is within o
    equal = subset & subset.T
    earlier = np.arange(len(big))[None, :] < np.arange(len(big))[:, None]
    implied = (subset & ~equal) | (equal & earlier)
    np.fill_diagonal(implied, False)
    return tuple(
        frozenset(np.flatnonzero(inside[i]).tolist())
        for i, dropped in zip(big.tolist(), implied.any(axis=1).tolist(), strict=True)
        if not dropped
    )


def _check_common(
    vps: ViewpointSet, drone_dist: np.ndarray, cell_size: float, previous: Assignment | None
) -> np.ndarray:
    dist = np.asarray(drone_dist)
    if dist.ndim != 2:
        raise SceneError(
            f"drone_dist must be a 2D array (drones, vertices), got shape {dist.shape}"
        )
    if not np.issubdtype(dist.dtype, np.integer):
        if not np.all(np.isfinite(dist)) or np.any(dist != np.round(dist)):
            raise SceneError("drone_dist must hold whole numbers of steps")
        dist = dist.astype(np.int64)
    if np.any(dist < 0):
        raise SceneError("drone_dist must not be negative")
    top = max((v.vertex for v in vps.viewpoints), default=-1)
    if top >= dist.shape[1]:
        raise SceneError(
            f"drone_dist has {dist.shape[1]} vertex columns but a viewpoint lies on vertex {top}"
        )
    if not (cell_size > 0 and math.isfinite(cell_size)):
        raise SceneError(f"cell_size must be positive, got {cell_size!r}")
    if previous is not None and len(previous.actor) != dist.shape[0]:
        raise SceneError(
            f"previous assignment has {len(previous.actor)} drones, "
            f"drone_dist has {dist.shape[0]} rows"
        )
    return dist


def _covered(chosen: Sequence[Viewpoint | None]) -> tuple[int, ...]:
    return tuple(sorted({a for v in chosen if v is not None for a in v.covers}))


def _result(
    method: str,
    chosen: list[Viewpoint | None],
    costs: list[float],
    status: str,
    **stats: float | int | None,
) -> Assignment:
    return Assignment(
        method=method,
        viewpoint=tuple(chosen),
        actor=tuple(None if v is None else v.actor for v in chosen),
        covered=_covered(chosen),
        status=status,
        cost=float(sum(costs)),
        **stats,  # type: ignore[arg-type]
    )


# --------------------------------------------------------------------------- ILP
def _groups(keys: np.ndarray) -> list[np.ndarray]:
    """The indices of ``keys`` grouped by value, groups in the order of their first
    index, each ascending (what appending ``p`` to ``groups[keys[p]]`` in order gives)."""
    order = np.argsort(keys, kind="stable")
    ends = np.flatnonzero(np.diff(keys[order])) + 1
    parts = np.split(order, ends) if len(order) else []
    return sorted(parts, key=lambda g: int(g[0]))


def _packing_rows(
    vps: ViewpointSet, pd: np.ndarray, pi: np.ndarray, settings: PlannerSettings
) -> tuple[list[np.ndarray], int]:
    """The ``<= 1`` rows of :func:`assign_ilp` over the pairs ``(pd[p], pi[p])`` (drone,
    viewpoint), each as its ascending pair indices: one viewpoint a drone, one drone a
    cell, and the yaw-diversity cliques; and how many cliques."""
    vp_list = vps.viewpoints

    def several_drones(ps: np.ndarray) -> bool:
        return bool(pd[ps].min() != pd[ps].max())

    rows = [ps for ps in _groups(pd) if len(ps) >= 2]
    vertex = np.array([v.vertex for v in vp_list], dtype=np.int64)
    rows += [ps for ps in _groups(vertex[pi]) if several_drones(ps)]
    by_vp = {int(pi[g[0]]): g for g in _groups(pi)}
    sep = math.radians(settings.min_yaw_separation_deg)
    n_cliques = 0
    of_actor: dict[int, list[int]] = {}
    for i in sorted(by_vp):
        of_actor.setdefault(vp_list[i].actor, []).append(i)
    for a in range(vps.n_actors):
        idx = of_actor.get(a, [])
        for clique in yaw_cliques([vp_list[i].bearing for i in idx], sep):
            ps = np.concatenate([by_vp[idx[k]] for k in sorted(clique)])
            if several_drones(ps):  # one drone alone: implied by its own row
                rows.append(ps)
                n_cliques += 1
    return rows, n_cliques


def _cover_matrix(
    vps: ViewpointSet, pi: np.ndarray, m: int
) -> tuple[list[int], sp.csr_matrix, Callable[[Viewpoint], tuple[int, ...]]]:
    """The actors :func:`assign_ilp` can cover, the ``(actors, pairs)`` 0/1 matrix of
    which pair (of viewpoint ``pi[p]``) films which, and the rule: the actors a
    viewpoint counts as filming.

    With a drone for every actor that can be filmed, each actor gets a camera of its own
    (the paper's coverage(X) = n): framing a neighbour by chance does not count, since
    it does not last as the actors part. With fewer drones, every actor inside a
    viewpoint's field of view counts, so one drone may film several."""
    vp_list = vps.viewpoints
    used = np.unique(pi).tolist()
    targetable = {vp_list[i].actor for i in used}
    own_only = m >= len(targetable)

    def filmed(v: Viewpoint) -> tuple[int, ...]:
        if not own_only:
            return v.covers
        # An actor no drone can take as its own target still counts when framed.
        return tuple(a for a in v.covers if a == v.actor or a not in targetable)

    films = {i: filmed(vp_list[i]) for i in used}
    cover_actors = sorted({a for f in films.values() for a in f})
    cover_row = {a: r for r, a in enumerate(cover_actors)}
    # Per viewpoint its rows; per pair those of its viewpoint, in the pair's order.
    count = np.zeros(len(vp_list), dtype=np.int64)
    rows_of = [np.zeros(0, dtype=np.int64)] * len(vp_list)
    for i, f in films.items():
        count[i] = len(f)
        rows_of[i] = np.array([cover_row[a] for a in f], dtype=np.int64)
    n = count[pi]
    b_cols = np.repeat(np.arange(len(pi)), n)
    b_rows = np.concatenate([rows_of[i] for i in pi.tolist()]) if len(pi) else b_cols
    b = sp.csr_matrix((np.ones(len(b_rows)), (b_rows, b_cols)), shape=(len(cover_actors), len(pi)))
    return cover_actors, b, filmed


def assign_ilp(
    vps: ViewpointSet,
    drone_dist: np.ndarray,
    cell_size: float,
    settings: PlannerSettings,
    previous: Assignment | None = None,
    time_limit: float = 10.0,
    *,
    reach: np.ndarray | None = None,
) -> Assignment:
    """Optimal assignment of drones to viewpoints by an integer program.

    Variables: ``x[d, v]`` binary for every drone ``d`` and viewpoint ``v`` it can reach
    (``drone_dist[d, v.vertex] < UNREACHABLE``); ``y[a]`` binary for every actor some
    reachable viewpoint covers. Constraints:

    - each drone takes at most one viewpoint;
    - no two drones on one cell (``sum`` over the pairs on a vertex ``<= 1``);
    - ``y[a] <= sum`` of the ``x`` whose viewpoint films ``a``: when there are at least as
      many drones as actors with a reachable viewpoint, a viewpoint films its own actor
      (and any framed actor that has no reachable viewpoint of its own), so every actor
      gets a camera of its own; with fewer drones, every actor in its ``covers`` (one
      drone may frame several);
    - yaw diversity: for every window of :func:`yaw_cliques` over the bearings of one
      actor's viewpoints, ``sum`` over all drones ``<= 1`` (exactly: cameras on one actor
      pairwise ``min_yaw_separation_deg`` apart).

    Objective, maximised: ``W1 * sum(y) + W2 * sum(x) - sum(c * x)`` with ``c`` the
    :func:`pair_cost`. The weights come from the data and make it lexicographic: with
    ``C = sum over drones of its largest pair cost``, any solution's cost lies in
    ``[0, C]``, so ``W2 = C + 1`` makes one more assigned drone outweigh any cost change and
    ``W1 = m * W2 + C + 1`` makes one more covered actor outweigh both. Hence: first the
    most actors covered (all coverable ones when ``m >= n``, the paper's
    ``coverage(X) = n``), then the most drones used, then the least cost. HiGHS runs with a
    zero relative MIP gap, so "optimal" is optimal for this order.

    Parameters
    ----------
    vps : ViewpointSet
        Candidates, e.g. from :func:`~filmplan.viewpoints.make_viewpoints`.
    drone_dist : numpy.ndarray
        ``(m, n_vertices)`` shortest-path distances [steps] from each drone's cell,
        ``UNREACHABLE`` where unreachable.
    cell_size : float
        Cell side [m].
    settings : PlannerSettings
        ``quality_weight``, ``switch_penalty`` [m] and ``min_yaw_separation_deg`` [deg].
    previous : Assignment, optional
        The previous plan's assignment, for the switch penalty (hysteresis).
    time_limit : float
        HiGHS time limit [s]. Reaching it is not an error: the best incumbent is returned
        with status ``"user_limit"``; without one (or when it is worse) a feasible greedy
        assignment (most new coverage first, then cheapest) with ``"user_limit_greedy"``.
    reach : numpy.ndarray, optional
        ``(m, len(vps.viewpoints))`` steps [steps] each drone needs to each viewpoint, used
        instead of the distance to its vertex (e.g. :func:`intercept_steps`, the time to
        catch a viewpoint that moves with its actor); ``UNREACHABLE`` where unreachable.

    Returns
    -------
    Assignment

    Raises
    ------
    SceneError
        If ``drone_dist`` or ``previous`` does not fit ``vps``.
    BackendError
        If cvxpy or HiGHS fails (not for a time limit).

    Notes
    -----
    The integer program is solved without pruning, its linear relaxation first: where the
    relaxation's optimum is integral (within 1e-6; it was on every re-plan with at least
    as many drones as actors measured, ``benchmarks/assignment_lp.py``) it is the
    integer optimum, and HiGHS' simplex finds it 5-20x faster than its branch and bound;
    otherwise the integer program is solved. HiGHS is deterministic, so the same input
    gives the same assignment; among equally good assignments the solver's choice is
    kept (the relaxation and branch and bound may choose different ones).
    """
    dist = _check_common(vps, drone_dist, cell_size, previous)
    if not (time_limit > 0):
        raise SceneError(f"time_limit must be positive, got {time_limit!r}")
    m = dist.shape[0]
    vp_list = vps.viewpoints
    prev_actor: list[int | None] = list(previous.actor) if previous is not None else [None] * m

    # Every reachable (drone, viewpoint) pair, drone-major, costed as pair_cost does.
    verts = np.array([v.vertex for v in vp_list], dtype=np.int64)
    steps = dist[:, verts] if len(vp_list) else np.zeros((m, 0), dtype=np.int64)
    if reach is not None:
        if np.shape(reach) != steps.shape:
            raise SceneError(
                f"reach must have shape (drones, viewpoints) = {steps.shape}, got {np.shape(reach)}"
            )
        steps = np.asarray(reach, dtype=np.int64)
    pd, pi = np.nonzero(steps < UNREACHABLE)
    pairs = list(zip(pd.tolist(), pi.tolist(), strict=True))
    quality = np.array([v.quality for v in vp_list], dtype=float)
    own = np.array([v.actor for v in vp_list], dtype=np.int64)
    before = np.array([-1 if a is None else a for a in prev_actor], dtype=np.int64)
    c = cell_size * steps[pd, pi].astype(float) + settings.quality_weight * (1.0 - quality[pi])
    switched = (before[pd] >= 0) & (before[pd] != own[pi])
    c = np.where(switched, c + settings.switch_penalty, c)
    if not pairs:
        logger.info("assign_ilp: no drone can reach a viewpoint")
        return _result("ilp", [None] * m, [], "no_viewpoints")

    n_pairs = len(pairs)
    rows, n_cliques = _packing_rows(vps, pd, pi, settings)
    cover_actors, b, filmed = _cover_matrix(vps, pi, m)

    max_cost = np.zeros(m)
    np.maximum.at(max_cost, pd, c)
    c_total = float(max_cost.sum())
    w2 = c_total + 1.0
    w1 = m * w2 + c_total + 1.0

    a_mat = None
    if rows:
        a_rows = np.repeat(np.arange(len(rows)), [len(ps) for ps in rows])
        a_cols = np.concatenate(rows)
        a_mat = sp.csr_matrix((np.ones(len(a_cols)), (a_rows, a_cols)), shape=(len(rows), n_pairs))
    # The linear relaxation first: where its optimum is integral (as it is on most
    # re-plans) it is the integer program's optimum, found in a tenth of the time.
    solved = _solve_program(b, a_mat, w1, w2 - c, time_limit, integer=False)
    if not solved.integral:
        solved = _solve_program(b, a_mat, w1, w2 - c, time_limit, integer=True)
    status, has_solution, solve_time = solved.status, solved.has_solution, solved.solve_time
    n_constraints = len(rows) + len(cover_actors)
    sizes = {
        "n_variables": n_pairs + len(cover_actors),
        "n_constraints": n_constraints,
        "solve_time_s": solve_time,
    }
    picked: list[int] = []
    if status in ("optimal", "optimal_inaccurate", "user_limit") and has_solution:
        picked = [int(p) for p in np.flatnonzero(solved.x > 0.5)]
    elif status != "user_limit":
        raise BackendError(
            f"HiGHS returned status {status!r} on the assignment ILP, which is always "
            "feasible (no drone assigned)"
        )

    def weighted(ps: list[int]) -> float:
        covered = {a for p in ps for a in filmed(vp_list[pairs[p][1]])}
        return float(w1 * len(covered) + sum(w2 - float(c[p]) for p in ps))

    if status == "user_limit":
        sep = math.radians(settings.min_yaw_separation_deg)
        fallback = _greedy_pairs(pairs, c, vp_list, sep, filmed)
        if not has_solution or weighted(fallback) > weighted(picked):
            logger.warning(
                "assign_ilp: time limit %.3g s reached %s; using the greedy fallback",
                time_limit,
                "without an incumbent" if not has_solution else "with a worse incumbent",
            )
            picked, status = fallback, "user_limit_greedy"
        else:
            logger.warning(
                "assign_ilp: time limit %.3g s reached; using HiGHS' incumbent", time_limit
            )
    chosen: list[Viewpoint | None] = [None] * m
    for p in picked:
        d, i = pairs[p]
        chosen[d] = vp_list[i]
    out = _result(
        "ilp", chosen, [float(c[p]) for p in picked], status, objective=weighted(picked), **sizes
    )
    logger.debug(
        "assign_ilp: %d vars, %d rows (%d yaw cliques), %s in %.3f s, covered %s",
        sizes["n_variables"],
        n_constraints,
        n_cliques,
        status,
        solve_time,
        out.covered,
    )
    return out


@dataclass(frozen=True)
class _Solved:
    status: str
    has_solution: bool
    x: np.ndarray
    integral: bool
    solve_time: float


def _solve_program(
    b: sp.csr_matrix,
    a_mat: sp.csr_matrix | None,
    w1: float,
    gain: np.ndarray,
    time_limit: float,
    *,
    integer: bool,
) -> _Solved:
    """Maximise ``w1 * sum(y) + gain @ x`` subject to ``y <= b @ x`` and ``a_mat @ x <= 1``
    with HiGHS: the binary program, or (``integer=False``) its relaxation to ``[0, 1]``,
    whose solution is ``integral`` when every value is within 1e-6 of 0 or 1."""
    import cvxpy as cp  # the one module that needs it; imported late to keep import light

    kind = {"boolean": True} if integer else {"bounds": [0, 1]}
    x = cp.Variable(len(gain), **kind)
    y = cp.Variable(b.shape[0], **kind)
    constraints = [y <= b @ x]
    if a_mat is not None:
        constraints.append(a_mat @ x <= 1)
    problem = cp.Problem(cp.Maximize(w1 * cp.sum(y) + gain @ x), constraints)
    try:
        with _quiet_solver():
            # No presolve: it cost 4x the solve of the integer program.
            problem.solve(
                solver=cp.HIGHS,
                verbose=False,
                time_limit=float(time_limit),
                mip_rel_gap=0.0,
                presolve="off",
            )
    except cp.SolverError as exc:
        raise BackendError(f"HiGHS failed on the assignment ILP: {exc}") from None
    stats = problem.solver_stats
    solve_time = (
        float(stats.solve_time) if stats is not None and stats.solve_time is not None else 0.0
    )
    info = stats.extra_stats if stats is not None else None
    has_solution = getattr(info, "primal_solution_status", 2) == 2 and x.value is not None
    values = np.asarray(x.value) if has_solution else np.zeros(len(gain))
    both = np.concatenate([values, np.asarray(y.value)]) if has_solution else values
    integral = has_solution and bool(np.all(np.minimum(np.abs(both), np.abs(1 - both)) <= 1e-6))
    return _Solved(str(problem.status), has_solution, values, integral, solve_time)


def _greedy_pairs(
    pairs: list[tuple[int, int]],
    c: np.ndarray,
    vp_list: Sequence[Viewpoint],
    sep: float,
    filmed: Callable[[Viewpoint], tuple[int, ...]],
) -> list[int]:
    """A feasible assignment for when the solver has none: while a pair adds coverage,
    take the one adding the most actors (then cheapest); then the cheapest pairs left.
    Every pick respects the drone, cell and yaw-separation rules. Ties by pair index."""
    chosen: list[int] = []
    busy: set[int] = set()
    cells: set[int] = set()
    covered: set[int] = set()

    def allowed(p: int) -> bool:
        d, i = pairs[p]
        v = vp_list[i]
        return (
            d not in busy
            and v.vertex not in cells
            and not any(
                vp_list[pairs[q][1]].actor == v.actor
                and bearing_conflict(vp_list[pairs[q][1]].bearing, v.bearing, sep)
                for q in chosen
            )
        )

    for want_coverage in (True, False):
        while True:
            best, best_key = None, None
            for p in range(len(pairs)):
                if not allowed(p):
                    continue
                gain = len(set(filmed(vp_list[pairs[p][1]])) - covered)
                if want_coverage and gain == 0:
                    continue
                key = (-gain if want_coverage else 0, float(c[p]), p)
                if best_key is None or key < best_key:
                    best, best_key = p, key
            if best is None:
                break
            chosen.append(best)
            busy.add(pairs[best][0])
            cells.add(vp_list[pairs[best][1]].vertex)
            covered.update(filmed(vp_list[pairs[best][1]]))
    return sorted(chosen)


@contextlib.contextmanager
def _quiet_solver() -> Iterator[None]:
    """Keep HiGHS off stdout/stderr and cvxpy's warnings out of the user's way.

    The HiGHS library prints its banner from C++ when the first solver object is built,
    before any option can switch logging off, so the process-level descriptors 1 and 2
    are pointed at a temporary file for the solve; what was written is passed on to
    ``logger.debug``. (Output of other threads during the solve ends up there too.)
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    with tempfile.TemporaryFile(mode="w+b") as sink, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            saved = [os.dup(1), os.dup(2)]
        except OSError:  # no descriptors to protect (e.g. a daemon with 1 and 2 closed)
            yield
            return
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            yield
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            sink.seek(0)
            text = sink.read().decode(errors="replace").strip()
            if text:
                logger.debug("HiGHS output:\n%s", text)
            for w in caught:
                logger.debug("cvxpy: %s", w.message)


# --------------------------------------------------------------------------- greedy
def assign_ring_greedy(
    vps: ViewpointSet,
    drone_dist: np.ndarray,
    cell_size: float,
    settings: PlannerSettings,
    previous: Assignment | None = None,
) -> Assignment:
    """The paper's greedy assignment on ring viewpoints (baseline).

    1. Actors in index order: each takes, among the free drones and its own ring points on
       free cells, the pair of least :func:`pair_cost` (with ``quality_weight =
       switch_penalty = 0`` that is the nearest drone by grid distance).
    2. Spare drones: repeatedly, the cheapest pair of a free drone and a ring point on a free
       cell whose actor is covered, at least ``min_yaw_separation_deg`` in bearing from the
       cameras already on that actor.

    Ties are broken by drone index, then viewpoint index. No two drones share a cell.

    Parameters
    ----------
    vps : ViewpointSet
        Normally from :func:`~filmplan.viewpoints.ring_viewpoints`.
    drone_dist, cell_size, settings, previous
        As in :func:`assign_ilp`.

    Returns
    -------
    Assignment
        Status ``"greedy"`` (``"no_viewpoints"`` if no drone reaches any point).

    Raises
    ------
    SceneError
        If ``drone_dist`` or ``previous`` does not fit ``vps``.
    """
    start = time.perf_counter()
    dist = _check_common(vps, drone_dist, cell_size, previous)
    m = dist.shape[0]
    vp_list = vps.viewpoints
    prev_actor: list[int | None] = list(previous.actor) if previous is not None else [None] * m
    sep = math.radians(settings.min_yaw_separation_deg)
    chosen: list[Viewpoint | None] = [None] * m
    chosen_cost: list[float] = []
    used: set[int] = set()

    def cheapest(candidates: Iterator[int]) -> tuple[float, int, int] | None:
        best = None
        cand = list(candidates)
        for d in range(m):
            if chosen[d] is not None:
                continue
            for i in cand:
                v = vp_list[i]
                steps = int(dist[d, v.vertex])
                if steps >= UNREACHABLE or v.vertex in used:
                    continue
                key = (pair_cost(v, steps, cell_size, settings, prev_actor[d]), d, i)
                if best is None or key < best:
                    best = key
        return best

    def take(pick: tuple[float, int, int]) -> None:
        cost, d, i = pick
        chosen[d] = vp_list[i]
        chosen_cost.append(cost)
        used.add(vp_list[i].vertex)

    for a in range(vps.n_actors):
        pick = cheapest(i for i, v in enumerate(vp_list) if v.actor == a)
        if pick is not None:
            take(pick)
    while True:
        covered = set(_covered(chosen))
        on_actor = [v for v in chosen if v is not None]
        pick = cheapest(
            i
            for i, v in enumerate(vp_list)
            if v.actor in covered
            and not any(
                u.actor == v.actor and bearing_conflict(u.bearing, v.bearing, sep) for u in on_actor
            )
        )
        if pick is None:
            break
        take(pick)
    status = "greedy" if any(v is not None for v in chosen) else "no_viewpoints"
    return _result(
        "ring-greedy", chosen, chosen_cost, status, solve_time_s=time.perf_counter() - start
    )


# --------------------------------------------------------------------------- validator
def assignment_problems(assignment: Assignment, settings: PlannerSettings) -> tuple[str, ...]:
    """Everything wrong with an assignment, as messages (empty: valid).

    Checks: per-drone tuples of one length; ``actor[d]`` is ``viewpoint[d].actor``; no two
    drones on one cell; cameras on one actor pairwise at least
    ``settings.min_yaw_separation_deg`` apart in bearing; ``covered`` is the union of the
    chosen viewpoints' ``covers``.

    Parameters
    ----------
    assignment : Assignment
    settings : PlannerSettings

    Returns
    -------
    tuple of str
    """
    out: list[str] = []
    vps, actors = assignment.viewpoint, assignment.actor
    if len(vps) != len(actors):
        out.append(f"{len(vps)} viewpoints but {len(actors)} actors per drone")
    for d, (v, a) in enumerate(zip(vps, actors, strict=False)):
        if (v is None) != (a is None) or (v is not None and v.actor != a):
            out.append(
                f"drone {d}: actor {a} does not match its viewpoint's actor "
                f"{None if v is None else v.actor}"
            )
    seen: dict[int, int] = {}
    for d, v in enumerate(vps):
        if v is None:
            continue
        if v.vertex in seen:
            out.append(f"drones {seen[v.vertex]} and {d} share vertex {v.vertex}")
        else:
            seen[v.vertex] = d
    sep = math.radians(settings.min_yaw_separation_deg)
    for d, v in enumerate(vps):
        for e in range(d + 1, len(vps)):
            u = vps[e]
            if v is None or u is None or u.actor != v.actor:
                continue
            gap = abs(wrap_angle(u.bearing - v.bearing))
            if gap < sep - _ANGLE_TOL:
                out.append(
                    f"drones {d} and {e} on actor {v.actor} are {math.degrees(gap):.1f} deg "
                    f"apart, below {settings.min_yaw_separation_deg:g} deg"
                )
    if tuple(assignment.covered) != _covered(vps):
        out.append(f"covered {assignment.covered} is not the union of covers {_covered(vps)}")
    return tuple(out)
