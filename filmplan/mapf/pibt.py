"""Priority inheritance with backtracking (PIBT): one collision-free step for all agents.

Each step, agents in priority order pick the free neighbour (or their own vertex)
closest to their goal. An agent that wants a vertex occupied by an undecided agent
*lends* it its priority: the occupant must move away first (recursively), and if it
cannot, the first agent tries its next candidate. Swaps are impossible by
construction: an agent never moves into the vertex of an agent that already moves
into its own, and it sets its own next vertex *before* pushing the occupant, so the
occupant cannot pick the vertex it comes from either.

:class:`PIBTStepper` is the configuration generator that :mod:`filmplan.mapf.lacam`
calls with some agents' next vertices fixed by its constraint tree;
:func:`solve_pibt` repeats unconstrained steps until every agent is on its goal.
Priorities (Okumura et al. 2022): an agent's priority grows by one each step it is
away from its goal and drops to its fractional part (the initial tie-breaker, its
distance to its goal over the number of vertices) when it is on it.

Only static goals and worlds without moving obstacles are supported (see
:func:`check_static`): PIBT and LaCAM search over configurations, not over time.

References
----------
Okumura, Machida, Défago, Tamura, "Priority inheritance with backtracking for
iterative multi-agent path finding", Artificial Intelligence 310 (2022) 103752.
"""

from __future__ import annotations

import logging
import sys
import time
from collections import deque
from collections.abc import Sequence

import numpy as np

from filmplan.errors import SceneError
from filmplan.grid import UNREACHABLE
from filmplan.mapf.env import Environment, MAPFResult, SearchStats
from filmplan.mapf.validate import join_times

__all__ = ["PIBTStepper", "solve_pibt", "check_static", "distance_tables", "paths_from_configs"]

logger = logging.getLogger(__name__)

#: Random tie-breakers drawn from the generator at a time (refilled when used up).
_RANDOM_BLOCK = 1 << 14


