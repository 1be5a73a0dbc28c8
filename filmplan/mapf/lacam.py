"""LaCAM: lazy constraints addition search over configurations (complete, fast).

The high level is a depth-first search over *configurations* (one vertex per agent).
A configuration's successors are not enumerated up front (5^N of them); each
high-level node keeps a breadth-first *constraint tree* whose node at depth ``d`` fixes
the next vertices of the first ``d`` agents of the node's priority order. Expanding the
node takes the next constraint off its tree, adds its children (the next agent's five
moves) and asks PIBT for a configuration that respects it
(:class:`~filmplan.mapf.pibt.PIBTStepper`). A configuration already in the explored
table is skipped; a node whose constraint tree is used up is popped. Since a full-depth
constraint fixes every agent, every successor of every reached configuration is tried
in the end, so the search is complete: it finds a solution whenever one exists and
reports ``"infeasible"`` when the reachable configurations are exhausted. The solution
is found by backtracking from the goal configuration; it is valid but not optimal
(this is LaCAM, not the anytime LaCAM*). By default (``refine=True``) the backtracked
path is then compared with the cheapest path, by LaCAM*'s edge cost, through every
configuration step the search has seen (one Dijkstra run at the end, no more search),
and the cheaper by sum of join times is returned.

Only static goals and no moving obstacles (the search has no time dimension): goal
tracks or ``blocked_vertices`` / ``blocked_edges`` raise :class:`~filmplan.errors.SceneError`.

References
----------
Okumura, "LaCAM: Search-based algorithm for quick multi-agent pathfinding",
AAAI 2023.
Okumura, Machida, Défago, Tamura, "Priority inheritance with backtracking for
iterative multi-agent path finding", Artificial Intelligence 310 (2022) 103752.
"""

from __future__ import annotations

import heapq
import logging
import time
from collections import deque

from filmplan.grid import UNREACHABLE
from filmplan.mapf.env import Environment, MAPFResult, SearchStats
from filmplan.mapf.pibt import (
    PIBTStepper,
    _RecursionLimit,
    check_static,
    distance_tables,
    initial_priorities,
    paths_from_configs,
    update_priorities,
)

__all__ = ["solve_lacam"]

logger = logging.getLogger(__name__)

#: Loop iterations between clock reads.
_CLOCK_EVERY = 64


class _High:
    """A reached configuration: its parent, agent order, priorities and constraint tree.

    A constraint-tree node is a tuple ``(depth, agent, vertex, parent)``; the root is
    ``(0, -1, -1, None)``.
    """

    __slots__ = ("config", "parent", "order", "priorities", "tree", "links", "at_goal")

    def __init__(
        self,
        config: tuple[int, ...],
        parent: _High | None,
        order: list[int],
        priorities: list[float],
        at_goal: int,
    ) -> None:
        self.config = config
        self.parent = parent
        self.order = order
        self.priorities = priorities
        self.tree: deque[tuple] = deque([(0, -1, -1, None)])
        #: Configurations found one step away, by ``id`` in the order found (moves are
        #: reversible, so links go both ways).
        self.links: dict[int, _High] = {}
        #: Bit ``a`` set when agent ``a`` is on its goal (for the refinement's costs).
        self.at_goal = at_goal


def _backtrack(node: _High, parents: dict[int, _High] | None) -> list[tuple[int, ...]]:
    """Configurations from the root to ``node``, by search parents or ``parents``."""
    configs = []
    cur: _High | None = node
    while cur is not None:
        configs.append(cur.config)
        cur = cur.parent if parents is None else parents.get(id(cur))
    configs.reverse()
    return configs


