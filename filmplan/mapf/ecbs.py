"""Bounded-suboptimal conflict-based search: ECBS and EECBS.

Both split conflicts into constraints exactly as CBS does (:meth:`Environment.split`),
but search both levels with a focal list, trading optimality for speed within a
factor ``w``:

- the low level (:mod:`filmplan.mapf.focal`) returns, for each replanned agent, a path
  of join time at most ``w`` times a proven lower bound ``lb_i`` on its constrained
  optimum, with few conflicts with the other agents' paths;
- a node's lower bound is ``LB(N) = sum_i lb_i`` (each ``lb_i`` kept at least its
  parent's, as constraints only add up), so ``soc(N) <= w * LB(N)`` for every node, and
  the smallest ``LB`` left open bounds the optimum from below.

**ECBS** (Barer et al. 2014) expands, among the open nodes with
``soc <= w * min LB``, the one with fewest conflicts. **EECBS** (Li, Ruml, Koenig 2021)
uses explicit estimation search: OPEN by ``f^ = soc + h^`` with the cost-to-go ``h^``
learned online from the errors of the best child of each expansion, FOCAL the nodes of
OPEN with ``f^ <= w * min f^`` by fewest conflicts, CLEANUP by ``LB``; it expands the
FOCAL head if its cost is within ``w * min LB``, else the OPEN head if that is, else
the CLEANUP head (which raises the bound). Either returns the first conflict-free node
it selects: its sum of costs is at most ``w`` times the reported lower bound.

Both split the earliest conflict, and both bypass (Li et al. 2021, after Boyarski et
al. 2015): when the better child of an expansion has fewer conflicts and stays within
the bounds, the expanded node takes its paths and goes back on the lists instead.
There are no MDD, cardinal-conflict or WDG improvements here (yet), so the lower bound
rises only through the agents' own bounds; see ``docs/formats/mapf.md`` for the benchmark.

Budgets are as in :func:`~filmplan.mapf.cbs.solve_cbs`: ``node_limit`` counts
high-level expansions (deterministic), ``time_limit`` [s] is a wall-clock safety net;
either returns a status, never raises.

References
----------
Barer, Sharon, Stern, Felner, "Suboptimal variants of the conflict-based search
algorithm for the multi-agent pathfinding problem", SoCS 2014.
Li, Ruml, Koenig, "EECBS: A bounded-suboptimal search for multi-agent path finding",
AAAI 2021.
Thayer, Ruml, "Bounded suboptimal search: a direct approach using inadmissible
estimates", IJCAI 2011 (explicit estimation search, online learning of ``h^``).
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from collections.abc import Callable

from filmplan.mapf.astar import PlanStatus
from filmplan.mapf.env import (
    Conflict,
    Constraint,
    Environment,
    MAPFResult,
    SearchStats,
    Status,
    conflict_order,
)
from filmplan.mapf.focal import Occupancy, focal_plan

__all__ = ["solve_ecbs", "solve_eecbs"]

logger = logging.getLogger(__name__)

#: A conflict as ``(k, is_edge, a, b, v, u)``: tuples order like CBS's earliest-first.
#: Occupancy tables of expanded nodes kept for their children (least recent dropped).
_TABLES_KEPT = 32


class _Node:
    """A constraint-tree node; an agent's constraints are found up the parent chain."""

    __slots__ = (
        "paths",
        "costs",
        "lbs",
        "soc",
        "lb",
        "conflicts",
        "constraint",
        "parent",
        "id",
        "fhat",
        "closed",
        "bypassed",
    )

    def __init__(
        self,
        paths: tuple[tuple[int, ...], ...],
        costs: tuple[int, ...],
        lbs: tuple[int, ...],
        conflicts: list[Conflict],
        constraint: Constraint | None,
        parent: _Node | None,
        node_id: int,
    ) -> None:
        self.paths = paths
        self.costs = costs
        self.lbs = lbs
        self.soc = sum(costs)
        self.lb = sum(lbs)
        self.conflicts = conflicts
        self.constraint = constraint
        self.parent = parent
        self.id = node_id
        self.fhat = float(self.soc)
        self.closed = False
        self.bypassed = False

    def constraints_of(self, agent: int) -> list[Constraint]:
        out = []
        node: _Node | None = self
        while node is not None:
            c = node.constraint
            if c is not None and c.agent == agent:
                out.append(c)
            node = node.parent
        return out


