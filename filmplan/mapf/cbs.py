"""Conflict-based search: optimal multi-agent paths by sum of join times.

The high level searches a binary constraint tree best-first by sum of costs; each node
holds one path per agent, and a node with a conflict is split into two children that
each forbid one of the two agents the conflicting vertex (or move) at that step. The
low level is the environment's single-agent search (:meth:`Environment.plan`), so this
module never sees a grid.

Budgets: ``node_limit`` counts high-level expansions and is the deterministic budget
(same input, same limit, same paths byte for byte); ``time_limit`` [s] is a wall-clock
safety net. Running out of either returns a status, never raises, and with
``fallback=True`` returns collision-free paths from prioritized planning.

References
----------
Sharon, Stern, Felner, Sturtevant, "Conflict-based search for optimal multi-agent
pathfinding", Artificial Intelligence 219 (2015) 40-66.
Boyarski, Felner, Stern, Sharon, Tolpin, Betzalel, Shimony, "ICBS: Improved
conflict-based search algorithm for multi-agent pathfinding", IJCAI 2015 (cardinal
conflicts).
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import time
from collections.abc import Sequence

from filmplan.mapf.astar import AgentPlan
from filmplan.mapf.env import (
    Conflict,
    Constraint,
    Environment,
    MAPFResult,
    SearchStats,
)
from filmplan.mapf.prioritized import solve_prioritized

__all__ = ["solve_cbs", "choose_conflict", "candidate_conflicts"]

logger = logging.getLogger(__name__)

#: Cost rise that stands for "this child has no path" when ranking conflicts.
_NO_PATH = 1 << 30


class _Node:
    """A constraint-tree node; the constraints of an agent are found up the parent chain."""

    __slots__ = ("paths", "costs", "soc", "conflicts", "constraint", "parent")

    def __init__(
        self,
        paths: tuple[tuple[int, ...], ...],
        costs: tuple[int, ...],
        conflicts: tuple[Conflict, ...],
        constraint: Constraint | None,
        parent: _Node | None,
    ) -> None:
        self.paths = paths
        self.costs = costs
        self.soc = sum(costs)
        self.conflicts = conflicts
        self.constraint = constraint
        self.parent = parent

    def constraints_of(self, agent: int) -> list[Constraint]:
        """Every constraint on ``agent`` from the root to this node."""
        out = []
        node: _Node | None = self
        while node is not None:
            c = node.constraint
            if c is not None and c.agent == agent:
                out.append(c)
            node = node.parent
        return out


def _conflict_order(c: Conflict) -> tuple[int, bool, int, int, int, int]:
    return (c.k, c.is_edge, c.a, c.b, c.v, c.u)


def choose_conflict(conflicts: Sequence[Conflict]) -> Conflict:
    """The earliest conflict: earliest step, vertex before swap, then lowest agents.

    Parameters
    ----------
    conflicts : sequence of Conflict
        Non-empty.

    Returns
    -------
    Conflict
    """
    return min(conflicts, key=_conflict_order)


def candidate_conflicts(conflicts: Sequence[Conflict], count: int) -> list[Conflict]:
    """The ``count`` earliest conflicts, in the order of :func:`choose_conflict`."""
    return heapq.nsmallest(max(count, 1), conflicts, key=_conflict_order)


def _all_conflicts(env: Environment, paths: Sequence[Sequence[int]]) -> list[Conflict]:
    out: list[Conflict] = []
    for a in range(len(paths)):
        for b in range(a + 1, len(paths)):
            out.extend(env.conflicts(a, paths[a], b, paths[b]))
    return out


def solve_cbs(
    env: Environment,
    *,
    time_limit: float | None = 60.0,
    node_limit: int | None = None,
    fallback: bool = False,
    conflict_avoidance: bool = True,
    cardinal_lookahead: int = 8,
) -> MAPFResult:
    """Optimal paths (minimum sum of join times) by conflict-based search.

    Parameters
    ----------
    env : Environment
        The world and the agents (e.g. :class:`~filmplan.mapf.env.GridEnvironment`).
    time_limit : float or None
        Wall-clock budget [s]; None for none. The run stops with status
        ``"time_limit"`` when it passes, also inside a low-level search.
    node_limit : int or None
        Budget of high-level expansions; None for none. Deterministic.
    fallback : bool
        When CBS does not prove an optimum (limit reached or no solution), return
        prioritized planning's collision-free paths instead of none, with status
        ``"fallback_prioritized"`` and ``fallback_from`` the CBS status (see
        :func:`~filmplan.mapf.prioritized.solve_prioritized`, ``safe=True``; the
        fallback itself has no time limit).
    conflict_avoidance : bool
        Break ties in the low level towards fewer conflicts with the other agents'
        current paths (fewer high-level nodes, same optimum).
    cardinal_lookahead : int
        Prefer cardinal conflicts (both children cost more, Boyarski et al. 2015) by
        trying the children of up to this many earliest conflicts: the first cardinal
        one is split, else the one whose children cost most (semi-cardinal before
        non-cardinal, then earliest). 1 splits the earliest conflict untried. Any
        choice keeps the optimum; this one usually needs far fewer nodes.

    Returns
    -------
    MAPFResult
        ``status`` ``"optimal"`` with optimal paths, else ``"time_limit"``,
        ``"node_limit"`` or ``"infeasible"`` with no paths (or
        ``"fallback_prioritized"``); ``lower_bound`` is the cost of the best node left
        open (None when infeasible).

    Raises
    ------
    ValueError
        If a limit is negative.

    Examples
    --------
    Two agents swap ends of a corridor with a side pocket at its middle:

    >>> from filmplan.grid import Grid
    >>> from filmplan.mapf.env import GridEnvironment
    >>> g = Grid.from_rows(["@.@", "..."])
    >>> env = GridEnvironment(g, starts=[3, 5], goals=[[5], [3]])
    >>> r = solve_cbs(env)
    >>> r.status, r.soc, r.costs
    ('optimal', 7, (3, 4))
    """
    if time_limit is not None and not time_limit >= 0:
        raise ValueError(f"time_limit must be >= 0 s or None, got {time_limit}")
    if node_limit is not None and node_limit < 0:
        raise ValueError(f"node_limit must be >= 0 or None, got {node_limit}")
    t0 = time.perf_counter()
    deadline = None if time_limit is None else t0 + time_limit
    counts = {"expanded": 0, "generated": 0, "calls": 0, "low": 0}

    def finish(
        status: str, node: _Node | None, lower_bound: int | None, message: str
    ) -> MAPFResult:
        stats = SearchStats(
            nodes_expanded=counts["expanded"],
            nodes_generated=counts["generated"],
            low_level_calls=counts["calls"],
            low_level_expansions=counts["low"],
            runtime_s=time.perf_counter() - t0,
        )
        if node is not None:
            result = MAPFResult(
                paths=node.paths,
                costs=node.costs,
                soc=node.soc,
                lower_bound=lower_bound,
                makespan=max(len(p) for p in node.paths) - 1 if node.paths else 0,
                status=status,
                solver="cbs",
                stats=stats,
                message=message,
            )
        else:
            result = MAPFResult.without_paths(
                status=status, solver="cbs", stats=stats, lower_bound=lower_bound, message=message
            )
        logger.debug("cbs: %s", message)
        if status == "optimal" or not fallback:
            return result
        return _with_fallback(env, result)

    # Root: each agent alone, ties broken away from the paths planned before it.
    paths: list[tuple[int, ...]] = []
    costs: list[int] = []
    for a in range(env.n_agents):
        plan = env.plan(a, avoid=paths if conflict_avoidance else None, deadline=deadline)
        counts["calls"] += 1
        counts["low"] += plan.expanded
        if plan.status == "time_limit":
            return finish(
                "time_limit", None, None, f"time limit while planning agent {a} at the root"
            )
        if plan.cost is None:
            return finish("infeasible", None, None, f"agent {a} cannot reach its goal even alone")
        paths.append(plan.path)
        costs.append(plan.cost)
    root_paths = tuple(paths)
    root = _Node(root_paths, tuple(costs), tuple(_all_conflicts(env, root_paths)), None, None)
    counts["generated"] = 1
    heap: list[tuple[int, int, int, _Node]] = [(root.soc, len(root.conflicts), 0, root)]

    while heap:
        soc, _, _, node = heapq.heappop(heap)
        if not node.conflicts:
            # Every node taken off the open list counts as expanded, the solution too
            # (libMultiRobotPlanning's convention): a conflict-free root is 1, not 0.
            counts["expanded"] += 1
            return finish("optimal", node, soc, f"optimal sum of costs {soc}")
        if node_limit is not None and counts["expanded"] >= node_limit:
            return finish("node_limit", None, soc, f"node limit {node_limit} reached, bound {soc}")
        if deadline is not None and time.perf_counter() > deadline:
            return finish(
                "time_limit", None, soc, f"time limit {time_limit} s reached, bound {soc}"
            )
        counts["expanded"] += 1
        chosen: list[tuple[Constraint, AgentPlan]] = []
        best_gain = (-1, -1)
        for conflict in candidate_conflicts(node.conflicts, cardinal_lookahead):
            children = []
            for constraint in env.split(conflict):
                a = constraint.agent
                plan = env.plan(
                    a,
                    [constraint, *node.constraints_of(a)],
                    avoid=node.paths if conflict_avoidance else None,
                    deadline=deadline,
                )
                counts["calls"] += 1
                counts["low"] += plan.expanded
                if plan.status == "time_limit":
                    return finish(
                        "time_limit", None, soc, f"time limit {time_limit} s reached, bound {soc}"
                    )
                children.append((constraint, plan))
            # Cost increase of each child; a child without a path counts as infinite.
            rises = sorted(
                _NO_PATH if p.cost is None else p.cost - node.costs[c.agent] for c, p in children
            )
            gain = (rises[0], rises[-1])
            if gain > best_gain:
                best_gain, chosen = gain, children
            if gain[0] > 0:
                break
        for constraint, plan in chosen:
            if plan.cost is None:
                continue
            a = constraint.agent
            child_paths = node.paths[:a] + (plan.path,) + node.paths[a + 1 :]
            child_costs = node.costs[:a] + (plan.cost,) + node.costs[a + 1 :]
            kept = [c for c in node.conflicts if c.a != a and c.b != a]
            kept.extend(env.conflicts_with(a, plan.path, node.paths))
            child = _Node(child_paths, child_costs, tuple(kept), constraint, node)
            counts["generated"] += 1
            heapq.heappush(heap, (child.soc, len(child.conflicts), counts["generated"], child))
    return finish("infeasible", None, None, "every branch of the constraint tree is infeasible")


def _with_fallback(env: Environment, failed: MAPFResult) -> MAPFResult:
    """Replace a CBS result without paths by prioritized planning's safe paths."""
    backup = solve_prioritized(env, safe=True)
    s, b = failed.stats, backup.stats
    stats = SearchStats(
        nodes_expanded=s.nodes_expanded,
        nodes_generated=s.nodes_generated,
        low_level_calls=s.low_level_calls + b.low_level_calls,
        low_level_expansions=s.low_level_expansions + b.low_level_expansions,
        runtime_s=s.runtime_s + b.runtime_s,
    )
    return dataclasses.replace(
        backup,
        status="fallback_prioritized",
        solver="cbs",
        lower_bound=failed.lower_bound,
        stats=stats,
        fallback_from=failed.status,
        message=f"{failed.message}; fallback: {backup.message}",
    )
