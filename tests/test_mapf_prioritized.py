"""Prioritized planning: solved, failed, and the safe holding fallback."""

import itertools

import pytest

from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.mapf.env import GridEnvironment
from filmplan.mapf.prioritized import solve_prioritized
from filmplan.mapf.validate import join_times, validate_paths


def test_solves_an_easy_instance():
    grid = Grid.from_rows(["....", "....", "...."])
    env = GridEnvironment(grid, [0, 3], [[11], [8]])
    r = solve_prioritized(env)
    assert r.status == "solved" and r.failed_agents == () and r.solver == "prioritized"
    assert validate_paths(grid, env.starts, env.goals, r.paths) == []
    assert r.soc == sum(join_times(env.goals, r.paths)) >= r.lower_bound == 10
    assert r.stats.low_level_calls == 2


def test_lower_priority_agent_avoids_the_held_goal_of_a_higher_one():
    # Agent 0's goal (1, 0) is on agent 1's only route in the top row: with agent 0
    # first, agent 1 must use the bottom row.
    grid = Grid.from_rows(["...", "..."])
    env = GridEnvironment(grid, [0, 2], [[1], [0]])
    r = solve_prioritized(env)
    assert r.status == "solved" and 1 not in r.paths[1][1:]
    assert validate_paths(grid, env.starts, env.goals, r.paths) == []


def test_order_matters():
    grid = Grid.from_rows(["...", "@.@"])
    env = GridEnvironment(grid, [0, 1], [[2], [1]])
    # Agent 1 first sits on its goal, in agent 0's way: agent 0 fails.
    assert solve_prioritized(env, order=[1, 0]).status == "failed"
    assert solve_prioritized(env, order=[1, 0]).failed_agents == (0,)
    # Agent 0 first: agent 1 steps aside and comes back.
    assert solve_prioritized(env, order=[0, 1]).status == "solved"


def test_bad_order():
    env = GridEnvironment(Grid.from_rows(["..."]), [0, 2], [[2], [0]])
    with pytest.raises(SceneError, match="order must be a permutation of the agents 0 .. 1"):
        solve_prioritized(env, order=[0, 0])


def test_unsafe_mode_failure_has_no_paths():
    env = GridEnvironment(Grid.from_rows(["..."]), [0, 2], [[2], [0]])
    r = solve_prioritized(env)
    assert r.status == "failed" and r.paths == () and r.failed_agents == (1,)


def test_safe_mode_holds_failed_agents_at_their_starts():
    grid = Grid.from_rows(["...", "@.@"])
    env = GridEnvironment(grid, [0, 1], [[2], [1]])
    r = solve_prioritized(env, order=[1, 0], safe=True)
    assert r.status == "failed" and r.failed_agents == (0,) and r.unsafe_agents == ()
    assert r.paths[0] == (0,) and r.costs[0] is None and r.soc is None
    assert r.costs[1] == 0
    assert validate_paths(grid, env.starts, env.goals, r.paths) == [
        "agent 0: ends on (0, 0), not on its goal (2, 0)"
    ]


def test_safe_hold_dodges_an_actor_and_returns():
    # Corridor (0..3, 1) with a pocket (2, 0); the goal (4, 0) is walled off. An actor
    # walks the corridor from (3, 1) to (0, 1) and leaves: the agent ducks and returns.
    grid = Grid.from_rows(["@@.@.", "....@"])
    walk = [grid.vertex(i, 1) for i in (3, 2, 1, 0)]
    bv = [frozenset({v}) for v in walk] + [frozenset()]
    be = [frozenset({(a, b)}) for a, b in itertools.pairwise(walk)] + [frozenset()]
    starts, goals = [grid.vertex(2, 1)], [[grid.vertex(4, 0)]]
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_prioritized(env, safe=True)
    assert r.failed_agents == (0,) and r.unsafe_agents == ()
    assert r.paths == ((grid.vertex(2, 1), grid.vertex(2, 0), grid.vertex(2, 1)),)
    errors = validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be)
    assert errors == ["agent 0: ends on (2, 1), not on its goal (4, 0)"]


def test_unsafe_agent_is_reported():
    # The actor stands on the agent's start at step 0: nothing can be collision-free.
    grid = Grid.from_rows(["..."])
    env = GridEnvironment(grid, [0], [[2]], blocked_vertices=[frozenset({0}), frozenset()])
    r = solve_prioritized(env, safe=True)
    assert r.unsafe_agents == (0,) and r.failed_agents == (0,) and r.paths == ((0,),)
    assert "no collision-free path at all for [0]" in r.message


def test_time_limit():
    grid = Grid.from_rows(["." * 30] * 30)
    env = GridEnvironment(grid, [0, 29], [[899], [870]])
    r = solve_prioritized(env, time_limit=0.0)
    assert r.status == "time_limit" and r.paths == ()
    safe = solve_prioritized(env, time_limit=0.0, safe=True)
    assert safe.failed_agents == (0, 1) and safe.paths == ((0,), (29,))