def _dead(entry: tuple) -> bool:
    """Whether a list entry ``(..., id, node)`` is stale: its node was expanded, or
    changed its paths by a bypass (and got a new id) since the entry was pushed."""
    node = entry[-1]
    return node.closed or node.id != entry[-2]


class _Stop(Exception):
    """The wall clock ran out inside a low-level search."""


class _Search:
    """State shared by the two high levels: the world, counters, node expansion."""

    def __init__(
        self, env: Environment, w: float, deadline: float | None, bypass: bool = True
    ) -> None:
        self.env = env
        self.relation = (env.vertex_conflicts, env.edge_conflicts)
        self.bypass = bypass
        self.ids = 0
        self.w = w
        self.deadline = deadline
        self.expanded = 0
        self.generated = 0
        self.calls = 0
        self.low = 0
        #: The least lower bound seen open, reported when a limit stops the search.
        self.last_bound: int | None = None
        # Occupancy tables of recently expanded nodes: a child's table is its parent's
        # with one path replaced, far cheaper than building it from every path.
        self._tables: dict[int, Occupancy] = {}

    def root(self) -> _Node | None:
        """Each agent alone, steered away from the agents planned before it."""
        occ = Occupancy(self.env.n_vertices, [])
        paths, costs, lbs = [], [], []
        conflicts: list[Conflict] = []
        for a in range(self.env.n_agents):
            plan = focal_plan(self.env, a, (), self.w, occ, self.deadline)
            self.calls += 1
            self.low += plan.expanded
            if plan.status == PlanStatus.TIME_LIMIT:
                raise _Stop
            if plan.cost is None:
                return None
            conflicts.extend(occ.conflicts(a, plan.path, relation=self.relation))
            occ.add(a, plan.path)
            paths.append(plan.path)
            costs.append(plan.cost)
            lbs.append(plan.lower_bound)
        self.generated += 1
        return _Node(tuple(paths), tuple(costs), tuple(lbs), conflicts, None, None, 0)

    def children(self, node: _Node) -> list[_Node]:
        """The (up to two) children that resolve the earliest conflict of ``node``."""
        conflict = min(node.conflicts, key=conflict_order)
        occ = self._occupancy(node)
        out = []
        for constraint in self.env.split(conflict):
            agent = constraint.agent
            plan = focal_plan(
                self.env,
                agent,
                [constraint, *node.constraints_of(agent)],
                self.w,
                occ,
                self.deadline,
            )
            self.calls += 1
            self.low += plan.expanded
            if plan.status == PlanStatus.TIME_LIMIT:
                raise _Stop
            if plan.cost is None:
                continue
            kept = [c for c in node.conflicts if c.a != agent and c.b != agent]
            kept.extend(occ.conflicts(agent, plan.path, relation=self.relation))
            self.generated += 1
            out.append(
                _Node(
                    node.paths[:agent] + (plan.path,) + node.paths[agent + 1 :],
                    node.costs[:agent] + (plan.cost,) + node.costs[agent + 1 :],
                    node.lbs[:agent]
                    + (max(node.lbs[agent], plan.lower_bound),)
                    + node.lbs[agent + 1 :],
                    kept,
                    constraint,
                    node,
                    self.new_id(),
                )
            )
        return out

    def new_id(self) -> int:
        self.ids += 1
        return self.ids

    def try_bypass(self, node: _Node, kids: list[_Node], within: int) -> bool:
        """Adopt a child's paths into ``node`` when that costs at most ``within`` and
        has fewer conflicts, and its new path is within ``w`` of the agent's bound in
        ``node`` (Li et al. 2021, after Boyarski et al. 2015): the child's path obeys
        every constraint of ``node`` too. Then ``node`` goes back on the
        lists with a new id instead of being split."""
        if not self.bypass or not kids:
            return False
        best = min(kids, key=lambda c: (len(c.conflicts), c.soc, c.id))
        if best.soc > within or len(best.conflicts) >= len(node.conflicts):
            return False
        a = best.constraint.agent  # type: ignore[union-attr]
        # Keep every path within w of its agent's bound in ``node`` (the child's bound
        # comes from a constraint ``node`` does not have): that makes
        # soc <= w * LB hold for every node, so the node of least LB is always in FOCAL.
        if best.costs[a] > self.w * node.lbs[a] + 1e-9:
            return False
        occ = self._tables.pop(node.id, None)
        old = node.paths[a]
        node.paths, node.costs, node.soc = best.paths, best.costs, best.soc
        node.conflicts = best.conflicts
        node.id = self.new_id()
        node.closed = False
        node.bypassed = True
        if occ is not None:
            occ.remove(a, old)
            occ.add(a, node.paths[a])
            self._tables[node.id] = occ
        return True

    def _occupancy(self, node: _Node) -> Occupancy:
        tables = self._tables
        occ = tables.pop(node.id, None)
        if occ is None:
            parent = node.parent
            base = tables.get(parent.id) if parent is not None else None
            if base is not None and node.constraint is not None and not node.bypassed:
                a = node.constraint.agent
                occ = base.replaced(a, parent.paths[a], node.paths[a])  # type: ignore[union-attr]
            else:
                occ = Occupancy(self.env.n_vertices, node.paths)
        tables[node.id] = occ
        if len(tables) > _TABLES_KEPT:
            del tables[next(iter(tables))]
        return occ

    def stats(self, t0: float) -> SearchStats:
        return SearchStats(
            nodes_expanded=self.expanded,
            nodes_generated=self.generated,
            low_level_calls=self.calls,
            low_level_expansions=self.low,
            runtime_s=time.perf_counter() - t0,
        )


