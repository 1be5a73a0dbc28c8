"""ECBS and EECBS: bounded-suboptimal, valid, bounded below, deterministic."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_mapf_properties import KNOWN, brute_force_soc, random_instance

from filmplan.grid import Grid
from filmplan.mapf.astar import SearchInputs
from filmplan.mapf.cbs import solve_cbs
from filmplan.mapf.ecbs import solve_ecbs, solve_eecbs
from filmplan.mapf.env import Conflict, GridEnvironment
from filmplan.mapf.focal import Occupancy, focal_plan, focal_search
from filmplan.mapf.movingai import BENCHMARK_DIR, read_scenario
from filmplan.mapf.validate import join_times, validate_paths

SOLVERS = {"ecbs": solve_ecbs, "eecbs": solve_eecbs}
DATA = BENCHMARK_DIR


def check_solution(r, grid, starts, goals, bv=(), be=(), w=1.0):
    """Everything a "solved" bounded-suboptimal result promises."""
    assert r.status == "solved"
    assert validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be) == []
    assert list(r.costs) == join_times(goals, r.paths)
    assert r.soc == sum(r.costs)
    assert r.lower_bound <= r.soc <= w * r.lower_bound + 1e-9
    assert r.stats.nodes_expanded >= 1 and r.stats.nodes_generated >= 1


# ---------------------------------------------------------------- known optima
@pytest.mark.parametrize("solver", sorted(SOLVERS))
@pytest.mark.parametrize("name", sorted(KNOWN))
def test_w1_matches_the_cbs_optimum(name, solver):
    grid, starts, goals, bv, be, _ = KNOWN[name]
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    cbs = solve_cbs(env, node_limit=5000, time_limit=None)
    r = SOLVERS[solver](env, w=1.0, node_limit=5000, time_limit=None)
    assert r.solver == solver
    check_solution(r, grid, starts, goals, bv, be, w=1.0)
    assert r.soc == cbs.soc == r.lower_bound


@pytest.mark.parametrize("solver", sorted(SOLVERS))
@pytest.mark.parametrize("name", sorted(KNOWN))
def test_w12_is_within_its_bound(name, solver):
    grid, starts, goals, bv, be, _ = KNOWN[name]
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    optimum = solve_cbs(env, node_limit=5000, time_limit=None).soc
    r = SOLVERS[solver](env, w=1.2, node_limit=5000, time_limit=None)
    check_solution(r, grid, starts, goals, bv, be, w=1.2)
    assert r.lower_bound <= optimum <= r.soc


def test_blocked_wait_is_respected():
    # The corridor 0-1-2; an actor sweeps over the agent's goal 2 at steps 2..3, so it
    # may neither wait there nor stand there then.
    grid = Grid.from_rows(["...."])
    bv = [frozenset(), frozenset(), frozenset({2}), frozenset({2}), frozenset()]
    be = [frozenset(), frozenset({(2, 2)}), frozenset({(2, 2)}), frozenset({(2, 2)}), frozenset()]
    for solver in SOLVERS.values():
        env = GridEnvironment(grid, [0], [[2]], blocked_vertices=bv, blocked_edges=be)
        r = solver(env, w=1.0, time_limit=None)
        check_solution(r, grid, [0], [[2]], bv, be)
        assert r.soc == brute_force_soc(grid, [0], [[2]], bv, be)


# ---------------------------------------------------------------- the focal low level
def test_focal_search_bounds_its_cost():
    grid = Grid.from_rows(["......", ".@@@@.", "......"])
    env = GridEnvironment(grid, [0], [[17]])
    # Another agent's path runs along the top row: the low level may detour below.
    other = tuple(range(6)) + (11, 17)
    occ = Occupancy(grid.n_vertices, [None, other])
    optimum = env.plan(0).cost
    for w in (1.0, 1.5, 3.0):
        plan = focal_plan(env, 0, (), w, occ)
        assert plan.status == "found"
        assert plan.lower_bound <= optimum <= plan.cost <= w * plan.lower_bound
        assert plan.cost == env.join_time(0, plan.path)
    assert focal_plan(env, 0, (), 1.0, None).cost == optimum
    with pytest.raises(ValueError, match="w must be >= 1"):
        focal_search(
            start=0,
            n_vertices=1,
            moves=[(0,)],
            heuristic=[[0]],
            inputs=SearchInputs(
                track=(0,), horizon=1, vertex_forbidden=set(), edge_forbidden=set(), min_join=0
            ),
            w=0.5,
        )


def test_occupancy_finds_vertex_and_swap_conflicts():
    occ = Occupancy(3, [(0, 1, 2), None])
    found = occ.conflicts(1, (2, 1, 0))
    assert Conflict(a=0, b=1, k=1, v=1) in found
    occ = Occupancy(2, [(0, 1)])
    assert occ.conflicts(1, (1, 0)) == [Conflict(a=0, b=1, k=0, v=1, u=0)]
    # The relation: 0 and 2 may not be held together, nor 0 -> 1 made beside 2 -> 3.
    occ = Occupancy(4, [(0, 1)])
    near = [{2}, set(), {0}, set()]
    sweeps = {(0, 1): {(2, 3)}, (2, 3): {(0, 1)}}
    assert occ.conflicts(1, (2, 3), relation=(near, sweeps)) == [
        Conflict(a=0, b=1, k=0, v=0, bv=2),
        Conflict(a=0, b=1, k=0, v=1, u=0, bv=3, bu=2),
    ]


# ---------------------------------------------------------------- random worlds
@settings(max_examples=300)
@given(
    seed=st.integers(0, 2**32 - 1),
    solver=st.sampled_from(sorted(SOLVERS)),
    w=st.sampled_from([1.0, 1.2, 1.5]),
)
def test_tiny_worlds_match_brute_force(seed, solver, w):
    inst = random_instance(seed, max_side=4, max_agents=3)
    if inst is None:
        return
    grid, starts, goals, bv, be = inst
    if len(starts) == 3 and grid.n_vertices > 12:
        starts, goals = starts[:2], goals[:2]
    brute = brute_force_soc(grid, starts, goals, bv, be)
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = SOLVERS[solver](env, w=w, node_limit=400, time_limit=None)
    if brute is None:
        assert r.status != "solved"
        return
    if r.status == "node_limit":
        assert r.lower_bound <= brute
        return
    check_solution(r, grid, starts, goals, bv, be, w=w)
    assert r.lower_bound <= brute <= r.soc
    if w == 1.0:
        assert r.soc == brute


@settings(max_examples=300)
@given(
    seed=st.integers(0, 2**32 - 1),
    solver=st.sampled_from(sorted(SOLVERS)),
    bypass=st.booleans(),
)
def test_random_worlds_give_valid_bounded_plans(seed, solver, bypass):
    inst = random_instance(seed, max_side=6, max_agents=4)
    if inst is None:
        return
    grid, starts, goals, bv, be = inst
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = SOLVERS[solver](env, w=1.2, node_limit=300, time_limit=None, bypass=bypass)
    assert r.status in ("solved", "node_limit", "infeasible")
    if r.status == "solved":
        check_solution(r, grid, starts, goals, bv, be, w=1.2)
        cbs = solve_cbs(env, node_limit=200, time_limit=None)
        if cbs.status == "optimal":
            assert r.lower_bound <= cbs.soc <= r.soc
    else:
        assert r.paths == () and r.soc is None
    again = SOLVERS[solver](env, w=1.2, node_limit=300, time_limit=None, bypass=bypass)
    assert again.paths == r.paths and again.status == r.status
    assert again.lower_bound == r.lower_bound


@pytest.mark.parametrize("solver", sorted(SOLVERS))
@pytest.mark.parametrize("seed", [3571, 3648, 3749])
def test_bypass_keeps_the_bound(seed, solver):
    # Worlds where adopting a child's path beyond w times the node's own bound of that
    # agent once emptied ECBS's FOCAL list.
    grid, starts, goals, bv, be = random_instance(seed, max_side=6, max_agents=4)
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    for w in (1.0, 1.3, 2.0):
        r = SOLVERS[solver](env, w=w, node_limit=1000, time_limit=None)
        if r.status == "solved":
            check_solution(r, grid, starts, goals, bv, be, w=w)
        else:
            assert r.status == "node_limit"


# ---------------------------------------------------------------- limits and errors
def _benchmark_env(k):
    grid = Grid.from_movingai(DATA / "random-32-32-10.map")
    agents = read_scenario(DATA / "random-32-32-10-random-1.scen", k)
    starts = [grid.vertex(*a.start) for a in agents]
    goals = [[grid.vertex(*a.goal)] for a in agents]
    return grid, GridEnvironment(grid, starts, goals)


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_limits_return_a_status(solver):
    env = GridEnvironment(Grid.from_rows(["@.@", "..."]), starts=[3, 5], goals=[[5], [3]])
    r = SOLVERS[solver](env, w=1.0, node_limit=0)
    assert r.status == "node_limit" and r.paths == () and r.lower_bound is not None
    r = SOLVERS[solver](env, w=1.0, time_limit=0.0)
    assert r.status == "time_limit" and r.paths == ()
    _, big = _benchmark_env(150)
    r = SOLVERS[solver](big, w=1.0, node_limit=20, time_limit=None)
    assert r.status == "node_limit" and r.stats.nodes_expanded == 20 and r.paths == ()


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_infeasible_and_bad_input(solver):
    # The only agent's start is run over at step 0: no plan exists.
    grid = Grid.from_rows(["..."])
    env = GridEnvironment(grid, [0], [[2]], blocked_vertices=[frozenset({0})])
    r = SOLVERS[solver](env)
    assert r.status == "infeasible" and r.lower_bound is None
    # Two agents in a 1-wide corridor cannot pass each other.
    env = GridEnvironment(grid, [0, 2], [[2], [0]])
    assert SOLVERS[solver](env, node_limit=200).status in ("infeasible", "node_limit")
    with pytest.raises(ValueError, match="w must be"):
        SOLVERS[solver](env, w=0.9)
    with pytest.raises(ValueError, match="node_limit"):
        SOLVERS[solver](env, node_limit=-1)


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_benchmark_instance_is_bounded_valid_and_deterministic(solver):
    grid, env = _benchmark_env(60)
    r = SOLVERS[solver](env, w=1.2, time_limit=None)
    check_solution(r, grid, env.starts, env.goals, w=1.2)
    assert r.lower_bound <= 1338  # the optimum measured by CBSH2-RTC (data README)
    again = SOLVERS[solver](env, w=1.2, time_limit=None)
    assert again.paths == r.paths and again.lower_bound == r.lower_bound
