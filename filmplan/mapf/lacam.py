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

Moving obstacles and goal tracks make the search *time-augmented*: a node is a
configuration at a step ``k``, capped at the world's horizon ``K`` (the step from which
obstacles no longer change and every goal track has ended; ``K = 0`` in a static
world), and the explored table is keyed by ``(configuration, min(k, K))`` — two nodes
with the same key have the same futures. PIBT and the constraint tree only propose
moves legal from ``k`` to ``k + 1``. The goal is every agent on the last vertex of its
track at a step ``>= K``. Completeness carries over to this graph: ``"infeasible"``
means every reachable ``(configuration, k <= K)`` was explored (moves into states from
which an agent *alone* can no longer reach its goal are never proposed; no plan uses
them, see :class:`~filmplan.mapf.pibt.PIBTStepper`). Before ``K`` moves are
not reversible, so the refinement's graph links nodes one way only (both ways from
``K`` on).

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
    distance_tables,
    initial_priorities,
    paths_from_configs,
    read_world,
    track_lower_bound,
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

    __slots__ = ("config", "k", "parent", "order", "priorities", "tree", "links", "at_goal")

    def __init__(
        self,
        config: tuple[int, ...],
        k: int,
        parent: _High | None,
        order: list[int],
        priorities: list[float],
        at_goal: int,
    ) -> None:
        self.config = config
        #: Step [steps], capped at the world's horizon.
        self.k = k
        self.parent = parent
        self.order = order
        self.priorities = priorities
        self.tree: deque[tuple] = deque([(0, -1, -1, None)])
        #: Nodes found one step later, by ``id`` in the order found (from the horizon
        #: on moves are reversible and links go both ways).
        self.links: dict[int, _High] = {}
        #: Bit ``a`` set when agent ``a`` is on its track (for the refinement's costs).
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
        The world and the agents, with goal tracks and moving obstacles if any.
    time_limit : float or None
        Wall-clock budget [s]; None for none.
    node_limit : int or None
        Budget of high-level expansions (``stats.nodes_expanded``, see Returns); None
        for none. Deterministic: same input, seed and limit, same answer.
    seed : int
        Seed of the random tie-breaking (PIBT candidates, constraint-tree children).
    refine : bool
        Once the goal configuration is reached, also search the graph of
        configurations met so far (every step PIBT found between two of them) for the
        path with least LaCAM* edge cost (agents not on their goal track), and return
        it when its sum of join times is smaller than the depth-first path's (skipped
        if the time limit passes meanwhile). The depth-first search itself is
        unchanged.

    Returns
    -------
    MAPFResult
        ``status`` ``"solved"`` (valid paths ending on the last track vertex, each cut
        after its last move, so at its join time for a static goal; not optimal),
        ``"time_limit"``, ``"node_limit"`` or ``"infeasible"`` (every reachable
        configuration explored at every step up to the horizon, a goal unreachable even
        alone, a start covered at step 0 or a final goal blocked forever), the last
        three with no paths. ``soc`` is the sum of join times, ``lower_bound`` the sum of
        single-agent bounds (distances; ``env.heuristic`` for a track; None if a goal is
        unreachable). Stats:
        ``nodes_expanded`` counts expansions (one constraint taken off a node's tree
        and one configuration asked of PIBT), ``nodes_generated`` the distinct
        ``(configuration, capped step)`` nodes reached, ``low_level_calls`` the PIBT calls and
        ``low_level_expansions`` the constraint-tree nodes created.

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
    world = read_world(env)
    starts, goals, horizon = world.starts, world.finals, world.horizon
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
        paths, costs = paths_from_configs(_backtrack(node, None), world.tracks)
        if refine and node is not root:
            parents = _shortest_tree(root, node, n, deadline)
            if parents is not None:
                rpaths, rcosts = paths_from_configs(_backtrack(node, parents), world.tracks)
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
    lower_bound = track_lower_bound(env, world, dist)
    trapped = world.trapped()
    if trapped:
        return finish("infeasible", None, None, trapped)

    stepper = PIBTStepper(env, goals, dist, seed=seed)
    doomed = [a for a in range(n) if starts[a] in stepper.dead(a, 0)]
    if doomed:
        return finish(
            "infeasible", None, None, f"agent {doomed[0]} cannot reach its goal even alone"
        )
    # Steer by the stepper's distances (they see obstacles that stay for good).
    dist = stepper.dist
    moves_of = stepper.moves
    shuffled = stepper.shuffled
    goal_config = tuple(goals)
    # Track vertex of every agent at each capped step, for the refinement's costs.
    on_track = [tuple(world.goal(a, k) for a in range(n)) for k in range(horizon + 1)]

    def mask(config: tuple[int, ...], k: int) -> int:
        if not refine:
            return 0
        target = on_track[k]
        return sum(1 << a for a in range(n) if config[a] == target[a])

    priorities = initial_priorities(starts, dist, env.n_vertices)
    order = sorted(range(n), key=priorities.__getitem__, reverse=True)
    root = _High(tuple(starts), 0, None, order, priorities, mask(starts, 0))
    counts["generated"] = 1
    if root.config == goal_config and horizon == 0:
        return finish("solved", root, lower_bound, "every agent starts on its goal")
    # A static world (K = 0) keys by configuration alone, as plain LaCAM does.
    explored: dict[object, _High] = {root.config if horizon == 0 else (root.config, 0): root}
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
            k = node.k
            if depth < n:
                # Lazily add the next agent's legal moves to the constraint tree.
                i = node.order[depth]
                d1 = depth + 1
                moves = moves_of(i, node.config[i], k)
                for u in shuffled(moves):
                    node.tree.append((d1, i, u, low))
                counts["low"] += len(moves)
            fixed.clear()
            c = low
            while c[0] > 0:
                fixed.append((c[1], c[2]))
                c = c[3]
            fixed.reverse()
            counts["calls"] += 1
            q = stepper.step(node.config, node.order, fixed, strict=True, k=k)
            if q is None:
                continue
            config = tuple(q)
            k1 = k + 1 if k < horizon else horizon
            key = config if horizon == 0 else (config, k1)
            old = explored.get(key)
            if old is not None:
                if refine and old is not node:
                    node.links[id(old)] = old
                    if k == horizon:  # both on the horizon: the move can be undone
                        old.links[id(node)] = node
                continue
            prio = node.priorities.copy()
            new = _High(
                config, k1, node, update_priorities(prio, config, dist), prio, mask(config, k1)
            )
            counts["generated"] += 1
            if refine:
                node.links[id(new)] = new
                if k == horizon:
                    new.links[id(node)] = node
            if config == goal_config and k1 == horizon:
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
