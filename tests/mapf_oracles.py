"""Independent MAPF oracles and the random draws the solvers' claims are checked on.

Shared by the property tests and ``benchmarks/solver_claims.py`` (the long run). The
oracles share no code with the planners: they read the grid's cells directly and
search joint states of all agents at once.

- :func:`joint_feasible`: breadth-first search over joint states (configuration, and
  the step capped at the world's horizon): whether any plan exists.
- :func:`brute_force_soc`: A* over joint states with the agents' commitments to their
  goal tracks: the optimal sum of join times. A state is the step, every agent's
  vertex and which agents have *committed* to their goal track (joined it for good);
  each step costs one per uncommitted agent, so the cheapest way to commit everyone is
  the minimum sum of join times.
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque
from dataclasses import dataclass

import numpy as np

from filmplan.grid import Grid

INF = float("inf")

__all__ = ["Draw", "claim_draw", "joint_feasible", "brute_force_soc", "OracleBudget"]


class OracleBudget(Exception):
    """An oracle ran out of its state budget: the draw is undecided by it."""


def _grid_moves(grid: Grid, passable) -> list[tuple[int, ...]]:
    w, h = grid.width, grid.height
    ok = [
        not grid.blocked[v // w, v % w] and (passable is None or passable[v]) for v in range(w * h)
    ]
    moves = []
    for v in range(w * h):
        i, j = v % w, v // w
        if not ok[v]:
            moves.append(())
            continue
        nb = [v]
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < w and 0 <= b < h and ok[b * w + a]:
                nb.append(b * w + a)
        moves.append(tuple(nb))
    return moves


def _moves_of(world, passable) -> list[tuple[int, ...]]:
    """The move lists (the wait first) of a Grid, or ``world`` itself when it is already
    a list of them (a graph: ``GraphEnvironment.moves``)."""
    return _grid_moves(world, passable) if isinstance(world, Grid) else [tuple(m) for m in world]


def _related(q, nxt, relation) -> bool:
    """Whether two agents moving ``q -> nxt`` break the conflict relation."""
    near, sweeps = relation
    m = len(q)
    for i in range(m):
        for j in range(i + 1, m):
            if near is not None and nxt[j] in near[nxt[i]]:
                return True
            if sweeps is not None and (q[j], nxt[j]) in sweeps.get((q[i], nxt[i]), ()):
                return True
    return False


def _bfs(moves, src):
    d = {src: 0} if moves[src] else {}
    q = deque(d)
    while q:
        u = q.popleft()
        for x in moves[u]:
            if x not in d:
                d[x] = d[u] + 1
                q.append(x)
    return d


def brute_force_soc(
    grid,
    starts,
    goals,
    blocked_vertices=(),
    blocked_edges=(),
    passable=None,
    *,
    budget=None,
    first_moves=None,
    relation=(None, None),
):
    """Minimum sum of join times by A* over joint states; None if there is no plan.

    ``grid`` is a Grid or a graph's move lists (the wait first); ``first_moves[i]``,
    when not None, is where agent ``i`` must be at step 1; ``relation`` is an
    environment's ``(vertex_conflicts, edge_conflicts)``.

    Raises
    ------
    OracleBudget
        When more than ``budget`` joint states were pushed first.
    """
    moves = _moves_of(grid, passable)
    m = len(starts)
    bv = [frozenset(s) for s in blocked_vertices]
    be = [frozenset(e) | frozenset((b, a) for a, b in e) for e in blocked_edges]
    firsts = [None] * m if first_moves is None else list(first_moves)
    committed = int(any(f is not None for f in firsts))
    horizon = max([len(t) - 1 for t in goals] + [len(bv) - 1, len(be) - 1, committed])

    def g(i, k):
        t = goals[i]
        return t[k] if k < len(t) else t[-1]

    def vblocked(v, k):
        return bool(bv) and v in bv[min(k, len(bv) - 1)]

    def eblocked(u, v, k):
        return bool(be) and (u, v) in be[min(k, len(be) - 1)]

    dists = [[_bfs(moves, g(i, k)) for k in range(len(goals[i]))] for i in range(m)]

    def lb(i, v, k):
        """Earliest step at which agent i alone can stand on its track, minus k."""
        t = len(goals[i]) - 1
        for kk in range(k, t):
            if dists[i][kk].get(v, INF) <= kk - k:
                return kk - k
        return max(t - k, dists[i][t].get(v, INF))

    def h(pos, mask, k):
        return sum(lb(i, pos[i], k) for i in range(m) if not mask >> i & 1)

    def commits(pos, mask, k):
        free = [i for i in range(m) if not mask >> i & 1 and pos[i] == g(i, k)]
        for r in range(len(free) + 1):
            for sub in itertools.combinations(free, r):
                yield mask | sum(1 << i for i in sub)

    if any(not moves[s] or vblocked(s, 0) for s in starts):
        return None
    full = (1 << m) - 1
    heap, best = [], {}
    for mask in commits(tuple(starts), 0, 0):
        state = (0, tuple(starts), mask)
        best[state] = 0
        heapq.heappush(heap, (h(state[1], mask, 0), 0, state))
    while heap:
        f, cost, state = heapq.heappop(heap)
        if f == INF:
            return None
        if best.get(state, INF) < cost:
            continue
        k, pos, mask = state
        if mask == full and k >= horizon:
            return cost
        step = m - bin(mask).count("1")
        options = []
        for i in range(m):
            if mask >> i & 1:
                nxt = g(i, k + 1)
                options.append((nxt,) if nxt in moves[pos[i]] else ())
            else:
                options.append(moves[pos[i]])
            if k == 0 and firsts[i] is not None:
                options[i] = tuple(v for v in options[i] if v == firsts[i])
        for new in itertools.product(*options):
            if len(set(new)) < m:
                continue
            if any(vblocked(x, k + 1) for x in new):
                continue
            if any(eblocked(pos[i], new[i], k) for i in range(m)):  # waits too
                continue
            if any(
                pos[i] == new[j] and pos[j] == new[i] and pos[i] != new[i]
                for i in range(m)
                for j in range(i + 1, m)
            ):
                continue
            if _related(pos, new, relation):
                continue
            k1 = min(k + 1, horizon)
            for nmask in commits(new, mask, k + 1):
                nstate = (k1, new, nmask)
                ncost = cost + step
                if ncost < best.get(nstate, INF):
                    best[nstate] = ncost
                    if budget is not None and len(best) > budget:
                        raise OracleBudget(f"more than {budget} joint states")
                    heapq.heappush(heap, (ncost + h(new, nmask, k + 1), ncost, nstate))
    return None


@dataclass(frozen=True)
class Draw:
    """One random instance: a grid, agents with goal tracks, moving obstacles."""

    seed: int
    grid: Grid
    starts: list[int]
    goals: list[list[int]]
    blocked_vertices: list[frozenset[int]]
    blocked_edges: list[frozenset[tuple[int, int]]]

    def environment(self):
        """The draw as the solvers' :class:`~filmplan.mapf.env.GridEnvironment` (the
        oracles themselves read the draw's cells directly)."""
        from filmplan.mapf.env import GridEnvironment

        return GridEnvironment(
            self.grid,
            self.starts,
            self.goals,
            blocked_vertices=self.blocked_vertices,
            blocked_edges=self.blocked_edges,
        )

    def errors(self, paths) -> list[str]:
        """:func:`~filmplan.mapf.validate.validate_paths` of ``paths`` on the draw."""
        from filmplan.mapf.validate import validate_paths

        return validate_paths(
            self.grid,
            self.starts,
            self.goals,
            paths,
            blocked_vertices=self.blocked_vertices,
            blocked_edges=self.blocked_edges,
        )

    @property
    def moving(self) -> bool:
        return bool(self.blocked_vertices or self.blocked_edges) or any(
            len(t) > 1 for t in self.goals
        )


