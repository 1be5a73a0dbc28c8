"""Prioritized planning: agents one after another, each avoiding those before it.

Fast and incomplete. Each agent, in priority order, gets its cheapest path that breaks
no rule against the paths already fixed (those agents hold their last vertex forever
after their path ends) and against the moving obstacles.

Safe mode (``safe=True``, used as the CBS fallback by the online filming loop) always
returns paths that are collision-free with each other and with the moving obstacles:

1. Plan every agent in priority order towards its goal.
2. Each agent that fails is *demoted*: moved to the front of the order (demoted agents
   keep the order in which they were demoted) and from then on only asked to *stay*:
   the cheapest path that ends back on its start and can stay there forever, dodging
   moving obstacles and the demoted agents before it. If even that is impossible, it
   is asked to *park*: reach any vertex it can keep forever. If that is impossible too
   (its start is run over by an obstacle it cannot escape), it stays on its start, the
   path is not collision-free, and the agent is listed in ``unsafe_agents``.
3. When an agent was demoted, plan everything again from step 1 with the new order.
   When a holding agent is trapped by the holding agents before it, it is moved to the
   very front (once per agent) and everything is planned again. At most
   ``2 * n_agents + 1`` rounds: every round demotes or promotes someone.

The demoted agents are the ``failed_agents`` of the result (status ``"failed"``).

References
----------
Erdmann, Lozano-Pérez, "On multiple moving objects", Algorithmica 2 (1987);
Silver, "Cooperative pathfinding", AIIDE 2005.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

from filmplan.errors import SceneError
from filmplan.grid import UNREACHABLE
from filmplan.mapf.astar import AgentPlan, PlanStatus
from filmplan.mapf.env import Environment, MAPFResult, SearchStats, Status

__all__ = ["solve_prioritized"]

logger = logging.getLogger(__name__)


def _check_order(order: Sequence[int] | None, n: int) -> list[int]:
    if order is None:
        return list(range(n))
    out = [int(a) for a in order]
    if sorted(out) != list(range(n)):
        raise SceneError(
            f"order must be a permutation of the agents 0 .. {n - 1}, got {list(order)}"
        )
    return out


def solve_prioritized(
    env: Environment,
    *,
    order: Sequence[int] | None = None,
    safe: bool = False,
    time_limit: float | None = None,
) -> MAPFResult:
    """Paths by prioritized planning, optionally with a safe answer for every agent.

    Parameters
    ----------
    env : Environment
        The world and the agents.
    order : sequence of int, optional
        Priority order, highest first; default the agent index order.
    safe : bool
        False: stop at the first agent that cannot be routed (status ``"failed"``, no
        paths). True: the demote-and-hold procedure of the module docstring, which
        always returns one path per agent.
    time_limit : float or None
        Wall-clock budget [s] for the searches towards goals; None for none. Without
        ``safe`` running out gives status ``"time_limit"`` and no paths; with ``safe``
        every agent not yet routed is demoted (holding searches are not timed; they
        are bounded by the finite space-time graph).

    Returns
    -------
    MAPFResult
        ``status`` ``"solved"`` (every agent joins its goal), ``"failed"`` or
        ``"time_limit"``; ``failed_agents`` lists the demoted agents, whose ``costs``
        are None; ``lower_bound`` is the sum of the agents' heuristics at their starts.

    Raises
    ------
    SceneError
        If ``order`` is not a permutation of the agents.

    Examples
    --------
    >>> from filmplan.grid import Grid
    >>> from filmplan.mapf.env import GridEnvironment
    >>> env = GridEnvironment(Grid.from_rows(["..."]), starts=[0, 2], goals=[[2], [0]])
    >>> r = solve_prioritized(env, safe=True)
    >>> r.status, r.failed_agents, r.paths
    ('failed', (0, 1), ((0,), (2,)))
    """
    t0 = time.perf_counter()
    n = env.n_agents
    base_order = _check_order(order, n)
    deadline = None if time_limit is None else t0 + time_limit
    calls = low = 0
    bounds = [env.heuristic(a, env.start(a), 0) for a in range(n)]
    lower_bound = None if any(h >= UNREACHABLE for h in bounds) else sum(bounds)

    demoted: list[int] = []
    promoted: set[int] = set()
    paths: dict[int, tuple[int, ...]] = {}
    costs: dict[int, int | None] = {}
    unsafe: list[int] = []
    best: tuple[tuple[int, int], list[int], dict, dict, list[int]] | None = None
    rounds = 0
    while True:
        rounds += 1
        demoted_set = set(demoted)
        sequence = demoted + [a for a in base_order if a not in demoted_set]
        paths, costs, unsafe = {}, {}, []
        reserved: list[tuple[int, ...]] = []
        newly_failed: list[int] = []
        for a in sequence:
            if a in demoted_set:
                held, n_calls, n_expanded = _hold(env, a, reserved)
                calls += n_calls
                low += n_expanded
                if held is None:
                    unsafe.append(a)
                    held = (env.start(a),)
                paths[a], costs[a] = held, None
                reserved.append(held)
                continue
            if deadline is not None and time.perf_counter() > deadline:
                plan = AgentPlan(path=(), cost=None, expanded=0, status=PlanStatus.TIME_LIMIT)
            else:
                plan = env.plan(a, reserved=reserved, mode="goal", deadline=deadline)
                calls += 1
                low += plan.expanded
            if plan.cost is None:
                if not safe:
                    status = (
                        Status.TIME_LIMIT if plan.status == PlanStatus.TIME_LIMIT else Status.FAILED
                    )
                    why = "time limit" if status == Status.TIME_LIMIT else "no path"
                    return _result(
                        env,
                        {},
                        {},
                        status,
                        lower_bound,
                        _stats(calls, low, t0),
                        f"agent {a}: {why} after the agents before it",
                        failed=(a,),
                    )
                newly_failed.append(a)
                continue
            paths[a], costs[a] = plan.path, plan.cost
            reserved.append(plan.path)
        if newly_failed:
            demoted.extend(newly_failed)
            continue
        # Of the complete rounds, keep the one with the fewest unsafe, then demoted agents.
        score = (len(unsafe), len(demoted))
        if best is None or score < best[0]:
            best = (score, list(demoted), paths, costs, list(unsafe))
        # A holding agent trapped by the holding agents before it goes first, once.
        retry = [a for a in unsafe if a not in promoted and demoted[0] != a]
        if not retry:
            break
        promoted.update(retry)
        demoted = retry + [a for a in demoted if a not in retry]
    assert best is not None  # the loop only ends after a complete round
    _, demoted, paths, costs, unsafe = best
    status = Status.FAILED if demoted else Status.SOLVED
    if demoted:
        message = f"{len(demoted)} agents hold instead of reaching their goals: {sorted(demoted)}"
    else:
        message = "every agent routed"
    if unsafe:
        message += f"; no collision-free path at all for {sorted(unsafe)}"
    logger.debug("prioritized: %s after %d rounds", message, rounds)
    return _result(
        env,
        paths,
        costs,
        status,
        lower_bound,
        _stats(calls, low, t0),
        message,
        failed=tuple(sorted(demoted)),
        unsafe=tuple(sorted(unsafe)),
    )


def _hold(
    env: Environment, agent: int, reserved: Sequence[Sequence[int]]
) -> tuple[tuple[int, ...] | None, int, int]:
    """Collision-free holding path (back to the start, else parked anywhere) or None if
    neither exists, with the searches run and the states they expanded."""
    calls = expanded = 0
    for mode in ("stay", "park"):
        plan = env.plan(agent, reserved=reserved, mode=mode)
        calls += 1
        expanded += plan.expanded
        if plan.cost is not None:
            return plan.path, calls, expanded
    return None, calls, expanded


def _stats(calls: int, low: int, t0: float) -> SearchStats:
    """Prioritized planning's counts: every single-agent search is a node."""
    return SearchStats(
        nodes_expanded=calls,
        nodes_generated=calls,
        low_level_calls=calls,
        low_level_expansions=low,
        runtime_s=time.perf_counter() - t0,
    )


def _result(
    env: Environment,
    paths: dict[int, tuple[int, ...]],
    costs: dict[int, int | None],
    status: Status,
    lower_bound: int | None,
    stats: SearchStats,
    message: str,
    *,
    failed: tuple[int, ...] = (),
    unsafe: tuple[int, ...] = (),
) -> MAPFResult:
    n = env.n_agents
    if not paths:
        return MAPFResult.without_paths(
            status=status,
            solver="prioritized",
            stats=stats,
            lower_bound=lower_bound,
            message=message,
            failed_agents=failed,
            unsafe_agents=unsafe,
        )
    ordered = tuple(paths[a] for a in range(n))
    cost_list = tuple(costs[a] for a in range(n))
    soc = None if any(c is None for c in cost_list) else sum(c for c in cost_list if c is not None)
    return MAPFResult(
        paths=ordered,
        costs=cost_list,
        soc=soc,
        lower_bound=lower_bound,
        makespan=max(len(p) for p in ordered) - 1,
        status=status,
        solver="prioritized",
        stats=stats,
        failed_agents=failed,
        unsafe_agents=unsafe,
        message=message,
    )