def _check(w: float, time_limit: float | None, node_limit: int | None) -> None:
    if not (isinstance(w, (int, float)) and w >= 1.0 and math.isfinite(w)):
        raise ValueError(f"w must be a finite number >= 1, got {w!r}")
    if time_limit is not None and not time_limit >= 0:
        raise ValueError(f"time_limit must be >= 0 s or None, got {time_limit}")
    if node_limit is not None and node_limit < 0:
        raise ValueError(f"node_limit must be >= 0 or None, got {node_limit}")


def _run(
    name: str,
    env: Environment,
    w: float,
    time_limit: float | None,
    node_limit: int | None,
    high_level: Callable[[_Search, _Node, int | None], tuple[Status, _Node | None, int | None]],
    bypass: bool,
) -> MAPFResult:
    _check(w, time_limit, node_limit)
    t0 = time.perf_counter()
    search = _Search(env, float(w), None if time_limit is None else t0 + time_limit, bypass)
    status: Status
    node: _Node | None = None
    bound: int | None = None
    try:
        root = search.root()
        if root is None:
            status, message = Status.INFEASIBLE, "an agent cannot reach its goal even alone"
        else:
            status, node, bound = high_level(search, root, node_limit)
            message = {
                Status.SOLVED: f"sum of costs {node.soc if node else None} <= {w} x bound {bound}",
                Status.NODE_LIMIT: f"node limit {node_limit} reached, bound {bound}",
                Status.TIME_LIMIT: f"time limit {time_limit} s reached, bound {bound}",
                Status.INFEASIBLE: "every branch of the constraint tree is infeasible",
            }[status]
    except _Stop:
        status, message = (
            Status.TIME_LIMIT,
            f"time limit {time_limit} s reached in a low-level search",
        )
        bound = search.last_bound
    stats = search.stats(t0)
    logger.debug("%s: %s", name, message)
    if node is None:
        return MAPFResult.without_paths(
            status=status, solver=name, stats=stats, lower_bound=bound, message=message
        )
    return MAPFResult(
        paths=node.paths,
        costs=node.costs,
        soc=node.soc,
        lower_bound=bound,
        makespan=max(len(p) for p in node.paths) - 1,
        status=status,
        solver=name,
        stats=stats,
        message=message,
    )