def claim_draw(
    seed: int,
    moving: bool,
    *,
    max_side: int = 6,
    agents: tuple[int, int] = (2, 8),
    min_density: float = 0.2,
) -> Draw | None:
    """A random draw: ``2..max_side`` cells a side, obstacle density in
    ``[min_density, min_density + 0.25]``, ``agents`` agents (inclusive range) with
    distinct starts and final goals in one free component (one draw in ten anywhere);
    with ``moving``, goal tracks for about half the agents and an actor walking the
    map. None when the map cannot hold the agents."""
    rng = np.random.default_rng(seed)
    w, h = (int(x) for x in rng.integers(2, max_side + 1, size=2))
    grid = Grid.random(w, h, float(rng.uniform(min_density, min_density + 0.25)), rng)
    free = [int(v) for v in grid.free_vertices()]
    if rng.random() >= 0.1:
        labels = grid.components()
        ids, counts = np.unique(labels[free], return_counts=True)
        big = ids[np.argmax(counts)] if len(ids) else -1
        free = [v for v in free if labels[v] == big]
    m = int(rng.integers(agents[0], agents[1] + 1))
    if len(free) < m + 1:
        return None
    starts = [int(v) for v in rng.choice(free, size=m, replace=False)]
    finals = [int(v) for v in rng.choice(free, size=m, replace=False)]
    goals: list[list[int]] = []
    for a in range(m):
        if not moving or rng.random() < 0.5:
            goals.append([finals[a]])
            continue
        track = [finals[a]]
        for _ in range(int(rng.integers(1, 4))):
            v = track[-1]
            track.append(int(rng.choice([v, *grid.neighbours(v)])))
        track.reverse()
        track[-1] = finals[a]
        goals.append(track)
    bv: list[frozenset[int]] = []
    be: list[frozenset[tuple[int, int]]] = []
    if moving and rng.random() < 0.7:
        # The actor starts off the agents' starts and does not end on a final goal (a
        # draw that no plan can solve for such a reason alone teaches little).
        v = int(rng.choice([u for u in free if u not in starts] or free))
        bv, be = actor_walk(grid, rng, v, finals)
    return Draw(seed, grid, starts, goals, bv, be)