def _shortest_tree(
    root: _High, target: _High, n: int, deadline: float | None
) -> dict[int, _High] | None:
    """Dijkstra parents from ``root`` over the ``links`` graph, stopped at ``target``;
    None if ``deadline`` [s, ``time.perf_counter``] passes first.

    Edge cost ``u -> v``: agents not on their goal in both ``u`` and ``v`` (LaCAM*'s
    sum-of-costs edge weight).
    """
    best = {id(root): 0}
    parents: dict[int, _High] = {}
    heap: list[tuple[int, int, _High]] = [(0, 0, root)]
    tick = 0
    while heap:
        d, _, u = heapq.heappop(heap)
        if u is target:
            return parents
        if d > best[id(u)]:
            continue
        if deadline is not None and tick % _CLOCK_EVERY == 0 and time.perf_counter() > deadline:
            return None
        mu = u.at_goal
        for v in u.links.values():
            nd = d + n - (mu & v.at_goal).bit_count()
            if nd < best.get(id(v), nd + 1):
                best[id(v)] = nd
                parents[id(v)] = u
                tick += 1
                heapq.heappush(heap, (nd, tick, v))
    return None


def solve_lacam(
    env: Environment,
    *,
    time_limit: float | None = 60.0,
    node_limit: int | None = None,
    seed: int = 0,
    refine: bool = True,
) -> MAPFResult:
    """Collision-free paths by LaCAM with PIBT as configuration generator.

    Parameters
    ----------
    env : Environment
        The world and the agents; goals static (tracks of one vertex), no moving
        obstacles.
    time_limit : float or None
        Wall-clock budget [s]; None for none.
    node_limit : int or None
        Budget of high-level expansions (``stats.nodes_expanded``, see Returns); None
        for none. Deterministic: same input, seed and limit, same answer.
    seed : int
        Seed of the random tie-breaking (PIBT candidates, constraint-tree children).
    refine : bool
        Once the goal configuration is reached, also search the graph of
        configurations met so far (every step PIBT found between two of them, both
        directions) for the path with least LaCAM* edge cost (agents not resting on
        their goal), and return it when its sum of join times is smaller than the
        depth-first path's (skipped if the time limit passes meanwhile). The
        depth-first search itself is unchanged.

    Returns
    -------
    MAPFResult
        ``status`` ``"solved"`` (valid paths, each cut at its join time; not optimal),
        ``"time_limit"``, ``"node_limit"`` or ``"infeasible"`` (every reachable
        configuration explored, or a goal unreachable even alone), the last three with
        no paths. ``soc`` is the sum of join times, ``lower_bound`` the sum of
        single-agent distances (None if a goal is unreachable). Stats:
        ``nodes_expanded`` counts expansions (one constraint taken off a node's tree
        and one configuration asked of PIBT), ``nodes_generated`` the distinct
        configurations reached, ``low_level_calls`` the PIBT calls and
        ``low_level_expansions`` the constraint-tree nodes created.

    Raises
    ------
    SceneError
        If the environment has goal tracks or moving obstacles.
    ValueError
        If a limit is negative.

    Examples
    --------
    Two agents swap ends of a corridor with a side pocket at its middle:

    >>> from filmplan.grid import Grid
    >>> from filmplan.mapf.env import GridEnvironment
    >>> g = Grid.from_rows(["@.@", "..."])
    >>> env = GridEnvironment(g, starts=[3, 5], goals=[[5], [3]])
    >>> r = solve_lacam(env)
    >>> r.status, r.soc >= 7
    ('solved', True)
    """
    if time_limit is not None and not time_limit >= 0:
        raise ValueError(f"time_limit must be >= 0 s or None, got {time_limit}")
    if node_limit is not None and node_limit < 0:
        raise ValueError(f"node_limit must be >= 0 or None, got {node_limit}")
    t0 = time.perf_counter()
    deadline = None if time_limit is None else t0 + time_limit
    starts, goals = check_static(env, "lacam")
    n = len(starts)
    dist = distance_tables(env, goals)
    counts = {"expanded": 0, "generated": 0, "calls": 0, "low": 0}

    def finish(
        status: str, node: _High | None, lower_bound: int | None, message: str
    ) -> MAPFResult:
        stats = SearchStats(
            nodes_expanded=counts["expanded"],
            nodes_generated=counts["generated"],
            low_level_calls=counts["calls"],
            low_level_expansions=counts["low"],
            runtime_s=time.perf_counter() - t0,
        )
        logger.debug("lacam: %s", message)
        if node is None:
            return MAPFResult.without_paths(
                status=status, solver="lacam", stats=stats, lower_bound=lower_bound, message=message
            )
        paths, costs = paths_from_configs(_backtrack(node, None), goals)
        if refine and node is not root:
            parents = _shortest_tree(root, node, n, deadline)
            if parents is not None:
                rpaths, rcosts = paths_from_configs(_backtrack(node, parents), goals)
                if sum(rcosts) < sum(costs):  # type: ignore[arg-type]
                    paths, costs = rpaths, rcosts
        soc = sum(c for c in costs if c is not None)
        return MAPFResult(
            paths=paths,
            costs=costs,
            soc=soc,
            lower_bound=lower_bound,
            makespan=max(len(p) for p in paths) - 1,
            status=status,
            solver="lacam",
            stats=stats,
            message=f"{message}, sum of costs {soc}",
        )

    unreachable = [a for a in range(n) if dist[a][starts[a]] >= UNREACHABLE]
    if unreachable:
        return finish(
            "infeasible", None, None, f"agent {unreachable[0]} cannot reach its goal even alone"
        )
    lower_bound = sum(dist[a][starts[a]] for a in range(n))

    stepper = PIBTStepper(env, goals, dist, seed=seed)
    cands = stepper.candidates
    shuffled = stepper.shuffled
    goal_config = tuple(goals)

    def mask(config: tuple[int, ...]) -> int:
        if not refine:
            return 0
        return sum(1 << a for a in range(n) if config[a] == goal_config[a])

    priorities = initial_priorities(starts, dist, env.n_vertices)
    order = sorted(range(n), key=priorities.__getitem__, reverse=True)
    root = _High(tuple(starts), None, order, priorities, mask(starts))
    counts["generated"] = 1
    if root.config == goal_config:
        return finish("solved", root, lower_bound, "every agent starts on its goal")
    explored: dict[tuple[int, ...], _High] = {root.config: root}
    stack = [root]
    fixed: list[tuple[int, int]] = []

    with _RecursionLimit(4 * n + 200):
        while stack:
            node = stack[-1]
            if not node.tree:
                stack.pop()
                continue
            if node_limit is not None and counts["expanded"] >= node_limit:
                return finish("node_limit", None, lower_bound, f"node limit {node_limit} reached")
            if (
                deadline is not None
                and counts["expanded"] % _CLOCK_EVERY == 0
                and time.perf_counter() > deadline
            ):
                return finish("time_limit", None, lower_bound, f"time limit {time_limit} s reached")
            counts["expanded"] += 1
            low = node.tree.popleft()
            depth = low[0]
            if depth < n:
                # Lazily add the next agent's moves to the constraint tree.
                i = node.order[depth]
                d1 = depth + 1
                for u in shuffled(cands[node.config[i]]):
                    node.tree.append((d1, i, u, low))
                counts["low"] += len(cands[node.config[i]])
            fixed.clear()
            c = low
            while c[0] > 0:
                fixed.append((c[1], c[2]))
                c = c[3]
            fixed.reverse()
            counts["calls"] += 1
            q = stepper.step(node.config, node.order, fixed, strict=True)
            if q is None:
                continue
            key = tuple(q)
            old = explored.get(key)
            if old is not None:
                if refine and old is not node:
                    node.links[id(old)] = old
                    old.links[id(node)] = node
                continue
            prio = node.priorities.copy()
            new = _High(key, node, update_priorities(prio, key, dist), prio, mask(key))
            counts["generated"] += 1
            if refine:
                node.links[id(new)] = new
                new.links[id(node)] = node
            if key == goal_config:
                return finish(
                    "solved", new, lower_bound, f"solved with {counts['generated']} configurations"
                )
            explored[key] = new
            stack.append(new)
    return finish(
        "infeasible",
        None,
        None,
        f"all {counts['generated']} reachable configurations explored without reaching the goals",
    )
