"""Property tests: random small worlds give valid plans, and CBS is optimal.

Optimality is checked against an independent joint-state search over all agents at
once (``mapf_oracles.brute_force_soc``, which shares no code with the planners).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mapf_oracles import brute_force_soc

from filmplan.grid import Grid
from filmplan.mapf.cbs import CBSOptions, solve_cbs
from filmplan.mapf.env import GridEnvironment
from filmplan.mapf.fallback import solve_with_fallback
from filmplan.mapf.prioritized import solve_prioritized
from filmplan.mapf.validate import join_times, validate_paths

INF = float("inf")


# ---------------------------------------------------------------- fixed instances
POCKET = Grid.from_rows(["@.@", "..."])
OPEN3 = Grid.from_rows(["...", "...", "..."])
STEP_ASIDE = Grid.from_rows(["...", "@.@"])
CORRIDOR = Grid.from_rows(["......"])
ACTOR_MAP = Grid.from_rows(["@@@.@@@", ".......", "@.@@@.@"])
ACTOR = [ACTOR_MAP.vertex(i, 1) for i in range(7)]
ACTOR_BV = [frozenset({v}) for v in ACTOR] + [frozenset()]
ACTOR_BE = [frozenset({(a, b)}) for a, b in itertools.pairwise(ACTOR)] + [frozenset()]

KNOWN = {
    # name: (grid, starts, goals, blocked_vertices, blocked_edges, optimal sum of costs)
    "corridor swap with a side pocket": (POCKET, [3, 5], [[5], [3]], (), (), 7),
    "head-on in an open grid": (OPEN3, [3, 5], [[5], [3]], (), (), 6),
    "crossing in an open grid": (OPEN3, [3, 1], [[5], [7]], (), (), 5),
    "step aside from its goal and come back": (STEP_ASIDE, [0, 1], [[2], [1]], (), (), 4),
    "three agents rotate in an open grid": (OPEN3, [0, 2, 8], [[2], [8], [0]], (), (), 8),
    "three agents cross in an open grid": (OPEN3, [3, 1, 5], [[5], [7], [3]], (), (), None),
    "goal slides along a corridor": (CORRIDOR, [0], [[3, 4, 5]], (), (), 5),
    "reach a goal coming the other way and follow it": (
        Grid.from_rows(["........"]),
        [0],
        [[7, 6, 5, 4, 3, 2, 1]],
        (),
        (),
        4,
    ),
    "dodge an actor walking the corridor": (
        ACTOR_MAP,
        [ACTOR_MAP.vertex(5, 1)],
        [[ACTOR_MAP.vertex(1, 1)]],
        ACTOR_BV,
        ACTOR_BE,
        6,
    ),
    "catch a creeping goal across another agent's route": (
        Grid.from_rows(["......", "......"]),
        [5, 6],
        [[10, 10, 9, 9, 8, 8, 7], [11]],
        (),
        (),
        9,
    ),
    "two agents dodge an actor": (
        ACTOR_MAP,
        [ACTOR_MAP.vertex(5, 1), ACTOR_MAP.vertex(4, 1)],
        [[ACTOR_MAP.vertex(1, 1)], [ACTOR_MAP.vertex(2, 1)]],
        ACTOR_BV,
        ACTOR_BE,
        20,
    ),
}


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_known_optima_match_brute_force(name):
    grid, starts, goals, bv, be, optimum = KNOWN[name]
    brute = brute_force_soc(grid, starts, goals, bv, be)
    if optimum is not None:
        assert brute == optimum
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_cbs(env, node_limit=5000, time_limit=None)
    assert r.status == "optimal" and r.soc == brute
    assert validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be) == []
    assert list(r.costs) == join_times(goals, r.paths)


# ---------------------------------------------------------------- random worlds
def random_instance(seed, max_side, max_agents, moving=True):
    """A small random world: grid, agents with static or moving goals, an actor."""
    rng = np.random.default_rng(seed)
    w, h = int(rng.integers(3, max_side + 1)), int(rng.integers(2, max_side + 1))
    grid = Grid.random(w, h, float(rng.choice([0.0, 0.1, 0.2, 0.3])), rng)
    free = [int(v) for v in grid.free_vertices()]
    m = 1 if rng.random() < 0.1 else int(rng.integers(2, max_agents + 1))
    if len(free) < 2 * m + 1:
        return None
    picks = [int(v) for v in rng.choice(free, size=2 * m, replace=False)]
    starts, finals = picks[:m], picks[m:]
    goals = []
    for a in range(m):
        if not moving or rng.random() < 0.5:
            goals.append([finals[a]])
            continue
        # A track ending on the final goal; mostly a walk, sometimes with jumps.
        track = [finals[a]]
        for _ in range(int(rng.integers(1, 4))):
            v = track[-1]
            nb = [v, *grid.neighbours(v)] if rng.random() < 0.85 else free
            track.append(int(rng.choice(nb)))
        track.reverse()
        track[-1] = finals[a]
        goals.append(track)
    bv, be = [], []
    if moving and rng.random() < 0.6:
        v = int(rng.choice(free))
        walk = [v]
        for _ in range(int(rng.integers(1, 5))):
            v = int(rng.choice([v, *grid.neighbours(v)]))
            walk.append(v)
        bv = [frozenset({x}) for x in walk]
        be = [frozenset({(x, y)}) for x, y in itertools.pairwise(walk)]
        if rng.random() < 0.5:  # the actor leaves the map after its walk
            bv.append(frozenset())
            be.append(frozenset())
    return grid, starts, goals, bv, be


def rule_errors_of_fallback(result, grid, starts, goals, bv, be):
    """Validator messages that matter for a fallback: everything but the goals of
    the agents it reports as failed, and nothing about agents it reports unsafe."""
    errors = validate_paths(
        grid, starts, goals, result.paths, blocked_vertices=bv, blocked_edges=be
    )
    excused = set(result.unsafe_agents)
    out = []
    for e in errors:
        words = e.split()
        if "ends on" in e and int(words[1].rstrip(":")) in result.failed_agents:
            continue
        agents = {int(w.rstrip(":")) for w in words[1:4] if w.rstrip(":").isdigit()}
        if agents & excused:
            continue
        out.append(e)
    return out


@settings(max_examples=300)
@given(seed=st.integers(0, 2**32 - 1), lookahead=st.sampled_from([1, 8]))
def test_cbs_matches_brute_force_on_tiny_worlds(seed, lookahead):
    inst = random_instance(seed, max_side=4, max_agents=3)
    if inst is None:
        return
    grid, starts, goals, bv, be = inst
    if len(starts) == 3 and grid.n_vertices > 12:
        starts, goals = starts[:2], goals[:2]
    brute = brute_force_soc(grid, starts, goals, bv, be)
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_cbs(
        env, node_limit=400, time_limit=None, options=CBSOptions(cardinal_lookahead=lookahead)
    )
    if brute is None:
        assert r.status != "optimal"
        return
    if r.status == "node_limit":  # CBS may not prove some tiny instances quickly
        assert r.lower_bound <= brute
        return
    assert r.status == "optimal"
    assert r.soc == brute
    assert validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be) == []


@settings(max_examples=200)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_worlds_give_valid_plans(seed):
    inst = random_instance(seed, max_side=6, max_agents=4)
    if inst is None:
        return
    grid, starts, goals, bv, be = inst
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_with_fallback(env, node_limit=200, time_limit=None, lacam_node_limit=2000)
    if r.status == "optimal":
        assert (
            validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be)
            == []
        )
        assert list(r.costs) == join_times(goals, r.paths)
        assert r.soc == sum(r.costs) >= r.lower_bound
        # The conflict-free bound: each agent alone.
        assert r.soc >= sum(env.plan(a).cost for a in range(len(starts)))
        for p, track in zip(r.paths, goals, strict=True):
            assert len(p) >= len(track) and p[-1] == track[-1]
    else:
        assert r.status in ("fallback_lacam", "fallback_prioritized")
        assert r.fallback_from in ("node_limit", "infeasible")
        assert len(r.paths) == len(starts)
        assert rule_errors_of_fallback(r, grid, starts, goals, bv, be) == []
        if r.status == "fallback_lacam":
            assert r.failed_agents == () and r.soc == sum(join_times(goals, r.paths))
    again = solve_with_fallback(env, node_limit=200, time_limit=None, lacam_node_limit=2000)
    assert again.paths == r.paths and again.status == r.status


@settings(max_examples=200)
@given(seed=st.integers(0, 2**32 - 1))
def test_safe_prioritized_is_always_collision_free(seed):
    inst = random_instance(seed, max_side=6, max_agents=4)
    if inst is None:
        return
    grid, starts, goals, bv, be = inst
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_prioritized(env, safe=True)
    assert len(r.paths) == len(starts)
    assert rule_errors_of_fallback(r, grid, starts, goals, bv, be) == []
    if r.status == "solved":
        assert r.failed_agents == () and r.soc == sum(join_times(goals, r.paths))
        assert r.soc >= r.lower_bound
    # An agent without any collision-free path holds its start, and is reported.
    for a in r.unsafe_agents:
        assert a in r.failed_agents and r.paths[a] == (starts[a],)