def _limit_hit(search: _Search, node_limit: int | None) -> Status | None:
    if node_limit is not None and search.expanded >= node_limit:
        return Status.NODE_LIMIT
    if search.deadline is not None and time.perf_counter() > search.deadline:
        return Status.TIME_LIMIT
    return None


def _ecbs(
    search: _Search, root: _Node, node_limit: int | None
) -> tuple[Status, _Node | None, int | None]:
    w = search.w
    # OPEN by lower bound; FOCAL (soc <= w * min LB) by conflicts; the rest aside by soc.
    open_: list[tuple[int, int, _Node]] = [(root.lb, root.id, root)]
    focal: list[tuple[int, int, int, _Node]] = []
    aside: list[tuple[int, int, _Node]] = [(root.soc, root.id, root)]
    bound = -1
    pop, push = heapq.heappop, heapq.heappush
    while True:
        while open_ and _dead(open_[0]):
            pop(open_)
        if not open_:
            return Status.INFEASIBLE, None, None
        lb_min = open_[0][0]
        search.last_bound = lb_min
        nb = math.floor(w * lb_min + 1e-9)
        if nb > bound:
            bound = nb
            while aside and aside[0][0] <= bound:
                entry = pop(aside)
                if not _dead(entry):
                    nd = entry[-1]
                    push(focal, (len(nd.conflicts), nd.soc, nd.id, nd))
        # The node of least LB is in FOCAL (soc <= w * LB of every node), so it is not empty.
        while _dead(focal[0]):
            pop(focal)
        node = focal[0][3]
        if not node.conflicts:
            search.expanded += 1
            return Status.SOLVED, node, lb_min
        hit = _limit_hit(search, node_limit)
        if hit:
            return hit, None, lb_min
        pop(focal)
        node.closed = True
        search.expanded += 1
        kids = search.children(node)
        if search.try_bypass(node, kids, bound):
            kids = [node]
        for child in kids:
            push(open_, (child.lb, child.id, child))
            if child.soc <= bound:
                push(focal, (len(child.conflicts), child.soc, child.id, child))
            else:
                push(aside, (child.soc, child.id, child))


def _eecbs(
    search: _Search, root: _Node, node_limit: int | None
) -> tuple[Status, _Node | None, int | None]:
    w = search.w
    cleanup: list[tuple[int, int, _Node]] = [(root.lb, root.id, root)]
    open_: list[tuple[float, int, int, _Node]] = [(root.fhat, len(root.conflicts), root.id, root)]
    focal: list[tuple[int, float, int, _Node]] = []
    aside: list[tuple[float, int, _Node]] = [(root.fhat, root.id, root)]
    threshold = -1.0
    # Online learning of the cost-to-go (Thayer and Ruml 2011, as in EECBS): mean
    # one-step errors of cost and of distance (conflicts) over the best children.
    sum_h = sum_d = 0.0
    n_err = 0
    pop, push = heapq.heappop, heapq.heappush
    while True:
        while cleanup and _dead(cleanup[0]):
            pop(cleanup)
        if not cleanup:
            return Status.INFEASIBLE, None, None
        while _dead(open_[0]):
            pop(open_)
        best_lb = cleanup[0][0]
        search.last_bound = best_lb
        within = math.floor(w * best_lb + 1e-9)
        nt = w * open_[0][0]
        if nt > threshold:
            threshold = nt
            while aside and aside[0][0] <= threshold:
                entry = pop(aside)
                if not _dead(entry):
                    nd = entry[-1]
                    push(focal, (len(nd.conflicts), nd.fhat, nd.id, nd))
        while focal and _dead(focal[0]):
            pop(focal)
        if focal and focal[0][3].soc <= within:
            node = focal[0][3]
        elif open_[0][3].soc <= within:
            node = open_[0][3]
        else:
            node = cleanup[0][2]
        if not node.conflicts:
            search.expanded += 1
            return Status.SOLVED, node, best_lb
        hit = _limit_hit(search, node_limit)
        if hit:
            return hit, None, best_lb
        node.closed = True
        search.expanded += 1
        kids = search.children(node)
        if search.try_bypass(node, kids, within):
            kids = [node]
        elif kids:
            bc = min(kids, key=lambda c: (c.soc, len(c.conflicts), c.id))
            sum_h += bc.soc - node.soc
            sum_d += len(bc.conflicts) - (len(node.conflicts) - 1)
            n_err += 1
        eh = max(sum_h / n_err, 0.0) if n_err else 0.0
        ed = sum_d / n_err if n_err else 0.0
        for child in kids:
            d = len(child.conflicts)
            if ed < 1.0:
                hhat = eh * d / (1.0 - ed)
            else:  # conflicts do not seem to go down: trust the cost only as a bound
                hhat = eh * d * 1e3
            child.fhat = child.soc + max(hhat, 0.0)
            push(cleanup, (child.lb, child.id, child))
            push(open_, (child.fhat, d, child.id, child))
            if child.fhat <= threshold:
                push(focal, (d, child.fhat, child.id, child))
            else:
                push(aside, (child.fhat, child.id, child))


