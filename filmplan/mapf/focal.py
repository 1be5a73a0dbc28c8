"""Focal space-time search for one agent: the low level of ECBS and EECBS.

A bounded-suboptimal variant of :func:`~filmplan.mapf.astar.space_time_astar` over the
same integer-encoded states (``min(k, S) * n + v``, see :mod:`filmplan.mapf.astar`):
the open list is split into FOCAL, the states with ``f <= w * f_min``, expanded in order
of fewest conflicts with the other agents' paths, and the rest, kept aside until
``f_min`` rises. The answer costs at most ``w * f_min``, and ``f_min`` at the end is a
lower bound on the agent's optimal join time under its constraints — what the high
level sums into its bound.

The other agents' paths arrive as an :class:`Occupancy`: bit masks of the agents on
every vertex key and move key, so one dict look-up answers "how many others are here"
(``(mask & not_me).bit_count()``), and the same table finds the high-level conflicts.

:func:`focal_plan` runs it for one agent of an environment, with the environment's own
move lists, heuristic rows and forbidden keys (moving obstacles, constraints, the
agent's first move).

References
----------
Pearl, Kim, "Studies in semi-admissible heuristics", IEEE TPAMI 4 (1982) (focal search).
Barer, Sharon, Stern, Felner, "Suboptimal variants of the conflict-based search
algorithm for the multi-agent pathfinding problem", SoCS 2014.
Li, Ruml, Koenig, "EECBS: A bounded-suboptimal search for multi-agent path finding",
AAAI 2021.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

from filmplan.grid import UNREACHABLE
from filmplan.mapf.astar import PlanStatus, SearchInputs, track_goals
from filmplan.mapf.env import Conflict, Constraint, Environment, track_join_time

__all__ = ["FocalPlan", "Occupancy", "focal_plan", "focal_search"]

#: Multiplier that orders the pair (time, conflicts) of a state as one int.
_SPAN = 1 << 24
#: How many expansions pass between two looks at the wall clock.
_CLOCK_EVERY = 1024


@dataclass(frozen=True, slots=True, kw_only=True)
class FocalPlan:
    """The answer of one focal search.

    Attributes
    ----------
    path : tuple of int
        Vertex at every step from ``k = 0``, ending on the last track vertex; empty
        without a path.
    cost : int or None
        Join time [steps] of ``path``, at most ``w * lower_bound``; None without a path.
    lower_bound : int
        ``f_min`` when the search stopped [steps]: no path under the constraints joins
        earlier. For ``"no_path"`` it is meaningless (0).
    conflicts : int
        Conflicts of ``path`` with the other agents' paths (vertex and swap, counted
        per step and agent, up to the step the agent joins its goal).
    expanded : int
        States taken off the focal list.
    status : str
        ``"found"``, ``"no_path"`` or ``"time_limit"``.
    """

    path: tuple[int, ...]
    cost: int | None
    lower_bound: int
    conflicts: int
    expanded: int
    status: str

    @classmethod
    def none(cls, lower_bound: int, expanded: int, status: str) -> FocalPlan:
        """The answer without a path."""
        return cls(
            path=(),
            cost=None,
            lower_bound=lower_bound,
            conflicts=0,
            expanded=expanded,
            status=status,
        )


class Occupancy:
    """Which agents are on each vertex key and traverse each move key.

    Time is capped at ``horizon`` ``H``: every path holds its last vertex, so the layer
    ``H`` stands for every step ``k >= H`` once ``H`` is at least the longest path's last
    step. ``vertex[k * n + v]`` is the bit mask of the agents on ``v`` at step ``k``;
    ``swap[(k * n + v) * n + u]`` that of the agents moving ``u -> v`` from ``k`` — the
    key an agent moving ``v -> u`` at ``k`` would swap with.
    """

    __slots__ = ("n", "horizon", "vertex", "swap", "held")

    def __init__(self, n: int, paths: Sequence[Sequence[int] | None], horizon: int = 0) -> None:
        self.n = n
        self.horizon = max([horizon, *(len(p) - 1 for p in paths if p)])
        self.vertex: dict[int, int] = {}
        self.swap: dict[int, int] = {}
        self.held: dict[int, int] = {}
        for a, p in enumerate(paths):
            if p:
                self.add(a, p)

    def add(self, agent: int, path: Sequence[int]) -> None:
        """Put ``path`` of ``agent`` in the table (it must not be there yet)."""
        last = len(path) - 1
        if last > self.horizon:
            self._extend(last)
        n, bit = self.n, 1 << agent
        vt, st = self.vertex, self.swap
        for k in range(last):
            key = k * n + path[k]
            vt[key] = vt.get(key, 0) | bit
            u, v = path[k], path[k + 1]
            if u != v:
                key = (k * n + v) * n + u
                st[key] = st.get(key, 0) | bit
        g = path[last]
        for k in range(last, self.horizon + 1):
            key = k * n + g
            vt[key] = vt.get(key, 0) | bit
        self.held[agent] = g

    def remove(self, agent: int, path: Sequence[int]) -> None:
        """Take ``path`` of ``agent`` (as added) out of the table."""
        last = len(path) - 1
        n, keep = self.n, ~(1 << agent)
        vt, st = self.vertex, self.swap
        for k in range(last):
            key = k * n + path[k]
            m = vt[key] & keep
            if m:
                vt[key] = m
            else:
                del vt[key]
            u, v = path[k], path[k + 1]
            if u != v:
                key = (k * n + v) * n + u
                m = st[key] & keep
                if m:
                    st[key] = m
                else:
                    del st[key]
        g = path[last]
        for k in range(last, self.horizon + 1):
            key = k * n + g
            m = vt[key] & keep
            if m:
                vt[key] = m
            else:
                del vt[key]
        del self.held[agent]

    def replaced(self, agent: int, old: Sequence[int], new: Sequence[int]) -> Occupancy:
        """A copy of this table with ``agent`` on ``new`` instead of ``old``.

        The copy keeps this table's horizon (or grows it), which is still valid: the
        layers past the longest path only repeat the held vertices.
        """
        out = Occupancy.__new__(Occupancy)
        out.n, out.horizon = self.n, self.horizon
        out.vertex, out.swap, out.held = dict(self.vertex), dict(self.swap), dict(self.held)
        out.remove(agent, old)
        out.add(agent, new)
        return out

    def _extend(self, horizon: int) -> None:
        n, vt = self.n, self.vertex
        for agent, g in self.held.items():
            bit = 1 << agent
            for k in range(self.horizon + 1, horizon + 1):
                key = k * n + g
                vt[key] = vt.get(key, 0) | bit
        self.horizon = horizon

    def conflicts(
        self,
        agent: int,
        path: Sequence[int],
        skip: int = 0,
        relation: tuple[
            Sequence[AbstractSet[int]] | None,
            Mapping[tuple[int, int], AbstractSet[tuple[int, int]]] | None,
        ] = (None, None),
    ) -> list[Conflict]:
        """Conflicts of ``path`` of ``agent`` with the agents in the table, those of the
        conflict ``relation`` (vertex part, edge part; see
        :class:`~filmplan.mapf.env.Environment`) included.

        Agents whose bit is in ``skip`` (and ``agent`` itself) are ignored. The
        conflicts have ``a < b``, earliest first for each kind.
        """
        n, H = self.n, self.horizon
        notme = ~((1 << agent) | skip)
        vt, st = self.vertex, self.swap
        near, sweeps = relation
        out: list[Conflict] = []
        last = len(path) - 1

        def others(mask: int) -> Iterator[int]:
            while mask:
                low = mask & -mask
                mask ^= low
                yield low.bit_length() - 1

        for k in range(max(last, H) + 1):
            v = path[k] if k < last else path[last]
            base = (k if k < H else H) * n
            for b in others(vt.get(base + v, 0) & notme):
                out.append(Conflict(a=min(agent, b), b=max(agent, b), k=k, v=v))
            if near is not None:
                for w in sorted(near[v]):
                    for b in others(vt.get(base + w, 0) & notme):
                        out.append(_pair(agent, b, k, (v, -1), (w, -1)))
        if st:
            for k in range(min(last, H)):
                u, v = path[k], path[k + 1]
                if u == v:
                    continue
                for b in others(st.get((k * n + u) * n + v, 0) & notme):
                    if agent < b:
                        out.append(Conflict(a=agent, b=b, k=k, v=v, u=u))
                    else:
                        out.append(Conflict(a=b, b=agent, k=k, v=u, u=v))
        if sweeps is not None:
            # Related moves (never waits): the table keys a move x -> y under y -> x.
            for k in range(min(last, H)):
                u, v = path[k], path[k + 1]
                for x, y in sorted(sweeps.get((u, v), ())):
                    for b in others(st.get((k * n + y) * n + x, 0) & notme):
                        out.append(_pair(agent, b, k, (v, u), (y, x)))
        return out


def _pair(agent: int, b: int, k: int, mine: tuple[int, int], theirs: tuple[int, int]) -> Conflict:
    """A relation conflict of ``agent`` (at or moving to ``mine[0]`` from ``mine[1]``)
    with ``b`` (``theirs``), in the order ``a < b``."""
    (v, u), (w, x) = (mine, theirs) if agent < b else (theirs, mine)
    return Conflict(a=min(agent, b), b=max(agent, b), k=k, v=v, u=u, bv=w, bu=x)


def focal_plan(
    env: Environment,
    agent: int,
    constraints: Iterable[Constraint],
    w: float,
    occupancy: Occupancy | None,
    deadline: float | None = None,
) -> FocalPlan:
    """Focal search for ``agent`` of ``env`` under ``constraints`` (and the agent's
    first move and the moving obstacles), avoiding ``occupancy``."""
    inputs = env.search_inputs(
        agent,
        constraints,
        min_horizon=0 if occupancy is None else occupancy.horizon + 1,
    )
    assert inputs.track is not None  # mode "goal"
    return focal_search(
        start=env.starts[agent],
        n_vertices=env.n_vertices,
        moves=env.moves,
        heuristic=env.heuristic_rows(agent),
        inputs=inputs,
        w=w,
        occupancy=occupancy,
        agent=agent,
        deadline=deadline,
    )


def focal_search(
    *,
    start: int,
    n_vertices: int,
    moves: Sequence[Sequence[int]],
    heuristic: Sequence[Sequence[int]],
    inputs: SearchInputs,
    w: float,
    occupancy: Occupancy | None = None,
    agent: int = 0,
    deadline: float | None = None,
) -> FocalPlan:
    """A path of join time at most ``w * f_min`` with few conflicts (focal search).

    FOCAL holds the open states with ``f = k + h <= w * f_min`` and is expanded by
    fewest conflicts with ``occupancy``, then lowest ``f``, then the deeper state, then
    the smaller vertex, so the answer is the same on every run. A state reached again
    with a lower ``(k, conflicts)`` is updated (reopened if closed).

    Parameters
    ----------
    start, n_vertices, moves, heuristic
        As for :func:`~filmplan.mapf.astar.space_time_astar`.
    inputs : SearchInputs
        The goal track (required), horizon and forbidden vertices and moves
        (``min_join`` is not used).
    w : float
        Suboptimality factor, ``>= 1``.
    occupancy : Occupancy, optional
        The other agents' paths (``agent``'s own bit is ignored). Its horizon must be
        below ``inputs.horizon``.
    agent : int
        The agent searched for, to skip its own entries in ``occupancy``.
    deadline : float, optional
        ``time.perf_counter()`` value [s] after which the search gives up.

    Returns
    -------
    FocalPlan

    Examples
    --------
    >>> moves = [(0, 1), (1, 0, 2), (2, 1)]
    >>> p = focal_search(start=0, n_vertices=3, moves=moves, heuristic=[[2, 1, 0]],
    ...     inputs=SearchInputs(track=(2,), horizon=2, vertex_forbidden={1 * 3 + 1},
    ...                         edge_forbidden=set(), min_join=0), w=1.0)
    >>> p.path, p.cost, p.lower_bound
    ((0, 0, 1, 2), 3, 3)
    """
    track = inputs.track
    if track is None:
        raise ValueError("focal search needs a goal track")
    n = n_vertices
    S = inputs.horizon
    if S <= len(track) - 1:
        raise ValueError(f"horizon {S} must exceed the goal track end {len(track) - 1}")
    if not w >= 1.0:
        raise ValueError(f"w must be >= 1, got {w}")
    vforb = inputs.vertex_forbidden
    eforb = inputs.edge_forbidden
    use_eforb = bool(eforb)
    rows = list(heuristic[: S + 1])
    rows.extend([heuristic[-1]] * (S + 1 - len(rows)))
    goal_at, final_from = track_goals(track, n, S, moves, vforb, eforb)
    last, g_last = len(track) - 1, track[-1]

    h0 = rows[0][start]
    if start in vforb or not moves[start] or h0 >= UNREACHABLE or final_from >= UNREACHABLE:
        return FocalPlan.none(0, 0, PlanStatus.NO_PATH)

    if occupancy is not None and (occupancy.vertex or occupancy.swap):
        occ_v: dict[int, int] = occupancy.vertex
        occ_e: dict[int, int] = occupancy.swap
        H = occupancy.horizon
        if H >= S:
            raise ValueError(f"occupancy horizon {H} must be below the search horizon {S}")
    else:
        occ_v, occ_e, H = {}, {}, 0
    use_occ_e = bool(occ_e)
    notme = ~(1 << agent)
    span = _SPAN

    # best[key]: k * span + conflicts of the live entry of ``key``.
    best: dict[int, int] = {start: 0}
    parent: dict[int, int] = {start: -1}
    closed: set[int] = set()
    # Live open entries per f value: f_min is the smallest with a positive count.
    fcount: dict[int, int] = {h0: 1}
    live = 1
    fmin = h0
    bound = math.floor(w * fmin + 1e-9)
    focal: list[tuple[int, int, int, int]] = [(0, h0, 0, start)]
    aside: list[tuple[int, int, int, int]] = []
    pop, push = heapq.heappop, heapq.heappush
    expanded = 0
    goal_key = -1
    goal_c = 0
    while live:
        if fcount.get(fmin, 0) == 0:
            fmin += 1
            while fcount.get(fmin, 0) == 0:
                fmin += 1
            nb = math.floor(w * fmin + 1e-9)
            if nb > bound:
                bound = nb
                while aside and aside[0][0] <= bound:
                    f, negk, v, c = pop(aside)
                    push(focal, (c, f, negk, v))
        c, f, negk, v = pop(focal)
        k = -negk
        key = (k if k < S else S) * n + v
        if best[key] != k * span + c or key in closed:
            continue
        closed.add(key)
        fcount[f] -= 1
        live -= 1
        if k < last:
            if goal_at[k] == v:
                goal_key, goal_c = key, c
                break
        elif v == g_last and k >= final_from:
            goal_key, goal_c = key, c
            break
        expanded += 1
        if deadline is not None and expanded % _CLOCK_EVERY == 0:
            if time.perf_counter() > deadline:
                return FocalPlan.none(fmin, expanded, PlanStatus.TIME_LIMIT)
        k1 = k + 1
        ck = k if k < S else S
        ck1 = k1 if k1 < S else S
        base = ck1 * n
        hrow = rows[ck1]
        ebase = (ck * n + v) * n
        obase = (k1 if k1 < H else H) * n
        sbase = (k * n + v) * n if k < H else -1
        gk = k1 * span
        for x in moves[v]:
            nkey = base + x
            if nkey in vforb:
                continue
            if use_eforb and ebase + x in eforb:  # waits too: an actor may sweep over v
                continue
            hx = hrow[x]
            if hx >= UNREACHABLE:
                continue
            nc = c
            m = occ_v.get(obase + x)
            if m:
                m &= notme
                if m:
                    nc += m.bit_count()
            if use_occ_e and sbase >= 0 and x != v:
                m = occ_e.get(sbase + x)
                if m:
                    m &= notme
                    if m:
                        nc += m.bit_count()
            score = gk + nc
            prev = best.get(nkey)
            nf = k1 + hx
            if prev is not None:
                if prev <= score:
                    continue
                if nkey in closed:
                    closed.discard(nkey)
                else:
                    # The old entry goes stale; it no longer counts towards f_min.
                    fcount[prev // span + hx] -= 1
                    live -= 1
            best[nkey] = score
            parent[nkey] = key
            fcount[nf] = fcount.get(nf, 0) + 1
            live += 1
            if nf <= bound:
                push(focal, (nc, nf, -k1, x))
            else:
                push(aside, (nf, -k1, x, nc))
    if goal_key < 0:
        return FocalPlan.none(fmin, expanded, PlanStatus.NO_PATH)
    rev = []
    key = goal_key
    while key >= 0:
        rev.append(key % n)
        key = parent[key]
    rev.reverse()
    goal_k = len(rev) - 1
    rev.extend(track[goal_k + 1 :])
    path = tuple(rev)
    return FocalPlan(
        path=path,
        cost=track_join_time(path, track),
        lower_bound=fmin,
        conflicts=goal_c,
        expanded=expanded,
        status=PlanStatus.FOUND,
    )