def actor_walk(
    grid, rng, v: int, finals
) -> tuple[list[frozenset[int]], list[frozenset[tuple[int, int]]]]:
    """A random walk of 1-5 steps from ``v`` (waits allowed) that does not end on one of
    the ``finals``, as per-step blocked vertices and moves; in half the draws the actor
    leaves the map after it."""
    walk = [v]
    for _ in range(int(rng.integers(1, 6))):
        v = int(rng.choice([v, *grid.neighbours(v)]))
        walk.append(v)
    if walk[-1] in finals:
        walk.append(next((u for u in grid.neighbours(v) if u not in finals), v))
    bv = [frozenset({x}) for x in walk]
    be = [frozenset({(x, y)}) for x, y in itertools.pairwise(walk)]
    if rng.random() < 0.5:  # the actor leaves the map after its walk
        bv.append(frozenset())
        be.append(frozenset())
    return bv, be


def joint_feasible(
    grid,
    starts,
    goals,
    blocked_vertices=(),
    blocked_edges=(),
    *,
    budget: int | None = None,
    first_moves=None,
    relation=(None, None),
) -> bool:
    """Whether some sequence of valid joint moves brings every agent to the last vertex
    of its track at a step from which nothing changes any more (obstacles and tracks
    ended), by breadth-first search over ``(configuration, min(step, horizon))``.
    ``grid``, ``first_moves`` and ``relation`` as for :func:`brute_force_soc`.

    Raises
    ------
    OracleBudget
        When more than ``budget`` joint moves were generated first.
    """
    moves = _moves_of(grid, None)
    m = len(starts)
    bv = [frozenset(s) for s in blocked_vertices]
    be = [frozenset(e) | frozenset((b, a) for a, b in e) for e in blocked_edges]
    firsts = [None] * m if first_moves is None else list(first_moves)
    committed = int(any(f is not None for f in firsts))
    horizon = max([len(t) - 1 for t in goals] + [len(bv) - 1, len(be) - 1, committed])

    def vblocked(v, k):
        return bool(bv) and v in bv[min(k, len(bv) - 1)]

    def eblocked(u, v, k):
        return bool(be) and (u, v) in be[min(k, len(be) - 1)]

    finals = tuple(t[-1] for t in goals)
    start = (tuple(starts), 0)
    if any(not moves[s] or vblocked(s, 0) for s in starts) or len(set(starts)) < m:
        return False
    if m > 1 and not all(
        joint_feasible(grid, [s], [t], blocked_vertices, blocked_edges, first_moves=[f])
        for s, t, f in zip(starts, goals, firsts, strict=True)
    ):
        return False  # some agent cannot make it even alone

    def successors(q, k):
        """Joint moves from ``q`` at step ``k``, agent by agent: a vertex taken or a
        swap cuts the branch at once."""
        nxt: list[int] = []
        taken: set[int] = set()

        def place(i):
            if i == m:
                if not _related(q, nxt, relation):
                    yield tuple(nxt)
                return
            for v in moves[q[i]]:
                if v in taken or vblocked(v, k + 1) or eblocked(q[i], v, k):
                    continue
                if k == 0 and firsts[i] is not None and v != firsts[i]:
                    continue
                if v != q[i] and any(q[j] == v and nxt[j] == q[i] for j in range(i)):
                    continue  # agents i and j swap
                nxt.append(v)
                taken.add(v)
                yield from place(i + 1)
                nxt.pop()
                taken.discard(v)

        return place(0)

    seen = {start}
    queue = deque([start])
    work = 0
    while queue:
        q, k = queue.popleft()
        if k == horizon and q == finals:
            return True
        k1 = min(k + 1, horizon)
        for nxt in successors(q, k):
            work += 1
            if budget is not None and work > budget:
                raise OracleBudget(f"more than {budget} joint moves")
            state = (nxt, k1)
            if state in seen:
                continue
            seen.add(state)
            queue.append(state)
    return False


def check_cbs(d: Draw, brute: int | None, options, seed: int, node_limit: int = 2000):
    """CBS with ``options`` on draw ``d`` against its joint-A* optimum ``brute`` (None:
    infeasible): a proven optimum is ``brute`` with valid paths, a lower bound is at
    most ``brute``, and no optimum is claimed for an infeasible draw. Returns the
    result (CBS cannot prove most infeasible draws so: a small node budget runs out
    there; ``node_limit`` is the budget of a feasible draw)."""
    from filmplan.mapf.cbs import solve_cbs

    r = solve_cbs(
        d.environment(),
        time_limit=None,
        node_limit=300 if brute is None else node_limit,
        options=options,
    )
    if brute is None:
        assert r.status != "optimal", seed
        return r
    if r.lower_bound is not None:
        assert r.lower_bound <= brute, seed
    if r.status != "node_limit":
        assert r.status == "optimal" and r.soc == brute, seed
        assert d.errors(r.paths) == [], seed
    return r