def solve_ecbs(
    env: Environment,
    *,
    w: float = 1.2,
    time_limit: float | None = 60.0,
    node_limit: int | None = None,
    bypass: bool = True,
) -> MAPFResult:
    """Bounded-suboptimal paths by enhanced conflict-based search (ECBS).

    Parameters
    ----------
    env : Environment
        The world and the agents (e.g. :class:`~filmplan.mapf.env.GridEnvironment`,
        with goal tracks and moving obstacles).
    w : float
        Suboptimality factor, ``>= 1``: the sum of costs is at most ``w`` times the
        reported lower bound (``w = 1`` is optimal).
    time_limit : float or None
        Wall-clock budget [s]; None for none.
    node_limit : int or None
        Budget of high-level expansions; None for none. Deterministic.
    bypass : bool
        When the better child of an expansion costs at most ``w`` times the bound and
        has fewer conflicts, take its paths into the expanded node instead of splitting
        it (Li et al. 2021's bypassing; the bound is kept, fewer nodes are needed).

    Returns
    -------
    MAPFResult
        ``status`` ``"solved"`` with ``soc <= w * lower_bound``, else ``"time_limit"``,
        ``"node_limit"`` or ``"infeasible"`` without paths; ``lower_bound`` is the least
        ``LB`` left open (None when infeasible or stopped at the root).

    Raises
    ------
    ValueError
        If ``w`` is below 1 or a limit is negative.

    Examples
    --------
    >>> from filmplan.grid import Grid
    >>> from filmplan.mapf.env import GridEnvironment
    >>> env = GridEnvironment(Grid.from_rows(["@.@", "..."]), starts=[3, 5], goals=[[5], [3]])
    >>> r = solve_ecbs(env, w=1.0)
    >>> r.status, r.soc, r.lower_bound
    ('solved', 7, 7)
    """
    return _run("ecbs", env, w, time_limit, node_limit, _ecbs, bypass)


def solve_eecbs(
    env: Environment,
    *,
    w: float = 1.2,
    time_limit: float | None = 60.0,
    node_limit: int | None = None,
    bypass: bool = True,
) -> MAPFResult:
    """Bounded-suboptimal paths by explicit estimation conflict-based search (EECBS).

    Parameters and result as for :func:`solve_ecbs` (solver name ``"eecbs"``).

    Examples
    --------
    >>> from filmplan.grid import Grid
    >>> from filmplan.mapf.env import GridEnvironment
    >>> env = GridEnvironment(Grid.from_rows(["@.@", "..."]), starts=[3, 5], goals=[[5], [3]])
    >>> r = solve_eecbs(env, w=1.2)
    >>> r.status, r.soc <= 1.2 * r.lower_bound
    ('solved', True)
    """
    return _run("eecbs", env, w, time_limit, node_limit, _eecbs, bypass)
