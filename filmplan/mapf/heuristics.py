"""Admissible high-level heuristics for CBS: CG, DG and WDG (CBSH, CBSH2).

Each builds a graph over the agents of a constraint-tree node and returns a lower bound
on how much the node's sum of costs must still rise:

- ``cg``: an edge (weight 1) for each pair with a cardinal conflict;
- ``dg``: an edge (weight 1) for each pair whose MDDs admit no pair of conflict-free
  paths (dependent; cardinal pairs are dependent);
- ``wdg``: each dependent pair weighted with the extra cost of solving the pair alone
  optimally under the node's constraints (a two-agent CBS with a small node budget;
  when the budget runs out, the best bound it proved, at least 1).

The bound is a minimum weighted vertex cover (``x_a + x_b >= w_ab``, ``x >= 0``
integers): exact per connected component up to :data:`EXACT_COMPONENT` agents (and
:data:`EXACT_WORK` value combinations), else the weight of a greedy matching, which is
a lower bound on any cover.

References
----------
Felner, Li, Boyarski, Ma, Cohen, Kumar, Koenig, "Adding heuristics to conflict-based
search for multi-agent path finding", ICAPS 2018 (CG). Li, Felner, Boyarski, Ma,
Koenig, "Improved heuristics for multi-agent path finding with conflict-based search",
IJCAI 2019 (DG, WDG).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from filmplan.mapf.astar import PlanStatus
from filmplan.mapf.env import Constraint, Environment

__all__ = ["HEURISTICS", "PairSide", "min_vertex_cover", "pair_delta"]

#: Names accepted by ``CBSOptions(heuristic=...)``.
HEURISTICS = ("none", "cg", "dg", "wdg")
#: Pair rise that stands for "this pair has no joint solution".
INFEASIBLE = 1 << 20
#: Largest connected component whose cover is solved exactly ...
EXACT_COMPONENT = 10
#: ... as long as its search space, (largest weight + 1) ** size, is at most this.
EXACT_WORK = 1 << 17


def min_vertex_cover(edges: Mapping[tuple[int, int], int]) -> int:
    """Lower bound on the minimum weighted vertex cover of ``edges`` (exact when small).

    Examples
    --------
    >>> min_vertex_cover({(0, 1): 1, (1, 2): 1, (2, 0): 1})
    2
    >>> min_vertex_cover({(0, 1): 2, (1, 2): 3})
    3
    """
    adj: dict[int, dict[int, int]] = {}
    for (a, b), w in edges.items():
        if w > 0:
            adj.setdefault(a, {})[b] = w
            adj.setdefault(b, {})[a] = w
    seen: set[int] = set()
    total = 0
    for s in sorted(adj):
        if s in seen:
            continue
        comp = [s]
        seen.add(s)
        i = 0
        while i < len(comp):
            for t in adj[comp[i]]:
                if t not in seen:
                    seen.add(t)
                    comp.append(t)
            i += 1
        if len(comp) == 1:
            continue
        top = max(w for v in comp for w in adj[v].values())
        if len(comp) <= EXACT_COMPONENT and (top + 1) ** len(comp) <= EXACT_WORK:
            total += _exact_cover(comp, adj)
        else:
            total += _matching_bound(comp, adj)
    return total


def _matching_bound(comp: list[int], adj: dict[int, dict[int, int]]) -> int:
    """Weight of a greedy matching: each matched edge needs its own weight in any cover."""
    es = sorted(((w, a, b) for a in comp for b, w in adj[a].items() if a < b), key=lambda e: -e[0])
    used: set[int] = set()
    out = 0
    for w, a, b in es:
        if a not in used and b not in used:
            used.update((a, b))
            out += w
    return out


def _exact_cover(comp: list[int], adj: dict[int, dict[int, int]]) -> int:
    """Branch and bound over integer vertex values, highest degree first."""
    order = sorted(comp, key=lambda v: (-len(adj[v]), v))
    pos = {v: i for i, v in enumerate(order)}
    value: dict[int, int] = {}
    best = _matching_upper(comp, adj)

    def rec(i: int, cost: int) -> None:
        nonlocal best
        if cost >= best:
            return
        if i == len(order):
            best = cost
            return
        v = order[i]
        lo = 0
        hi = 0
        for u, w in adj[v].items():
            if pos[u] < i:
                lo = max(lo, w - value[u])
            else:
                hi = max(hi, w)
        for x in range(lo, max(lo, hi) + 1):
            value[v] = x
            rec(i + 1, cost + x)
        del value[v]

    rec(0, 0)
    return best


def _matching_upper(comp: list[int], adj: dict[int, dict[int, int]]) -> int:
    """A feasible cover (each vertex at its largest incident weight), plus one."""
    return sum(max(adj[v].values()) for v in comp) + 1


@dataclass(frozen=True, slots=True)
class PairSide:
    """One agent of a pair: its constraints, and its optimal path and cost under them."""

    agent: int
    constraints: Sequence[Constraint]
    path: tuple[int, ...]
    cost: int


def pair_delta(
    env: Environment,
    first: PairSide,
    second: PairSide,
    *,
    node_budget: int,
    deadline: float | None,
) -> tuple[int, int, int]:
    """How much the pair ``first, second`` must rise over their costs' sum to stop
    conflicting.

    A two-agent CBS (earliest conflict first) from the given optimal single-agent paths,
    with at most ``node_budget`` expansions; other agents are ignored, so the answer is
    a lower bound for the full problem.

    Returns
    -------
    (delta, calls, expansions) : tuple of int
        ``delta`` [steps]: exact when the budget sufficed, else the best bound proved
        (lowest open cost minus ``cost_a + cost_b``); :data:`INFEASIBLE` when the pair
        has no joint solution under these constraints at all.
    """
    a, cons_a, path_a, cost_a = first.agent, first.constraints, first.path, first.cost
    b, cons_b, path_b, cost_b = second.agent, second.constraints, second.path, second.cost
    base = cost_a + cost_b
    n = env.n_agents
    calls = low = 0
    counter = 0
    # Node: (cost, tie, extra constraints of a, of b, path a, path b, cost a, cost b).
    heap: list[
        tuple[int, int, tuple[Constraint, ...], tuple[Constraint, ...], tuple, tuple, int, int]
    ] = [(base, 0, (), (), path_a, path_b, cost_a, cost_b)]
    expanded = 0
    while heap:
        cost, _, xa, xb, pa, pb, ca, cb = heap[0]
        conflicts = env.conflicts(a, pa, b, pb)
        if not conflicts:
            return cost - base, calls, low
        if expanded >= node_budget or (deadline is not None and time.perf_counter() > deadline):
            return cost - base, calls, low
        heapq.heappop(heap)
        expanded += 1
        c = min(conflicts, key=lambda c: (c.k, c.is_edge))
        for con in env.split(c):
            agent = con.agent
            if agent == a:
                nxa, nxb = (*xa, con), xb
                cons = [*cons_a, *nxa]
                other = pb
            else:
                nxa, nxb = xa, (*xb, con)
                cons = [*cons_b, *nxb]
                other = pa
            avoid: list[tuple[int, ...] | None] = [None] * n
            avoid[b if agent == a else a] = other
            plan = env.plan(agent, cons, avoid=avoid, deadline=deadline)
            calls += 1
            low += plan.expanded
            if plan.status == PlanStatus.TIME_LIMIT:
                return cost - base, calls, low
            if plan.cost is None:
                continue
            if agent == a:
                npa, npb, nca, ncb = plan.path, pb, plan.cost, cb
            else:
                npa, npb, nca, ncb = pa, plan.path, ca, plan.cost
            counter += 1
            heapq.heappush(heap, (nca + ncb, counter, nxa, nxb, npa, npb, nca, ncb))
    return INFEASIBLE, calls, low
