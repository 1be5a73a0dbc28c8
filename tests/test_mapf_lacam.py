"""LaCAM and PIBT: validity, completeness, infeasibility, budgets and determinism.

Every plan is checked by the independent validator. Completeness is checked against
CBS (when CBS solves an instance LaCAM must too, at no lower cost) and against a
breadth-first search over joint configurations (it shares no code with the planners):
LaCAM reports ``"infeasible"`` exactly when no configuration path reaches the goals.
"""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.mapf.cbs import solve_cbs
from filmplan.mapf.env import GridEnvironment
from filmplan.mapf.lacam import solve_lacam
from filmplan.mapf.movingai import read_scenario
from filmplan.mapf.pibt import PIBTStepper, distance_tables, solve_pibt
from filmplan.mapf.validate import join_times, validate_paths

DATA = "/work/shared/data/movingai/"
#: Optimal sum of costs of tunnel.scen, by A* over joint states (test_mapf_properties).
TUNNEL_OPTIMUM = 53


def movingai_env(map_name: str, scen_name: str, k: int) -> tuple[Grid, GridEnvironment]:
    grid = Grid.from_movingai(DATA + map_name)
    agents = read_scenario(DATA + scen_name, k)
    starts = [grid.vertex(*a.start) for a in agents]
    goals = [[grid.vertex(*a.goal)] for a in agents]
    return grid, GridEnvironment(grid, starts, goals)


def check_solved(grid: Grid, env: GridEnvironment, r) -> None:
    assert r.status == "solved"
    assert validate_paths(grid, env.starts, env.goals, r.paths) == []
    assert list(r.costs) == join_times(env.goals, r.paths)
    assert r.soc == sum(r.costs) >= r.lower_bound
    assert r.makespan == max(len(p) for p in r.paths) - 1
    for p, c in zip(r.paths, r.costs, strict=True):
        assert len(p) == c + 1  # cut at the join time


# ---------------------------------------------------------------- the oracle
def joint_feasible(grid: Grid, starts, goals) -> bool:
    """Whether some sequence of valid joint moves takes every agent to its goal."""
    moves = [(v, *grid.neighbours(v)) for v in range(grid.n_vertices)]
    start, goal = tuple(starts), tuple(g[-1] for g in goals)
    seen = {start}
    queue = deque([start])
    while queue:
        q = queue.popleft()
        if q == goal:
            return True
        for nxt in itertools.product(*(moves[v] for v in q)):
            if len(set(nxt)) < len(nxt) or nxt in seen:
                continue
            if any(
                q[i] == nxt[j] and q[j] == nxt[i] and q[i] != nxt[i]
                for i in range(len(q))
                for j in range(i + 1, len(q))
            ):
                continue
            seen.add(nxt)
            queue.append(nxt)
    return False


def random_instance(seed: int, max_side: int, max_agents: int):
    rng = np.random.default_rng(seed)
    w, h = (int(x) for x in rng.integers(1, max_side + 1, size=2))
    grid = Grid.random(w, h, float(rng.uniform(0.0, 0.3)), rng)
    free = grid.free_vertices()
    m = int(rng.integers(1, max_agents + 1))
    if len(free) < m:
        return None
    starts = [int(v) for v in rng.choice(free, size=m, replace=False)]
    goals = [[int(v)] for v in rng.choice(free, size=m, replace=False)]
    return grid, starts, goals


# ---------------------------------------------------------------- benchmark instances
def test_tunnel_is_solved_and_valid():
    grid, env = movingai_env("tunnel.map", "tunnel.scen", 4)
    r = solve_lacam(env, time_limit=30)
    check_solved(grid, env, r)
    assert r.solver == "lacam" and r.lower_bound == 9
    assert r.soc >= TUNNEL_OPTIMUM


def test_tunnel_without_refinement_is_valid_too():
    grid, env = movingai_env("tunnel.map", "tunnel.scen", 4)
    plain = solve_lacam(env, time_limit=30, refine=False)
    check_solved(grid, env, plain)
    assert plain.soc >= solve_lacam(env, time_limit=30).soc


