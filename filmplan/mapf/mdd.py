"""Multi-valued decision diagrams: every optimal path of one agent, level by level.

The MDD of cost ``c`` of an agent holds the states ``(v, k)``, ``k = 0 .. c``, that lie on
some path of *join time* ``c`` that keeps the agent's constraints, the moving obstacles
and its goal track. With moving goals the goal is not one vertex: a path of join time
``c`` stands on ``g[c]`` at step ``c`` and then follows the track (and holds ``g[T]``)
without breaking anything. The MDD is built in two passes over the encoded space-time
graph of :mod:`filmplan.mapf.astar`:

1. forward reachability from ``(start, 0)`` through allowed vertices and moves, pruned
   by the admissible heuristic (``k + h(v, k) <= c``);
2. a backward sweep from the goal state ``(g[c], c)`` — only when following the track
   from ``c`` on is allowed — that keeps the forward states with an allowed move into
   a kept state of the next level.

It is only meaningful when ``c`` is the agent's optimal cost under its constraints (no
path joins earlier), which is what CBS holds in every node. Past ``c`` the agent is on
its track, one vertex per level: :func:`level_width` is 1 there.

References
----------
Sharon, Stern, Goldenberg, Felner, "The increasing cost tree search for optimal
multi-agent pathfinding", Artificial Intelligence 195 (2013) (MDDs). Boyarski et al.,
"ICBS", IJCAI 2015, and Li, Harabor, Stuckey, Koenig, "Pairwise symmetry reasoning for
multi-agent path finding search", Artificial Intelligence 301 (2021) (cardinal
conflicts from MDDs, CBSH2-RTC).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from filmplan.grid import UNREACHABLE
from filmplan.mapf.astar import SearchInputs, track_goals

__all__ = ["MDD", "build_mdd", "mdds_dependent"]


@dataclass(frozen=True, slots=True, kw_only=True)
class MDD:
    """The MDD of one agent for one cost.

    Attributes
    ----------
    cost : int
        Join time [steps] of its paths.
    levels : tuple of dict of int to tuple of int
        ``levels[k]`` maps each vertex at step ``k`` (``k = 0 .. cost``) to its
        successors at step ``k + 1`` inside the MDD (empty at ``k = cost``: from there
        the agent follows its track). Empty when no path of this cost exists.
    track : tuple of int
        The goal track; past ``cost`` the agent is at ``track[k]`` (``track[-1]`` past
        its end).
    """

    cost: int
    levels: tuple[dict[int, tuple[int, ...]], ...]
    track: tuple[int, ...]

    def at(self, k: int) -> int:
        """Track vertex at step ``k`` [steps] (where the agent is past ``cost``)."""
        t = self.track
        return t[k] if k < len(t) else t[-1]

    def width(self, k: int) -> int:
        """Number of vertices at step ``k`` [steps]; 1 past ``cost``."""
        return len(self.levels[k]) if k <= self.cost else 1


def build_mdd(
    *,
    start: int,
    n_vertices: int,
    moves: Sequence[Sequence[int]],
    heuristic: Sequence[Sequence[int]],
    inputs: SearchInputs,
    cost: int,
) -> MDD:
    """The MDD of join time ``cost`` (inputs encoded as for
    :func:`~filmplan.mapf.astar.space_time_astar`).

    Examples
    --------
    A 2x2 open square, from corner 0 to the opposite corner 3: two shortest paths.

    >>> moves = [(0, 1, 2), (1, 0, 3), (2, 0, 3), (3, 1, 2)]
    >>> m = build_mdd(start=0, n_vertices=4, moves=moves, heuristic=[[2, 1, 1, 0]],
    ...     inputs=SearchInputs(track=(3,), horizon=1, vertex_forbidden=set(),
    ...                         edge_forbidden=set(), min_join=0), cost=2)
    >>> [sorted(level) for level in m.levels]
    [[0], [1, 2], [3]]
    """
    track, horizon = inputs.track, inputs.horizon
    vertex_forbidden, edge_forbidden = inputs.vertex_forbidden, inputs.edge_forbidden
    if track is None:
        raise ValueError("an MDD needs a goal track")
    n = n_vertices
    S = horizon
    tr = tuple(track)
    empty = MDD(cost=cost, levels=(), track=tr)
    goal_at, final_from = track_goals(tr, n, S, moves, vertex_forbidden, edge_forbidden)
    last = len(tr) - 1
    if cost < last:
        g = goal_at[cost]
        if g < 0:
            return empty
    else:
        if cost < final_from:
            return empty
        g = tr[last]
    nrows = len(heuristic)
    vforb, eforb = vertex_forbidden, edge_forbidden
    if start in vforb or not moves[start] or heuristic[0][start] > cost:
        return empty
    fwd: list[set[int]] = [{start}]
    for k in range(cost):
        k1 = k + 1
        ck = k if k < S else S
        ck1 = k1 if k1 < S else S
        hrow = heuristic[k1 if k1 < nrows else -1]
        base = ck1 * n
        slack = cost - k1
        nxt: set[int] = set()
        for v in fwd[k]:
            ebase = (ck * n + v) * n
            for w in moves[v]:
                if w in nxt or hrow[w] > slack or hrow[w] >= UNREACHABLE:
                    continue
                if base + w in vforb or ebase + w in eforb:
                    continue
                nxt.add(w)
        if not nxt:
            return empty
        fwd.append(nxt)
    if g not in fwd[cost]:
        return empty
    levels: list[dict[int, tuple[int, ...]]] = [{} for _ in range(cost + 1)]
    levels[cost] = {g: ()}
    for k in range(cost - 1, -1, -1):
        ck = k if k < S else S
        after = levels[k + 1]
        here: dict[int, tuple[int, ...]] = {}
        for u in fwd[k]:
            ebase = (ck * n + u) * n
            succ = tuple(w for w in moves[u] if w in after and ebase + w not in eforb)
            if succ:
                here[u] = succ
        levels[k] = here
    if start not in levels[0]:
        return empty
    return MDD(cost=cost, levels=tuple(levels), track=tr)


def mdds_dependent(a: MDD, b: MDD) -> bool:
    """Whether two agents' MDDs hold no pair of paths free of conflicts between them.

    A joint search over pairs of MDD states (no shared vertex, no swap); past both
    costs the agents follow their tracks, which are compared step by step to the end
    of the longer one (then both hold forever). An empty MDD (no path of its cost)
    counts as independent.
    """
    if not a.levels or not b.levels:
        return False  # nothing known: "independent" keeps any bound built on it admissible
    top = max(a.cost, b.cost)
    end = max(len(a.track), len(b.track))
    x0, y0 = next(iter(a.levels[0])), next(iter(b.levels[0]))
    if x0 == y0:
        return True
    # Depth first: one conflict-free pair of paths is enough, and usually found at once.
    stack = [(0, x0, y0)]
    seen = {(0, x0, y0)}
    al, bl, ac, bc = a.levels, b.levels, a.cost, b.cost
    while stack:
        k, x, y = stack.pop()
        if k == top:
            ok = True
            for kk in range(top, end):
                x1, y1 = a.at(kk + 1), b.at(kk + 1)
                if x1 == y1 or (x1 == y and y1 == x):
                    ok = False
                    break
                x, y = x1, y1
            if ok:
                return False
            continue
        xs = al[k][x] if k < ac else (a.at(k + 1),)
        ys = bl[k][y] if k < bc else (b.at(k + 1),)
        k1 = k + 1
        for x1 in xs:
            for y1 in ys:
                if x1 != y1 and not (x1 == y and y1 == x):
                    state = (k1, x1, y1)
                    if state not in seen:
                        seen.add(state)
                        stack.append(state)
    return True
