"""Conflict-based search: known optima, moving goals, actors, budgets and fallback."""

import itertools
from dataclasses import replace

import pytest

from filmplan.grid import Grid
from filmplan.mapf.cbs import CBSOptions, candidate_conflicts, choose_conflict, solve_cbs
from filmplan.mapf.env import Conflict, GridEnvironment
from filmplan.mapf.movingai import BENCHMARK_DIR, read_scenario
from filmplan.mapf.validate import join_times, validate_paths

DATA = f"{BENCHMARK_DIR}/"


def solve_and_check(grid, starts, goals, bv=(), be=(), **kw):
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_cbs(env, **kw)
    if r.paths:
        errors = validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be)
        assert errors == []
    return r


def test_corridor_swap_needs_the_side_pocket():
    grid = Grid.from_rows(["@.@", "..."])
    r = solve_and_check(grid, [3, 5], [[5], [3]])
    assert (r.status, r.soc, sorted(r.costs)) == ("optimal", 7, [3, 4])
    assert 1 in r.paths[0] or 1 in r.paths[1]  # somebody used the pocket
    assert r.lower_bound == 7 and r.makespan == 4 and r.solver == "cbs"


def test_head_on_in_open_grid():
    grid = Grid.from_rows(["...", "...", "..."])
    r = solve_and_check(grid, [3, 5], [[5], [3]])
    assert (r.status, r.soc) == ("optimal", 6)


def test_crossing_one_waits():
    grid = Grid.from_rows(["...", "...", "..."])
    r = solve_and_check(grid, [3, 1], [[5], [7]])
    assert (r.status, r.soc, sorted(r.costs)) == ("optimal", 5, [2, 3])


def test_agent_on_its_goal_steps_aside_and_comes_back():
    grid = Grid.from_rows(["...", "@.@"])
    r = solve_and_check(grid, [0, 1], [[2], [1]])
    assert (r.status, r.soc, r.costs) == ("optimal", 4, (2, 2))
    assert r.paths[1] == (1, 4, 1)


def test_following_is_allowed():
    r = solve_and_check(Grid.from_rows(["....."]), [0, 1], [[3], [4]])
    assert (r.soc, r.stats.nodes_expanded) == (6, 1)


def test_goal_slides_along_a_corridor():
    r = solve_and_check(Grid.from_rows(["......"]), [0], [[3, 4, 5]])
    assert r.costs == (5,) and r.paths[0] == (0, 1, 2, 3, 4, 5)


def test_reach_and_follow_a_goal_coming_the_other_way():
    track = [7, 6, 5, 4, 3, 2, 1]
    r = solve_and_check(Grid.from_rows(["........"]), [0], [track])
    assert r.costs == (4,)
    assert r.paths[0][4:] == (3, 2, 1)  # meets it on vertex 3 at step 4, then follows it
    assert join_times([track], r.paths) == [4]


def test_two_agents_one_follows_a_moving_goal():
    # Agent 0 must catch a goal that creeps left along row 1, agent 1's straight route.
    grid = Grid.from_rows(["......", "......"])
    v = grid.vertex
    track = [v(4, 1)] * 2 + [v(3, 1)] * 2 + [v(2, 1)] * 2 + [v(1, 1)]
    goals = [track, [v(5, 1)]]
    r = solve_and_check(grid, [v(5, 0), v(0, 1)], goals)
    assert (r.status, r.soc) == ("optimal", 9)  # the joint-state brute force agrees
    assert list(r.costs) == join_times(goals, r.paths)
    assert r.paths[0][-1] == v(1, 1) and len(r.paths[0]) == len(track)


def test_unfollowable_track_joins_only_after_its_jump():
    # The track jumps from (0, 0) to (3, 0) between steps 1 and 2.
    r = solve_and_check(Grid.from_rows(["....", "...."]), [0], [[0, 0, 3]])
    assert r.costs == (3,)


ACTOR_MAP = Grid.from_rows(["@@@.@@@", ".......", "@.@@@.@"])
WALK = [ACTOR_MAP.vertex(i, 1) for i in range(7)]
ACTOR_BV = [frozenset({v}) for v in WALK] + [frozenset()]
ACTOR_BE = [frozenset({(a, b)}) for a, b in itertools.pairwise(WALK)] + [frozenset()]


def test_dodge_an_actor_walking_the_corridor():
    g = ACTOR_MAP
    r = solve_and_check(g, [g.vertex(5, 1)], [[g.vertex(1, 1)]], ACTOR_BV, ACTOR_BE)
    assert r.costs == (6,)
    assert g.vertex(3, 0) in r.paths[0] or g.vertex(5, 2) in r.paths[0]


def test_two_agents_dodge_an_actor():
    g = ACTOR_MAP
    starts, goals = [g.vertex(5, 1), g.vertex(4, 1)], [[g.vertex(1, 1)], [g.vertex(2, 1)]]
    r = solve_and_check(g, starts, goals, ACTOR_BV, ACTOR_BE)
    assert (r.status, r.soc) == ("optimal", 20)  # brute force, test_mapf_properties.py
    # Never on the actor's cell, never swapping with it (the validator checks both).
    for path in r.paths:
        for k, v in enumerate(path):
            assert v != WALK[min(k, len(WALK) - 1)] or k >= len(WALK)