def test_pibt_alone_cannot_reverse_the_tunnel_but_stays_collision_free():
    grid, env = movingai_env("tunnel.map", "tunnel.scen", 4)
    r = solve_pibt(env, max_steps=200)
    assert r.status == "failed" and r.soc is None and r.failed_agents
    assert all(len(p) == 201 for p in r.paths)
    errors = validate_paths(grid, env.starts, env.goals, r.paths)
    assert errors and all("not on its goal" in e for e in errors)


@pytest.mark.parametrize("solver", [solve_lacam, solve_pibt])
def test_random_32_32_10_with_100_agents(solver):
    grid, env = movingai_env("random-32-32-10.map", "random-32-32-10-random-1.scen", 100)
    r = solver(env, time_limit=30)
    check_solved(grid, env, r)


# ---------------------------------------------------------------- small cases
def test_corridor_swap_uses_the_side_pocket():
    grid = Grid.from_rows(["@.@", "..."])
    env = GridEnvironment(grid, starts=[3, 5], goals=[[5], [3]])
    r = solve_lacam(env)
    check_solved(grid, env, r)
    assert r.soc >= 7  # the CBS optimum
    assert 1 in r.paths[0] or 1 in r.paths[1]


@pytest.mark.parametrize("rows", [[".."], ["..."], ["....."]])
def test_swap_in_a_corridor_without_room_is_infeasible(rows):
    grid = Grid.from_rows(rows)
    end = grid.n_vertices - 1
    env = GridEnvironment(grid, starts=[0, end], goals=[[end], [0]])
    r = solve_lacam(env)
    assert r.status == "infeasible" and r.paths == () and r.soc is None
    assert "explored" in r.message
    assert solve_pibt(env, max_steps=50).status == "failed"


def test_unreachable_goal_is_infeasible_at_once():
    grid = Grid.from_rows([".@."])
    env = GridEnvironment(grid, starts=[0], goals=[[2]])
    for solver in (solve_lacam, solve_pibt):
        r = solver(env)
        assert r.status == "infeasible" and r.lower_bound is None
        assert r.message == "agent 0 cannot reach its goal even alone"


def test_agents_already_on_their_goals():
    grid = Grid.from_rows(["..."])
    env = GridEnvironment(grid, starts=[0, 2], goals=[[0], [2]])
    for solver in (solve_lacam, solve_pibt):
        r = solver(env)
        assert (r.status, r.soc, r.paths, r.makespan) == ("solved", 0, ((0,), (2,)), 0)


def test_head_on_in_an_open_grid_never_swaps():
    grid = Grid.from_rows(["...", "...", "..."])
    env = GridEnvironment(grid, starts=[3, 4, 5], goals=[[5], [3], [4]])
    for solver in (solve_lacam, solve_pibt):
        check_solved(grid, env, solver(env))


def test_budgets_are_statuses():
    grid, env = movingai_env("tunnel.map", "tunnel.scen", 4)
    r = solve_lacam(env, node_limit=10)
    assert r.status == "node_limit" and r.paths == () and r.lower_bound == 9
    assert r.stats.nodes_expanded == 10
    assert solve_lacam(env, time_limit=0.0).status == "time_limit"
    assert solve_pibt(env, time_limit=0.0).status == "time_limit"
    with pytest.raises(ValueError, match="node_limit must be >= 0"):
        solve_lacam(env, node_limit=-1)
    with pytest.raises(ValueError, match="max_steps must be >= 0"):
        solve_pibt(env, max_steps=-1)


def test_moving_goals_and_obstacles_are_refused():
    grid = Grid.from_rows(["...."])
    tracks = GridEnvironment(grid, starts=[0], goals=[[1, 2]])
    actors = GridEnvironment(grid, starts=[0], goals=[[3]], blocked_vertices=[{2}, set()])
    for solver in (solve_lacam, solve_pibt):
        with pytest.raises(SceneError, match="supports static goals and no moving obstacles"):
            solver(tracks)
        with pytest.raises(SceneError, match="blocked_vertices or blocked_edges"):
            solver(actors)