def check_static(env: Environment, solver: str) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Starts and (static) goals of ``env``, or a SceneError if it has moving parts.

    Parameters
    ----------
    env : Environment
        The world; goal tracks must have length 1 and there must be no moving
        obstacles.
    solver : str
        Name used in the error message.

    Returns
    -------
    starts, goals : tuple of int
        Start and goal vertex of each agent.

    Raises
    ------
    SceneError
        If an agent's goal track has more than one vertex, or the environment has
        moving obstacles (``blocked_vertices`` / ``blocked_edges``).
    """
    n = env.n_agents
    tracks = getattr(env, "goals", None)
    if tracks is not None:
        for a, track in enumerate(tracks):
            if len(track) != 1:
                raise SceneError(
                    f"{solver} supports static goals and no moving obstacles: "
                    f"agent {a} has a goal track of {len(track)} vertices"
                )
        goals = tuple(int(t[0]) for t in tracks)
    else:
        goals = tuple(int(env.goal(a, 0)) for a in range(n))
    # The Environment protocol exposes no moving obstacles; GridEnvironment keeps them
    # in ``_bv`` / ``_be`` (one set per step). They are only looked at here, to refuse
    # worlds where some step has one; all-empty sequences are a static world.
    if any(getattr(env, "_bv", ())) or any(getattr(env, "_be", ())):
        raise SceneError(
            f"{solver} supports static goals and no moving obstacles: "
            "the environment has blocked_vertices or blocked_edges"
        )
    starts = tuple(int(env.start(a)) for a in range(n))
    return starts, goals


def distance_tables(env: Environment, goals: Sequence[int]) -> list[list[int]]:
    """Exact distance [steps] from every vertex to each agent's goal, by BFS over
    ``env.neighbours``; :data:`~filmplan.grid.UNREACHABLE` where there is no path.

    Agents that share a goal vertex share one table (the list object).
    """
    nv = env.n_vertices
    nbrs = [tuple(env.neighbours(v)) for v in range(nv)]
    cache: dict[int, list[int]] = {}
    out = []
    for g in goals:
        table = cache.get(g)
        if table is None:
            table = [UNREACHABLE] * nv
            table[g] = 0
            queue = deque([g])
            while queue:
                u = queue.popleft()
                du = table[u] + 1
                for w in nbrs[u]:
                    if table[w] == UNREACHABLE:
                        table[w] = du
                        queue.append(w)
            cache[g] = table
        out.append(table)
    return out


def paths_from_configs(
    configs: Sequence[Sequence[int]], goals: Sequence[int]
) -> tuple[tuple[tuple[int, ...], ...], tuple[int | None, ...]]:
    """Per-agent paths from a sequence of configurations, cut after each join time.

    Returns
    -------
    paths : tuple of tuple of int
        Agent ``a``'s vertices ``configs[0][a] .. configs[c_a][a]`` with ``c_a`` its
        join time, or the whole column if it does not end on its goal.
    costs : tuple of (int or None)
        Join times [steps] (:func:`~filmplan.mapf.validate.join_times`), None for
        agents not on their goal at the end.
    """
    n = len(goals)
    full = [tuple(c[a] for c in configs) for a in range(n)]
    costs = join_times([[g] for g in goals], full)
    paths = tuple(p if c is None else p[: c + 1] for p, c in zip(full, costs, strict=True))
    return paths, tuple(costs)


class PIBTStepper:
    """One PIBT step, optionally with some agents' next vertices fixed in advance.

    Parameters
    ----------
    env : Environment
        The world (its ``neighbours``); vertices are ``0 .. n_vertices - 1``.
    goals : sequence of int
        Static goal vertex of each agent.
    dist : list of list of int
        ``dist[a][v]``: distance [steps] from ``v`` to agent ``a``'s goal.
    seed : int
        Seed of the random tie-breaker between equally close candidates.
    """

    __slots__ = ("_cands", "_dist", "_n", "_occ_now", "_occ_nxt", "_rng", "_rand", "_ri")

    def __init__(
        self, env: Environment, goals: Sequence[int], dist: list[list[int]], *, seed: int = 0
    ) -> None:
        nv = env.n_vertices
        # Candidate moves of each vertex, waiting first (an environment may list the
        # wait among its neighbours too; keep it once).
        self._cands = [(v, *(w for w in env.neighbours(v) if w != v)) for v in range(nv)]
        self._dist = dist
        self._n = len(goals)
        self._occ_now = [-1] * nv
        self._occ_nxt = [-1] * nv
        self._rng = np.random.default_rng(seed)
        self._rand: list[float] = []
        self._ri = 0

    @property
    def candidates(self) -> list[tuple[int, ...]]:
        """Moves of each vertex, the wait (the vertex itself) first."""
        return self._cands

    def random(self) -> float:
        """Next tie-breaker in ``[0, 1)`` from the seeded stream."""
        if self._ri >= len(self._rand):
            self._rand = self._rng.random(_RANDOM_BLOCK).tolist()
            self._ri = 0
        r = self._rand[self._ri]
        self._ri += 1
        return r

    def shuffled(self, items: Sequence[int]) -> list[int]:
        """``items`` in a random order from the seeded stream."""
        keyed = sorted((self.random(), x) for x in items)
        return [x for _, x in keyed]

    def step(
        self,
        q_from: Sequence[int],
        order: Sequence[int],
        fixed: Sequence[tuple[int, int]] = (),
        *,
        strict: bool = True,
    ) -> list[int] | None:
        """Next configuration from ``q_from``, or None if none respects ``fixed``.

        Parameters
        ----------
        q_from : sequence of int
            Current vertex of each agent (pairwise distinct).
        order : sequence of int
            Agents, highest priority first.
        fixed : sequence of (agent, vertex)
            Next vertices decided in advance (LaCAM's constraints); each must be the
            agent's vertex or one of its neighbours.
        strict : bool
            True (LaCAM): give up when an agent of ``order`` cannot be placed, which
            can only happen when a fixed agent takes its vertex. False (plain PIBT,
            nothing fixed): such an agent stays; with nothing fixed that is always safe.

        Returns
        -------
        list of int or None
            Next vertex of each agent: no two agents on one vertex, no two swapping.
        """
        occ_now, occ_nxt, cands, dist = self._occ_now, self._occ_nxt, self._cands, self._dist
        n = self._n
        q_to = [-1] * n
        for i, v in enumerate(q_from):
            occ_now[v] = i
        ok = True
        for i, v in fixed:
            if occ_nxt[v] != -1:
                ok = False
                break
            j = occ_now[v]
            if j != -1 and j != i and q_to[j] == q_from[i]:
                ok = False
                break
            q_to[i] = v
            occ_nxt[v] = i

        rand = self.random

        def push(i: int) -> bool:
            # Candidates by distance to goal, ties broken at random (Okumura et al. 2022).
            vi = q_from[i]
            di = dist[i]
            keyed = sorted((di[u] + rand(), u) for u in cands[vi])
            for _, u in keyed:
                if occ_nxt[u] != -1:
                    continue
                j = occ_now[u]
                if j != -1 and j != i and q_to[j] == vi:
                    continue  # j moves into our vertex: taking its vertex is a swap
                occ_nxt[u] = i
                q_to[i] = u
                if j == -1 or j == i:
                    return True
                if q_to[j] == -1 and not push(j):
                    continue  # j could not leave u and took it back
                return True
            # Nothing worked: stay. Safe unless a fixed agent takes this vertex, which
            # the caller (strict) or the parent (u reserved before the push) handles.
            occ_nxt[vi] = i
            q_to[i] = vi
            return False

        if ok:
            for i in order:
                if q_to[i] == -1:
                    vi = q_from[i]
                    taken = occ_nxt[vi]
                    if not push(i) and strict and taken != -1:
                        ok = False
                        break
        # Reset the occupancy arrays for the next call.
        for v in q_from:
            occ_now[v] = -1
        for v in q_to:
            if v != -1:
                occ_nxt[v] = -1
        if not ok:
            return None
        if strict and fixed:
            # A failed stay may have overwritten a fixed agent's reservation; catch it.
            if len(set(q_to)) != n:
                return None
        return q_to


class _RecursionLimit:
    """Raise the interpreter's recursion limit for PIBT's pushes (one frame per agent)."""

    def __init__(self, depth: int) -> None:
        self._depth = depth
        self._old = sys.getrecursionlimit()

    def __enter__(self) -> None:
        if self._depth > self._old:
            sys.setrecursionlimit(self._depth)

    def __exit__(self, *exc: object) -> None:
        sys.setrecursionlimit(self._old)


def update_priorities(
    priorities: list[float], config: Sequence[int], dist: list[list[int]]
) -> list[int]:
    """Age the priorities in place for ``config`` and return the agents by priority.

    Away from its goal an agent's priority grows by one; on it, it drops to its
    fractional part. Ties keep agent index order (a stable sort).
    """
    for i, v in enumerate(config):
        p = priorities[i]
        priorities[i] = p + 1.0 if dist[i][v] != 0 else p - int(p)
    return sorted(range(len(config)), key=priorities.__getitem__, reverse=True)


def initial_priorities(
    starts: Sequence[int], dist: list[list[int]], n_vertices: int
) -> list[float]:
    """Tie-breaking priorities in ``[0, 1)``: farther from the goal first."""
    return [dist[i][v] / (n_vertices + 1) for i, v in enumerate(starts)]


def solve_pibt(
    env: Environment,
    *,
    time_limit: float | None = None,
    max_steps: int | None = None,
    seed: int = 0,
) -> MAPFResult:
    """Collision-free paths by repeated PIBT steps (fast, incomplete).

    Parameters
    ----------
    env : Environment
        The world and the agents; goals static, no moving obstacles.
    time_limit : float or None
        Wall-clock budget [s]; None for none.
    max_steps : int or None
        Most steps [steps] to simulate; default ``max(1000, 4 * n_vertices)``.
    seed : int
        Seed of the random tie-breaker; same seed, same paths.

    Returns
    -------
    MAPFResult
        ``status`` ``"solved"`` when every agent is on its goal at the last step;
        ``"failed"`` when ``max_steps`` ran out first and ``"time_limit"`` when the
        clock did: then the paths are still collision-free (every agent followed to
        the last step) and the agents off their goal are ``failed_agents``;
        ``"infeasible"`` (no paths) when some goal cannot be reached even alone.
        ``stats.nodes_expanded`` counts steps; ``lower_bound`` is the sum of
        single-agent distances.

    Raises
    ------
    SceneError
        If the environment has goal tracks or moving obstacles.
    ValueError
        If a limit is negative.

    Examples
    --------
    >>> from filmplan.grid import Grid
    >>> from filmplan.mapf.env import GridEnvironment
    >>> env = GridEnvironment(Grid.from_rows(["....", "...."]), starts=[0, 3], goals=[[3], [0]])
    >>> r = solve_pibt(env)
    >>> r.status, r.soc >= 7  # 7 is optimal; PIBT is not
    ('solved', True)

    References
    ----------
    Okumura et al., Artificial Intelligence 310 (2022) 103752.
    """
    if time_limit is not None and not time_limit >= 0:
        raise ValueError(f"time_limit must be >= 0 s or None, got {time_limit}")
    if max_steps is not None and max_steps < 0:
        raise ValueError(f"max_steps must be >= 0 or None, got {max_steps}")
    t0 = time.perf_counter()
    starts, goals = check_static(env, "pibt")
    n = len(starts)
    dist = distance_tables(env, goals)
    unreachable = [a for a in range(n) if dist[a][starts[a]] >= UNREACHABLE]
    lower_bound = None if unreachable else sum(dist[a][starts[a]] for a in range(n))
    limit = max(1000, 4 * env.n_vertices) if max_steps is None else max_steps
    deadline = None if time_limit is None else t0 + time_limit

    def stats(steps: int) -> SearchStats:
        return SearchStats(
            nodes_expanded=steps,
            nodes_generated=steps + 1,
            low_level_calls=steps,
            low_level_expansions=0,
            runtime_s=time.perf_counter() - t0,
        )

    if unreachable:
        return MAPFResult.without_paths(
            status="infeasible",
            solver="pibt",
            stats=stats(0),
            lower_bound=None,
            message=f"agent {unreachable[0]} cannot reach its goal even alone",
        )
    stepper = PIBTStepper(env, goals, dist, seed=seed)
    priorities = initial_priorities(starts, dist, env.n_vertices)
    order = sorted(range(n), key=priorities.__getitem__, reverse=True)
    configs: list[list[int]] = [list(starts)]
    goal_list = list(goals)
    status = "failed"
    with _RecursionLimit(4 * n + 200):
        while True:
            q = configs[-1]
            if q == goal_list:
                status = "solved"
                break
            if len(configs) - 1 >= limit:
                break
            if deadline is not None and time.perf_counter() > deadline:
                status = "time_limit"
                break
            nxt = stepper.step(q, order, strict=False)
            if nxt is None:  # cannot happen with nothing fixed; stay safe regardless
                break
            configs.append(nxt)
            order = update_priorities(priorities, nxt, dist)
    steps = len(configs) - 1
    paths, costs = paths_from_configs(configs, goals)
    failed = tuple(a for a, c in enumerate(costs) if c is None)
    if failed:
        # Keep every agent to the last step so the partial plan stays collision-free.
        paths = tuple(tuple(c[a] for c in configs) for a in range(n))
    soc = None if failed else sum(c for c in costs if c is not None)
    message = (
        f"all agents on their goals after {steps} steps, sum of costs {soc}"
        if status == "solved"
        else f"{len(failed)} agents off their goals after {steps} steps ({status})"
    )
    logger.debug("pibt: %s", message)
    return MAPFResult(
        paths=paths,
        costs=costs,
        soc=soc,
        lower_bound=lower_bound,
        makespan=max(len(p) for p in paths) - 1 if paths else None,
        status=status,
        solver="pibt",
        stats=stats(steps),
        failed_agents=failed,
        message=message,
    )