def test_actor_that_runs_an_agent_over_is_infeasible():
    # Actor moves 1 -> 0 at step 0 -> 1 while the agent on 0 can only go to 1: a swap.
    grid = Grid.from_rows(["..."])
    bv = [frozenset({1}), frozenset({0}), frozenset()]
    be = [frozenset({(1, 0)}), frozenset()]
    r = solve_and_check(grid, [0], [[2]], bv, be)
    assert r.status == "infeasible" and r.paths == () and r.lower_bound is None


def test_goal_never_joinable_terminates():
    # An actor parks on the goal forever; the low level proves "no path" quickly.
    grid = Grid.from_rows(["....", "...."])
    r = solve_and_check(grid, [0], [[3]], [frozenset(), frozenset({3})], time_limit=None)
    assert r.status == "infeasible" and r.stats.nodes_expanded == 0
    assert r.stats.low_level_calls == 1 and r.stats.low_level_expansions <= 16


def test_infeasible_cbs_stops_on_node_limit():
    # Two agents cannot swap on a path graph; CBS would refine forever.
    r = solve_and_check(Grid.from_rows(["...."]), [0, 3], [[3], [0]], node_limit=50)
    assert r.status == "node_limit" and r.paths == () and r.soc is None
    assert r.stats.nodes_expanded == 50 and r.lower_bound >= 6


def tunnel_env():
    grid = Grid.from_movingai(DATA + "tunnel.map")
    agents = read_scenario(DATA + "tunnel.scen", 4)
    starts = [grid.vertex(*a.start) for a in agents]
    goals = [[grid.vertex(*a.goal)] for a in agents]
    return grid, GridEnvironment(grid, starts, goals)


def test_node_limit_is_deterministic():
    grid, env = tunnel_env()
    runs = [solve_cbs(env, node_limit=30, time_limit=None) for _ in range(2)]
    r = runs[0]
    assert r.status == "node_limit" and r.paths == ()
    assert runs[1] == replace(r, stats=replace(r.stats, runtime_s=runs[1].stats.runtime_s))
    assert r.stats.nodes_expanded == 30
    assert r.lower_bound is not None and r.message.startswith("node limit 30 reached")


def test_time_limit_is_a_status():
    # A limit already passed stops the search at its first clock read, deterministically.
    _, env = tunnel_env()
    r = solve_cbs(env, time_limit=0.0)
    assert r.status == "time_limit" and r.paths == () and r.lower_bound is not None


def test_bad_limits():
    _, env = tunnel_env()
    with pytest.raises(ValueError, match="node_limit must be >= 0"):
        solve_cbs(env, node_limit=-1)
    with pytest.raises(ValueError, match="time_limit must be >= 0"):
        solve_cbs(env, time_limit=-1.0)


def test_choose_conflict_is_earliest_then_vertex_then_agents():
    cs = [
        Conflict(a=1, b=2, k=3, v=5),
        Conflict(a=0, b=3, k=2, v=7, u=8),
        Conflict(a=0, b=2, k=2, v=9),
        Conflict(a=0, b=1, k=2, v=4),
    ]
    assert choose_conflict(cs) == Conflict(a=0, b=1, k=2, v=4)
    assert candidate_conflicts(cs, 2) == [cs[3], cs[2]]
    assert candidate_conflicts(cs, 0) == [cs[3]]


def test_cardinal_lookahead_keeps_the_optimum():
    # Four corners swap diagonally while a fifth agent crosses the middle.
    grid = Grid.from_rows(["....", ".@..", "....", "..@."])
    starts, goals = [0, 3, 12, 15, 6], [[15], [12], [3], [0], [9]]
    runs = [
        solve_and_check(
            grid, starts, goals, options=CBSOptions(cardinal_lookahead=n), time_limit=None
        )
        for n in (1, 2, 8, 100)
    ]
    assert {(r.status, r.soc) for r in runs} == {("optimal", 29)}
    # Trying children of several conflicts costs low-level calls, saves nodes.
    assert runs[2].stats.nodes_expanded <= runs[0].stats.nodes_expanded


def test_conflict_avoidance_off_gives_the_same_optimum():
    grid = Grid.from_rows(["....", "....", "...."])
    starts, goals = [0, 3, 8, 11], [[11], [8], [3], [0]]
    a = solve_and_check(grid, starts, goals)
    b = solve_and_check(grid, starts, goals, options=CBSOptions(conflict_avoidance=False))
    assert a.status == b.status == "optimal" and a.soc == b.soc


@pytest.mark.parametrize(("k", "optimum"), [(10, 232), (20, 474)])
def test_benchmark_optima(k, optimum):
    grid = Grid.from_movingai(DATA + "random-32-32-10.map")
    agents = read_scenario(DATA + "random-32-32-10-random-1.scen", k)
    starts = [grid.vertex(*a.start) for a in agents]
    goals = [[grid.vertex(*a.goal)] for a in agents]
    r = solve_and_check(grid, starts, goals, time_limit=None)
    assert (r.status, r.soc, r.lower_bound) == ("optimal", optimum, optimum)