def test_passable_mask_and_empty_obstacle_sequences_are_respected():
    grid = Grid.from_rows(["....", "....", "...."])
    passable = np.ones(12, dtype=bool)
    passable[[5, 6]] = False  # a pillar in the middle
    env = GridEnvironment(
        grid,
        starts=[4, 7],
        goals=[[7], [4]],
        passable=passable,
        blocked_vertices=[frozenset()],
        blocked_edges=[frozenset()],
    )
    for solver in (solve_lacam, solve_pibt):
        r = solver(env)
        assert r.status == "solved"
        assert validate_paths(grid, env.starts, env.goals, r.paths, passable=passable) == []
    # On the ring around the pillar agents keep their cyclic order: a third agent makes
    # the swap impossible, and LaCAM proves it.
    three = GridEnvironment(grid, starts=[4, 7, 0], goals=[[7], [4], [3]], passable=passable)
    assert solve_lacam(three).status == "infeasible"


def test_same_input_same_paths():
    grid, env = movingai_env("random-32-32-10.map", "random-32-32-10-random-1.scen", 60)
    for solver in (solve_lacam, solve_pibt):
        a, b = solver(env), solver(env)
        assert a.paths == b.paths and a.stats.nodes_expanded == b.stats.nodes_expanded
    _, tunnel = movingai_env("tunnel.map", "tunnel.scen", 4)
    assert solve_lacam(tunnel, seed=3).paths == solve_lacam(tunnel, seed=3).paths


# ---------------------------------------------------------------- properties
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_lacam_solves_whatever_cbs_solves(seed):
    inst = random_instance(seed, max_side=6, max_agents=5)
    if inst is None:
        return
    grid, starts, goals = inst
    env = GridEnvironment(grid, starts, goals)
    cbs = solve_cbs(env, node_limit=200, time_limit=None)
    if cbs.status == "infeasible" and cbs.message.endswith("even alone"):
        assert solve_lacam(env).status == "infeasible"
        return
    if cbs.status != "optimal":
        return
    r = solve_lacam(env, time_limit=10)
    check_solved(grid, env, r)
    assert r.soc >= cbs.soc
    p = solve_pibt(env, max_steps=100)
    if p.status == "solved":
        check_solved(grid, env, p)
        assert p.soc >= cbs.soc
    else:
        assert p.status == "failed"
        errors = validate_paths(grid, starts, goals, p.paths)
        assert all("not on its goal" in e for e in errors)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_lacam_is_complete_on_tiny_worlds(seed):
    inst = random_instance(seed, max_side=4, max_agents=3)
    if inst is None:
        return
    grid, starts, goals = inst
    env = GridEnvironment(grid, starts, goals)
    r = solve_lacam(env, time_limit=None)
    if joint_feasible(grid, starts, goals):
        check_solved(grid, env, r)
    else:
        assert r.status == "infeasible"
    assert solve_lacam(env, time_limit=None).paths == r.paths


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), strict=st.booleans())
def test_one_pibt_step_never_clashes_and_keeps_the_fixed_moves(seed, strict):
    inst = random_instance(seed, max_side=5, max_agents=8)
    if inst is None:
        return
    grid, starts, goals = inst
    env = GridEnvironment(grid, starts, goals)
    goal_v = [g[0] for g in goals]
    stepper = PIBTStepper(env, goal_v, distance_tables(env, goal_v), seed=seed)
    rng = np.random.default_rng(seed)
    order = [int(a) for a in rng.permutation(len(starts))]
    fixed = []
    if strict:
        for a in order[: int(rng.integers(0, len(starts) + 1))]:
            moves = stepper.candidates[starts[a]]
            fixed.append((a, int(moves[rng.integers(len(moves))])))
    q = stepper.step(starts, order, fixed, strict=strict)
    if q is None:
        assert fixed  # only constraints can make a step impossible
        if len(fixed) == len(starts):
            # Completeness of LaCAM rests on this: a valid full assignment is returned.
            move = dict(fixed)
            paths = [[s, move[a]] for a, s in enumerate(starts)]
            assert validate_paths(grid, starts, [[p[1]] for p in paths], paths) != []
        return
    assert all(q[a] == v for a, v in fixed)
    assert all(q[a] in stepper.candidates[starts[a]] for a in range(len(starts)))
    paths = [[s, v] for s, v in zip(starts, q, strict=True)]
    errors = validate_paths(grid, starts, [[v] for v in q], paths)
    assert errors == []
    # The stepper resets its occupancy arrays: the same call gives the same answer.
    again = PIBTStepper(env, goal_v, distance_tables(env, goal_v), seed=seed)
    assert again.step(starts, order, fixed, strict=strict) == q
