"""Priority inheritance with backtracking (PIBT): one collision-free step for all agents.

Each step, agents in priority order pick the free neighbour (or their own vertex)
closest to their goal. An agent that wants a vertex occupied by an undecided agent
*lends* it its priority: the occupant must move away first (recursively), and if it
cannot, the first agent tries its next candidate. Swaps are impossible by
construction: an agent never moves into the vertex of an agent that already moves
into its own, and it sets its own next vertex *before* pushing the occupant, so the
occupant cannot pick the vertex it comes from either.

The *swap operation* (Okumura 2023) exchanges two agents over several steps where PIBT
alone would push one ahead of the other down a corridor forever: the agent that would
push steps back instead and pulls the other after it, until the corridor opens.

:class:`PIBTStepper` is the configuration generator that :mod:`filmplan.mapf.lacam`
calls with some agents' next vertices fixed by its constraint tree;
:func:`solve_pibt` repeats unconstrained steps until every agent is on its goal.
Priorities (Okumura et al. 2022): an agent's priority grows by one each step it is
away from its goal and drops to its fractional part (the initial tie-breaker, its
distance to its goal over the number of vertices) when it is on it.

Moving obstacles and goal tracks (see :func:`read_world`): a step from ``k`` to
``k + 1`` only proposes moves legal then (target not blocked at ``k + 1``, move or
wait not blocked from ``k``); an agent left with no legal move fails the step. Agents
are steered by the distance to the *last* vertex of their goal track, and they are done
when every agent is on it at a step from which nothing changes any more (the world's
*horizon* ``K``: obstacles static and every track ended).

References
----------
Okumura, Machida, Défago, Tamura, "Priority inheritance with backtracking for
iterative multi-agent path finding", Artificial Intelligence 310 (2022) 103752.
Okumura, "Improving LaCAM for scalable eventually optimal multi-agent pathfinding",
IJCAI 2023 (the swap operation).
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from filmplan.grid import UNREACHABLE, bfs
from filmplan.mapf.env import Environment, MAPFResult, SearchStats, Status
from filmplan.mapf.validate import join_times

__all__ = [
    "PIBTStepper",
    "World",
    "solve_pibt",
    "read_world",
    "distance_tables",
    "paths_from_configs",
]

logger = logging.getLogger(__name__)

#: Random tie-breakers drawn from the generator at a time (refilled when used up).
_RANDOM_BLOCK = 1 << 14


@dataclass(frozen=True, slots=True, kw_only=True)
class World:
    """What PIBT and LaCAM read of an environment.

    Attributes
    ----------
    starts : tuple of int
        Start vertex of each agent.
    tracks : tuple of tuple of int
        Goal track of each agent (one vertex per step; the last one held forever).
    finals : tuple of int
        Last vertex of each track.
    blocked_vertices : tuple of frozenset of int
        Vertices no agent may be on at step ``k`` (last entry held forever).
    blocked_edges : tuple of frozenset of tuple of int
        Moves ``(u, v)`` no agent may make from ``k`` to ``k + 1``, both directions
        listed, waits ``(v, v)`` included (last entry held forever).
    horizon : int
        ``K`` [steps]: from step ``K`` on the obstacles no longer change and every
        track has ended, so ``(configuration, k)`` and ``(configuration, K)`` have the
        same futures for every ``k >= K``.
    """

    starts: tuple[int, ...]
    tracks: tuple[tuple[int, ...], ...]
    finals: tuple[int, ...]
    blocked_vertices: tuple[frozenset[int], ...]
    blocked_edges: tuple[frozenset[tuple[int, int]], ...]
    horizon: int

    @property
    def moving(self) -> bool:
        """Whether some step has a blocked vertex or edge."""
        return any(self.blocked_vertices) or any(self.blocked_edges)

    def vertices_blocked_at(self, k: int) -> frozenset[int]:
        """Blocked vertices at step ``k`` [steps]."""
        bv = self.blocked_vertices
        return bv[min(k, len(bv) - 1)] if bv else frozenset()

    def edges_blocked_at(self, k: int) -> frozenset[tuple[int, int]]:
        """Blocked moves (waits included) from step ``k`` to ``k + 1`` [steps]."""
        be = self.blocked_edges
        return be[min(k, len(be) - 1)] if be else frozenset()

    def goal(self, agent: int, k: int) -> int:
        """Track vertex of ``agent`` at step ``k`` [steps]."""
        track = self.tracks[agent]
        return track[k] if k < len(track) else track[-1]

    def trapped(self) -> str | None:
        """Why no plan can exist at all, judged from single agents; None if none seen.

        A start covered at step 0, or a last track vertex that is blocked (or whose
        wait is blocked) forever, rules out every plan.
        """
        first = self.vertices_blocked_at(0)
        last_v = self.vertices_blocked_at(self.horizon)
        last_e = self.edges_blocked_at(self.horizon)
        for a, s in enumerate(self.starts):
            if s in first:
                return f"agent {a} starts on a moving obstacle"
        for a, g in enumerate(self.finals):
            if g in last_v or (g, g) in last_e:
                return f"the final goal of agent {a} is blocked forever"
        return None


def read_world(env: Environment) -> World:
    """Starts, goal tracks and moving obstacles of ``env``.

    Parameters
    ----------
    env : Environment

    Returns
    -------
    World
    """
    tracks = tuple(tuple(int(v) for v in t) for t in env.goals)
    bv, be = env.blocked_vertices, env.blocked_edges
    # A first move makes step 0 unlike any later one.
    committed = int(any(v is not None for v in env.first_moves))
    horizon = max(len(bv) - 1, len(be) - 1, *(len(t) - 1 for t in tracks), committed)
    return World(
        starts=tuple(int(v) for v in env.starts),
        tracks=tracks,
        finals=tuple(t[-1] for t in tracks),
        blocked_vertices=bv,
        blocked_edges=be,
        horizon=horizon,
    )


def distance_tables(env: Environment, goals: Sequence[int]) -> list[list[int]]:
    """Exact distance [steps] from every vertex to each of ``goals``
    (:meth:`Environment.distances`); :data:`~filmplan.grid.UNREACHABLE` where there is
    no path. Agents that share a goal vertex share one table (the list object)."""
    return [env.distances(g) for g in goals]


def paths_from_configs(
    configs: Sequence[Sequence[int]], tracks: Sequence[Sequence[int]]
) -> tuple[tuple[tuple[int, ...], ...], tuple[int | None, ...]]:
    """Per-agent paths from a sequence of configurations, trailing waits cut.

    Parameters
    ----------
    configs : sequence of sequence of int
        Vertex of every agent at steps ``0, 1, ...``.
    tracks : sequence of sequence of int
        Goal track of each agent.

    Returns
    -------
    paths : tuple of tuple of int
        Agent ``a``'s column ``configs[0][a] .. configs[m][a]`` with ``m`` the last
        step it moves (it holds that vertex afterwards): for a static goal the path
        ends at its join time. The whole column for an agent not on its goal at the
        end.
    costs : tuple of (int or None)
        Join times [steps] (:func:`~filmplan.mapf.validate.join_times`) of the whole
        columns, None for agents not on their goal at the end.
    """
    n = len(tracks)
    full = [tuple(c[a] for c in configs) for a in range(n)]
    costs = join_times(tracks, full)
    paths = []
    for p, c in zip(full, costs, strict=True):
        if c is None:
            paths.append(p)
            continue
        m = len(p) - 1
        while m > 0 and p[m - 1] == p[m]:
            m -= 1
        paths.append(p[: m + 1])
    return tuple(paths), tuple(costs)


class PIBTStepper:
    """One PIBT step, optionally with some agents' next vertices fixed in advance.

    Parameters
    ----------
    env : Environment
        The world (its ``neighbours`` and moving obstacles, see :func:`read_world`);
        vertices are ``0 .. n_vertices - 1``.
    goals : sequence of int
        Goal vertex of each agent (the last vertex of its track).
    dist : list of list of int
        ``dist[a][v]``: distance [steps] from ``v`` to agent ``a``'s goal.
    seed : int
        Seed of the random tie-breaker between equally close candidates.
    swap : bool
        The swap operation of LaCAM2 (Okumura 2023): an agent whose best move is held
        by an agent that must pass it in a corridor, where pushing would drive the
        other ahead for good, steps back instead and pulls the other after it, until
        the corridor opens and the two can pass. False is plain PIBT.

    Notes
    -----
    With moving obstacles the stepper also works out, for each goal alone, which
    ``(v, k)`` can still reach it and stay there (backwards from the last obstacle
    entry), and proposes only moves into such states: any joint plan keeps every agent
    in one, so nothing a plan needs is cut, and agents are not led into dead ends that
    the search would otherwise have to exhaust. It then steers by :attr:`dist`, the
    distance to the goal once the obstacles are static (the distance of ``dist`` plus
    ``n_vertices`` where that is infinite).
    """

    __slots__ = (
        "_cands",
        "_dist",
        "_n",
        "_occ_now",
        "_occ_nxt",
        "_rng",
        "_rand",
        "_ri",
        "_world",
        "_obs_last",
        "_layers",
        "_goals",
        "_dead",
        "_dead_next",
        "_swap",
        "_nbrs",
        "_walks",
        "_goal_of",
        "_near",
        "_sweeps",
    )

    def __init__(
        self,
        env: Environment,
        goals: Sequence[int],
        dist: list[list[int]],
        *,
        seed: int = 0,
        swap: bool = True,
    ) -> None:
        nv = env.n_vertices
        # Candidate moves of each vertex, waiting first (an environment may list the
        # wait among its neighbours too; keep it once).
        self._cands = [(v, *(w for w in env.neighbours(v) if w != v)) for v in range(nv)]
        self._swap = swap
        #: The environment's conflict relation (None where it has none).
        self._near = env.vertex_conflicts
        self._sweeps = env.edge_conflicts
        #: Neighbours the swap's corridor walks see: the static ones, or in a world
        #: with moving obstacles those legal at the step being planned (a vertex blocked
        #: for good is a wall, not a way out), one table per capped step.
        self._nbrs = [c[1:] for c in self._cands]
        self._walks: dict[int, list[tuple[int, ...]]] = {}
        # Agents by final goal: one resting on its goal in a dead end needs not move, so
        # the swap's corridor walk treats it as a wall (Okumura 2023).
        self._goal_of = {g: a for a, g in enumerate(goals)}
        self._dist = dist
        self._n = len(goals)
        self._occ_now = [-1] * nv
        self._occ_nxt = [-1] * nv
        self._rng = np.random.default_rng(seed)
        self._rand: list[float] = []
        self._ri = 0
        world = read_world(env)
        self._world = world if world.moving else None
        # Legal moves change only up to the last obstacle entry (tracks do not matter).
        self._obs_last = max(len(world.blocked_vertices) - 1, len(world.blocked_edges) - 1, 0)
        self._layers: dict[int, list[tuple[int, ...]]] = {}
        self._goals = tuple(goals)
        #: Per goal vertex, per step 0 .. last obstacle entry: vertices dead at that step.
        self._dead: dict[int, list[frozenset[int]]] = {}
        #: Per capped step k: each agent's dead set at step k + 1.
        self._dead_next: dict[int, list[frozenset[int]]] = {}
        if self._world is not None:
            self._dist = self._liveness(self._world, dist)

    def _liveness(self, world: World, dist: list[list[int]]) -> list[list[int]]:
        """Fill the dead-state tables; return the steering distances."""
        cands, nv, last = self._cands, len(self._cands), self._obs_last
        width = max(len(c) for c in cands)
        nbr = np.array([c + (c[0],) * (width - len(c)) for c in cands], dtype=np.int64)
        free = np.zeros(nv, dtype=bool)
        free[[v for v, c in enumerate(cands) if len(c) > 1 or v in self._goals]] = True
        # Per step k < last: which candidate moves are legal, which vertices are covered.
        masks = []
        for k in range(last):
            ok = ~np.isin(nbr, list(world.vertices_blocked_at(k + 1)))
            for u, w in world.edges_blocked_at(k):
                ok[u] &= nbr[u] != w
            covered = np.zeros(nv, dtype=bool)
            covered[list(world.vertices_blocked_at(k))] = True
            masks.append((ok, ~covered & free))
        final_open = free.copy()
        final_open[list(world.vertices_blocked_at(last))] = False
        steer: dict[int, list[int]] = {}
        out = []
        for a, g in enumerate(self._goals):
            if g in steer:
                out.append(steer[g])
                continue
            # Static from the last entry on: plain BFS over the moves legal then (blocked
            # moves are symmetric, so a legal move's reverse is legal too).
            layer = self.legal(last)
            perm = [UNREACHABLE] * nv
            if layer is cands:  # nothing blocked for good: the caller's distances
                perm = list(dist[a])
            elif g not in world.vertices_blocked_at(last):
                perm = bfs(layer, g)
            # Dead states beyond the covered vertices (no legal move leads into those).
            alive = np.array(perm) < UNREACHABLE
            dead: list[frozenset[int]] = [frozenset()] * (last + 1)
            dead[last] = frozenset(np.flatnonzero(final_open & ~alive).tolist())
            for k in range(last - 1, -1, -1):
                ok, open_now = masks[k]
                alive = open_now & (ok & alive[nbr]).any(axis=1)
                dead[k] = frozenset(np.flatnonzero(open_now & ~alive).tolist())
            self._dead[g] = dead
            row = [
                p if p < UNREACHABLE else min(nv + d, UNREACHABLE)
                for p, d in zip(perm, dist[a], strict=True)
            ]
            steer[g] = row
            out.append(row)
        return out

    @property
    def dist(self) -> list[list[int]]:
        """Distances [steps] the stepper steers by (``dist[a][v]``)."""
        return self._dist

    def dead(self, agent: int, k: int) -> frozenset[int]:
        """Vertices, not covered by an obstacle at step ``k`` [steps], from which
        ``agent`` alone can no longer reach its goal and stay there (empty in a static
        world)."""
        if self._world is None:
            return frozenset()
        return self._dead[self._goals[agent]][min(k, self._obs_last)]

    def moves(self, agent: int, v: int, k: int) -> tuple[int, ...]:
        """Moves ``agent`` may make from ``v`` at step ``k`` to step ``k + 1`` [steps]:
        legal, and into a state from which it can still reach its goal; the wait first
        when it is one of them (:attr:`candidates` ``[v]`` in a static world)."""
        if self._world is None:
            return self._cands[v]
        kc = min(k, self._obs_last)
        mine = self.legal(kc)[v]
        dead = self._dead[self._goals[agent]][min(kc + 1, self._obs_last)]
        if dead and not dead.isdisjoint(mine):
            mine = tuple(u for u in mine if u not in dead)
        return mine

    @property
    def candidates(self) -> list[tuple[int, ...]]:
        """Moves of each vertex, the wait (the vertex itself) first, ignoring moving
        obstacles."""
        return self._cands

    @property
    def moving(self) -> bool:
        """Whether moving obstacles restrict some step."""
        return self._world is not None

    def legal(self, k: int) -> list[tuple[int, ...]]:
        """Moves of each vertex legal from step ``k`` to ``k + 1`` [steps], the wait
        first when it is legal (:attr:`candidates` in a static world)."""
        world = self._world
        if world is None:
            return self._cands
        k = min(k, self._obs_last)
        layer = self._layers.get(k)
        if layer is None:
            cands = self._cands
            bv = world.vertices_blocked_at(k + 1)
            be = world.edges_blocked_at(k)
            # Only vertices next to a blocked vertex or at the source of a blocked move
            # lose moves; every other row is shared with the static table.
            touched = {u for u, _ in be}
            for v in bv:
                touched.update(cands[v])
            layer = list(cands)
            for v in touched:
                layer[v] = tuple(u for u in cands[v] if u not in bv and (v, u) not in be)
            self._layers[k] = layer
        return layer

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

    def _swap_partner(
        self, i: int, vi: int, best: int, q_from: Sequence[int], q_to: list[int]
    ) -> int:
        """The agent ``i`` should swap with instead of pushing, or -1 (LaCAM2's swap).

        PIBT alone cannot exchange two agents in a corridor: the pusher drives the other
        ahead of it. When agent ``i``'s best move ``best`` is held by an undecided agent
        whose way lies back through ``i``, and the corridor opens further on so that the
        two can pass, ``i`` moves *away* (its candidates reversed) and pulls the other
        behind it; the same when an agent next to ``i`` needs the vertex ``i`` is heading
        into (the clear operation).
        """
        occ = self._occ_now
        j = occ[best]
        if j != -1 and j != i and q_to[j] == -1:
            if self._swap_required(i, j, vi, best) and self._swap_possible(best, vi):
                return j
        for u in self._nbrs[vi]:
            k = occ[u]
            if k == -1 or k == i or best == q_from[k]:
                continue
            if self._swap_required(k, i, vi, best) and self._swap_possible(best, vi):
                return k
        return -1

    def _blocks_walk(self, u: int, behind: int) -> bool:
        # ``behind`` is where the walk comes from; an agent resting on its goal at a
        # dead end stays.
        if u == behind:
            return True
        a = self._occ_now[u]
        return a != -1 and len(self._nbrs[u]) == 1 and self._goal_of.get(u) == a

    def _walk_layer(self, kc: int) -> list[tuple[int, ...]]:
        """Neighbours legal from capped step ``kc`` (the wait left out)."""
        layer = self._walks.get(kc)
        if layer is None:
            layer = [tuple(u for u in moves if u != v) for v, moves in enumerate(self.legal(kc))]
            self._walks[kc] = layer
        return layer

    def _swap_required(self, pusher: int, puller: int, v_pusher: int, v_puller: int) -> bool:
        """Whether pushing ``puller`` ahead (towards the pusher's goal) along the
        corridor never lets the two pass, while each wants the other's side."""
        dp, dq, nbrs = self._dist[pusher], self._dist[puller], self._nbrs
        for _ in range(len(nbrs)):
            if dp[v_puller] >= dp[v_pusher]:
                break
            ways = [u for u in nbrs[v_puller] if not self._blocks_walk(u, v_pusher)]
            if len(ways) >= 2:
                return False  # room to pass at v_puller
            if not ways:
                break
            v_pusher, v_puller = v_puller, ways[0]
        return dq[v_pusher] < dq[v_puller] and (dp[v_pusher] == 0 or dp[v_puller] < dp[v_pusher])

    def _swap_possible(self, v_pusher: int, v_puller: int) -> bool:
        """Whether pulling back from ``v_puller`` (away from ``v_pusher``) reaches a
        vertex with room for the two to pass before the walk returns."""
        origin, nbrs = v_pusher, self._nbrs
        for _ in range(len(nbrs)):
            if v_puller == origin:
                return False
            ways = [u for u in nbrs[v_puller] if not self._blocks_walk(u, v_pusher)]
            if len(ways) >= 2:
                return True
            if not ways:
                return False
            v_pusher, v_puller = v_puller, ways[0]
        return False

    def step(
        self,
        q_from: Sequence[int],
        order: Sequence[int],
        fixed: Sequence[tuple[int, int]] = (),
        *,
        strict: bool = True,
        k: int = 0,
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
            nothing fixed): such an agent stays; with nothing fixed that is always safe
            in a static world.
        k : int
            Step [steps] of ``q_from``: only moves legal from ``k`` to ``k + 1`` are
            proposed, and an agent that must stay where staying is not legal (or a
            fixed move that is not legal) makes the step fail, strict or not.

        Returns
        -------
        list of int or None
            Next vertex of each agent: no two agents on one vertex, no two swapping,
            no agent on a moving obstacle or along a blocked move.
        """
        occ_now, occ_nxt, dist = self._occ_now, self._occ_nxt, self._dist
        moving = self._world is not None
        cands = self._cands
        n = self._n
        near = self._near
        dead_next: list[frozenset[int]] = []
        if moving:
            kc = min(k, self._obs_last)
            cands = self.legal(kc)
            if self._swap:
                self._nbrs = self._walk_layer(kc)
            cached = self._dead_next.get(kc)
            if cached is None:
                nxt = min(kc + 1, self._obs_last)
                cached = [self._dead[g][nxt] for g in self._goals]
                self._dead_next[kc] = cached
            dead_next = cached

        def moves(i: int, vi: int) -> tuple[int, ...]:
            mine = cands[vi]
            if moving:
                dead = dead_next[i]
                if dead and not dead.isdisjoint(mine):
                    return tuple(u for u in mine if u not in dead)
            return mine

        q_to = [-1] * n
        for i, v in enumerate(q_from):
            occ_now[v] = i
        ok = True
        for i, v in fixed:
            if occ_nxt[v] != -1 or v not in moves(i, q_from[i]):
                ok = False
                break
            j = occ_now[v]
            if j != -1 and j != i and q_to[j] == q_from[i]:
                ok = False
                break
            q_to[i] = v
            occ_nxt[v] = i

        rand = self.random
        # Set when an agent had to stay where a moving obstacle forbids staying.
        stuck = [False]

        swap = self._swap

        def pull(i: int, vi: int, puller: int) -> None:
            # The swap: the agent ``i`` made way for follows into ``i``'s vertex.
            if (
                puller != -1
                and q_to[puller] == -1
                and occ_nxt[vi] == -1
                and (not moving or vi in moves(puller, q_from[puller]))
            ):
                q_to[puller] = vi
                occ_nxt[vi] = puller

        def push(i: int) -> bool:
            # Candidates by distance to goal, ties broken at random (Okumura et al. 2022).
            vi = q_from[i]
            di = dist[i]
            mine = moves(i, vi) if moving else cands[vi]
            keyed = [u for _, u in sorted((di[u] + rand(), u) for u in mine)]
            puller = -1
            if swap and keyed and keyed[0] != vi:
                puller = self._swap_partner(i, vi, keyed[0], q_from, q_to)
                if puller != -1:
                    keyed.reverse()
            for rank, u in enumerate(keyed):
                if occ_nxt[u] != -1:
                    continue
                if near is not None and any(occ_nxt[w] != -1 for w in near[u]):
                    continue  # too close to where another agent goes
                j = occ_now[u]
                if j != -1 and j != i and q_to[j] == vi:
                    continue  # j moves into our vertex: taking its vertex is a swap
                occ_nxt[u] = i
                q_to[i] = u
                if j == -1 or j == i:
                    if rank == 0:
                        pull(i, vi, puller)
                    return True
                if q_to[j] == -1 and not push(j):
                    continue  # j could not leave u and took it back
                if rank == 0:
                    pull(i, vi, puller)
                return True
            # Nothing worked: stay. Safe unless a fixed agent takes this vertex, which
            # the caller (strict) or the parent (u reserved before the push) handles,
            # or a moving obstacle forbids the wait, which fails the whole step.
            occ_nxt[vi] = i
            q_to[i] = vi
            if moving and (not mine or mine[0] != vi):
                stuck[0] = True
            return False

        if ok and moving:
            # Agents that may not wait (an obstacle is coming) choose first, before the
            # others take their ways out; the order inside one step is PIBT's own.
            urgent = [i for i in order if q_to[i] == -1 and moves(i, q_from[i])[:1] != (q_from[i],)]
            if urgent:
                first = set(urgent)
                order = [*urgent, *(i for i in order if i not in first)]
        if ok:
            for i in order:
                if q_to[i] == -1:
                    vi = q_from[i]
                    taken = occ_nxt[vi]
                    if not push(i) and strict and taken != -1:
                        ok = False
                        break
                    if stuck[0]:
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
        if (strict and fixed) or moving:
            # A failed stay may have overwritten a fixed agent's reservation; catch it.
            if len(set(q_to)) != n:
                return None
        if (near is not None or self._sweeps is not None) and self._related(q_from, q_to):
            return None
        return q_to

    def _related(self, q_from: Sequence[int], q_to: Sequence[int]) -> bool:
        """Whether two agents of the step ``q_from -> q_to`` break the conflict relation."""
        near, sweeps = self._near, self._sweeps
        if near is not None:
            at = set(q_to)
            if any(not near[v].isdisjoint(at) for v in q_to):
                return True
        if sweeps is not None:
            made = set(zip(q_from, q_to, strict=True))
            if any(not sweeps.get(m, frozenset()).isdisjoint(made) for m in made):
                return True
        return False


class RecursionLimit:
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


def track_lower_bound(env: Environment, world: World, dist: list[list[int]]) -> int:
    """Sum over agents of a lower bound [steps] on the join time alone: the distance
    to the goal for a static goal, ``env.heuristic(a, start, 0)`` for a track."""
    return sum(
        dist[a][s] if len(world.tracks[a]) == 1 else int(env.heuristic(a, s, 0))
        for a, s in enumerate(world.starts)
    )


def solve_pibt(
    env: Environment,
    *,
    time_limit: float | None = None,
    max_steps: int | None = None,
    seed: int = 0,
    swap: bool = True,
) -> MAPFResult:
    """Collision-free paths by repeated PIBT steps (fast, incomplete).

    Parameters
    ----------
    env : Environment
        The world and the agents; goal tracks and moving obstacles allowed.
    time_limit : float or None
        Wall-clock budget [s]; None for none.
    max_steps : int or None
        Most steps [steps] to simulate; default ``max(1000, 4 * n_vertices)`` plus
        the world's horizon (the step after which obstacles and goal tracks no longer
        change).
    seed : int
        Seed of the random tie-breaker; same seed, same paths.
    swap : bool
        The swap operation (see :class:`PIBTStepper`); False for plain PIBT.

    Returns
    -------
    MAPFResult
        ``status`` ``"solved"`` when every agent is on its goal at the last step;
        ``"failed"`` when ``max_steps`` ran out first, or a moving obstacle left
        some agent no legal move, and ``"time_limit"`` when the clock did: then the
        paths are collision-free up to the last step (every agent followed to it; an
        obstacle may still run over an agent held there later) and the agents off
        their goal are ``failed_agents``; ``"infeasible"`` (no paths) when some goal
        cannot be reached even alone, a start is covered at step 0 or a final goal is
        blocked forever. Done means every agent on its last track vertex at a step
        from which nothing changes any more; costs are join times with the tracks.
        ``stats.nodes_expanded`` counts steps; ``lower_bound`` is the sum of
        single-agent distances.

    Raises
    ------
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
    world = read_world(env)
    starts, goals, horizon = world.starts, world.finals, world.horizon
    n = len(starts)
    dist = distance_tables(env, goals)
    unreachable = [a for a in range(n) if dist[a][starts[a]] >= UNREACHABLE]
    lower_bound = None if unreachable else track_lower_bound(env, world, dist)
    limit = max(1000, 4 * env.n_vertices) + horizon if max_steps is None else max_steps
    deadline = None if time_limit is None else t0 + time_limit

    def stats(steps: int) -> SearchStats:
        return SearchStats(
            nodes_expanded=steps,
            nodes_generated=steps + 1,
            low_level_calls=steps,
            low_level_expansions=0,
            runtime_s=time.perf_counter() - t0,
        )

    trapped = world.trapped()
    if unreachable or trapped:
        return MAPFResult.without_paths(
            status=Status.INFEASIBLE,
            solver="pibt",
            stats=stats(0),
            lower_bound=None,
            message=trapped or f"agent {unreachable[0]} cannot reach its goal even alone",
        )
    stepper = PIBTStepper(env, goals, dist, seed=seed, swap=swap)
    doomed = [a for a in range(n) if starts[a] in stepper.dead(a, 0)]
    if doomed:
        return MAPFResult.without_paths(
            status=Status.INFEASIBLE,
            solver="pibt",
            stats=stats(0),
            lower_bound=None,
            message=f"agent {doomed[0]} cannot reach its goal even alone",
        )
    dist = stepper.dist
    priorities = initial_priorities(starts, dist, env.n_vertices)
    order = sorted(range(n), key=priorities.__getitem__, reverse=True)
    configs: list[list[int]] = [list(starts)]
    goal_list = list(goals)
    firsts = env.first_moves
    status = Status.FAILED
    with RecursionLimit(4 * n + 200):
        while True:
            q = configs[-1]
            k = len(configs) - 1
            if q == goal_list and k >= horizon:
                status = Status.SOLVED
                break
            if len(configs) - 1 >= limit:
                break
            if deadline is not None and time.perf_counter() > deadline:
                status = Status.TIME_LIMIT
                break
            fixed = [(a, v) for a, v in enumerate(firsts) if v is not None] if k == 0 else []
            nxt = stepper.step(q, order, fixed, strict=bool(fixed), k=k)
            if nxt is None:  # only a moving obstacle can leave an agent no legal move
                break
            configs.append(nxt)
            order = update_priorities(priorities, nxt, dist)
    steps = len(configs) - 1
    paths, costs = paths_from_configs(configs, world.tracks)
    failed = tuple(a for a, c in enumerate(costs) if c is None)
    if failed:
        # Keep every agent to the last step so the partial plan stays collision-free.
        paths = tuple(tuple(c[a] for c in configs) for a in range(n))
    soc = None if failed else sum(c for c in costs if c is not None)
    message = (
        f"all agents on their goals after {steps} steps, sum of costs {soc}"
        if status == Status.SOLVED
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
