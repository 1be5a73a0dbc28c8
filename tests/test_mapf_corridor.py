"""Corridor reasoning (CBSH2-RTC's "C"): range constraints, corridors, the split, and
that CBS with it stays optimal (against the joint A* of ``mapf_oracles``)."""

from __future__ import annotations

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from mapf_oracles import OracleBudget, brute_force_soc, check_cbs, claim_draw
from test_mapf_properties import KNOWN

from filmplan.grid import Grid
from filmplan.mapf import reasoning
from filmplan.mapf.astar import SearchInputs, earliest_arrival
from filmplan.mapf.cbs import CONFLICT_SELECTIONS, CBSOptions, solve_cbs
from filmplan.mapf.env import (
    Conflict,
    ConflictRelation,
    GraphEnvironment,
    GridEnvironment,
    RangeConstraint,
)
from filmplan.mapf.reasoning import corridor_split, find_corridor
from filmplan.mapf.validate import join_times, validate_paths

ON = CBSOptions(corridor_reasoning=True)
OFF = CBSOptions(corridor_reasoning=False)

# Two rooms joined by a corridor of length 5 (cells (1, 1) .. (6, 1), inner (2..5, 1))
# and a bypass of length 11 along the bottom row.
ROOMS = Grid.from_rows(
    [
        "..@@@@..",
        "........",
        "..@@@@..",
        "@.@@@@.@",
        "@......@",
    ]
)
LEFT, RIGHT = ROOMS.vertex(0, 1), ROOMS.vertex(7, 1)
HEAD, TAIL = ROOMS.vertex(1, 1), ROOMS.vertex(6, 1)


def _cell(i, j):
    return ROOMS.vertex(i, j)


# ---------------------------------------------------------------- range constraints
def test_range_constraint_in_the_low_level_and_the_mdd():
    env = GridEnvironment(Grid.from_rows(["....."]), starts=[0], goals=[[4]])
    assert env.plan(0).cost == 4
    # Not on vertex 2 at steps 0..3: wait two steps first.
    plan = env.plan(0, [RangeConstraint(agent=0, v=2, lo=0, hi=3)])
    assert plan.cost == 6 and plan.path[4] == 2
    m = env.mdd(0, [RangeConstraint(agent=0, v=2, lo=0, hi=3)], 6)
    assert m.levels and sorted(m.levels[4]) == [2] and 2 not in m.levels[3]
    # On the goal: the agent may arrive only after the range.
    plan = env.plan(0, [RangeConstraint(agent=0, v=4, lo=2, hi=9)])
    assert plan.cost == 10 and env.join_time(0, plan.path) == 10
    # An empty range forbids nothing.
    assert env.plan(0, [RangeConstraint(agent=0, v=2, lo=3, hi=2)]).cost == 4


def test_range_constraint_horizon_covers_its_last_step():
    env = GridEnvironment(Grid.from_rows(["...."]), starts=[0], goals=[[1]])
    inputs = env.search_inputs(0, [RangeConstraint(agent=0, v=1, lo=0, hi=40)])
    assert inputs.horizon > 41
    plan = env.plan(0, [RangeConstraint(agent=0, v=1, lo=0, hi=40)])
    assert plan.cost == 41 and 1 not in plan.path[:41]


def test_unknown_constraint_is_still_refused():
    env = GridEnvironment(Grid.from_rows(["..."]), starts=[0], goals=[[2]])
    with pytest.raises(TypeError, match="unknown constraint"):
        env.plan(0, [Conflict(a=0, b=1, k=1, v=1)])  # type: ignore[list-item]


def test_earliest_arrival_under_constraints_and_a_barred_move():
    env = GridEnvironment(ROOMS, starts=[LEFT], goals=[[RIGHT]])
    n = env.n_vertices

    def arrival(constraints=(), barred=None, bound=None):
        inputs = env.search_inputs(0, constraints)
        if barred is not None:
            u, v = barred
            extra = {(k * n + u) * n + v for k in range(inputs.horizon + 1)}
            inputs = SearchInputs(
                track=inputs.track,
                horizon=inputs.horizon,
                vertex_forbidden=inputs.vertex_forbidden,
                edge_forbidden=extra | set(inputs.edge_forbidden),
                min_join=0,
            )
        step, _, late = earliest_arrival(
            start=LEFT,
            target=TAIL,
            n_vertices=n,
            moves=env.moves,
            distances=env.distances(TAIL),
            inputs=inputs,
            bound=bound,
        )
        assert not late
        return step

    assert arrival() == 6
    assert arrival(barred=(_cell(5, 1), TAIL)) == 12  # the bypass: 1 + 11
    assert arrival(barred=(_cell(5, 1), TAIL), bound=11) is None
    assert arrival([RangeConstraint(agent=0, v=_cell(3, 1), lo=0, hi=5)]) == 9


# ---------------------------------------------------------------- corridors
def test_find_corridor_on_the_rooms():
    env = GridEnvironment(ROOMS, starts=[LEFT], goals=[[RIGHT]])
    chain = find_corridor(env.moves, _cell(3, 1))
    assert chain == tuple(_cell(i, 1) for i in range(1, 7))
    assert find_corridor(env.moves, HEAD) is None  # degree 4: an end, not inside


def test_no_corridor_on_a_cycle_or_a_loop():
    ring = GraphEnvironment([[1, 3], [0, 2], [1, 3], [2, 0]], starts=[0], goals=[[2]])
    assert find_corridor(ring.moves, 1) is None
    # A loop 1 - 2 - 3 - 1 hanging at vertex 1 (degree 3): both ends on vertex 1.
    loop = GraphEnvironment([[1], [0, 2, 3], [1, 3], [2, 1]], starts=[0], goals=[[2]])
    assert find_corridor(loop.moves, 2) is None


def _swap_env(**kw):
    goals = kw.pop("goals", [[RIGHT], [LEFT]])
    return GridEnvironment(ROOMS, starts=[LEFT, RIGHT], goals=goals, **kw)


# ---------------------------------------------------------------- (a) the rooms
def test_corridor_split_of_the_head_on_swap():
    env = _swap_env()
    paths = [env.plan(0).path, env.plan(1).path]
    conflict = env.conflicts(0, paths[0], 1, paths[1])[0]

    def arrival(agent, target, barred, bound):
        inputs = env.search_inputs(agent)
        if barred is not None:
            n, (u, v) = env.n_vertices, barred
            extra = {(k * n + u) * n + v for k in range(inputs.horizon + 1)}
            inputs = SearchInputs(
                track=None,
                horizon=inputs.horizon,
                vertex_forbidden=inputs.vertex_forbidden,
                edge_forbidden=extra,
                min_join=0,
            )
        step, _, _ = earliest_arrival(
            start=env.start(agent),
            target=target,
            n_vertices=env.n_vertices,
            moves=env.moves,
            distances=env.distances(target),
            inputs=inputs,
            bound=bound,
        )
        return step

    pair = corridor_split(env, conflict, paths, arrival)
    # t1 = t2 = 6 (to the corridor's far ends), L = 5, the bypasses 1 + 11 = 12: the
    # ranges end at min(12 - 1, 6 + 5) = 11.
    assert pair == (
        RangeConstraint(agent=0, v=TAIL, lo=0, hi=11),
        RangeConstraint(agent=1, v=HEAD, lo=0, hi=11),
    )


def test_the_swap_through_the_corridor_is_optimal_in_fewer_nodes():
    env = _swap_env()
    brute = brute_force_soc(ROOMS, env.starts, env.goals)
    on = solve_cbs(env, time_limit=None, node_limit=10_000, options=ON)
    off = solve_cbs(env, time_limit=None, node_limit=10_000, options=OFF)
    assert brute == 20
    assert on.status == off.status == "optimal" and on.soc == off.soc == brute
    assert on.stats.corridor_splits > 0 and off.stats.corridor_splits == 0
    assert on.stats.nodes_expanded < off.stats.nodes_expanded
    assert validate_paths(ROOMS, env.starts, env.goals, on.paths) == []
    assert list(on.costs) == join_times(env.goals, on.paths)


@pytest.mark.parametrize("selection", CONFLICT_SELECTIONS)
@pytest.mark.parametrize("heuristic", ["none", "wdg"])
@pytest.mark.parametrize("disjoint", [False, True])
def test_every_switch_with_corridors_is_optimal_on_the_rooms(selection, heuristic, disjoint):
    env = _swap_env()
    opts = CBSOptions(
        corridor_reasoning=True,
        conflict_selection=selection,
        heuristic=heuristic,
        disjoint_splitting=disjoint,
    )
    r = solve_cbs(env, time_limit=None, node_limit=10_000, options=opts)
    assert r.status == "optimal" and r.soc == 20 and r.stats.corridor_splits > 0


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_known_optima_with_corridor_reasoning(name):
    grid, starts, goals, bv, be, _ = KNOWN[name]
    brute = brute_force_soc(grid, starts, goals, bv, be)
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_cbs(env, node_limit=5000, time_limit=None, options=ON)
    if brute is None:
        assert r.status != "optimal"
        return
    assert r.status == "optimal" and r.soc == brute


# ---------------------------------------------------------------- (b) random draws
#: Static draws ``claim_draw(seed, False, max_side=6, agents=(2, 4))`` on which corridor
#: reasoning splits at least once (found by scanning seeds 0..399, keeping those the
#: oracle decides in a second or so; fixed, not drawn).
FIRING_SEEDS = (16, 22, 84, 96, 146, 170, 179, 187, 197, 217, 228, 319, 361)


#: CBS's node budget on a draw: 214 of 221 feasible random draws (seeds 0-149, static
#: and moving) take at most 205 nodes and 7 are not solved in 2,000; seed 1787 (static,
#: 4 agents on 3 columns, sum of costs 62) is one of those, and 2,000 nodes took 9 s,
#: 12 s on the loaded fuzzing run (past its 10 s an example).
CBS_NODES = 500


def _check_draw(seed, moving, options, budget=200_000, side=6, agents=4):
    """CBS with ``options`` against the joint A* on one draw; its corridor splits, or
    None when the draw is empty or the oracle's budget runs out."""
    d = claim_draw(seed, moving, max_side=side, agents=(2, agents))
    if d is None:
        return None
    try:
        brute = brute_force_soc(
            d.grid, d.starts, d.goals, d.blocked_vertices, d.blocked_edges, budget=budget
        )
    except OracleBudget:
        return None
    return check_cbs(d, brute, options, seed, node_limit=CBS_NODES).stats.corridor_splits


def test_corridor_reasoning_fires_and_stays_optimal_on_fixed_draws():
    splits = [_check_draw(seed, False, ON) for seed in FIRING_SEEDS]
    assert all(s is not None for s in splits)
    assert sum(s for s in splits if s) > 0
    assert sum(1 for s in splits if s) >= len(FIRING_SEEDS) // 2


#: Joint states the oracle may expand on a Hypothesis draw: its time grows faster than
#: the states (50,000 took 28 s on an infeasible time-augmented draw, 10,000 under 2 s).
DRAW_BUDGET = 10_000


@settings(max_examples=150)
@given(seed=st.integers(0, 2**32 - 1), moving=st.booleans())
@example(seed=79187981, moving=True)  # found by the fuzzing run: 28 s in the oracle
@example(seed=10757, moving=True)  # likewise, at the budget of 50,000 states
@example(seed=1787, moving=False)  # found by the fuzzing run: 12 s in CBS's 2,000 nodes
def test_corridor_reasoning_matches_brute_force(seed, moving):
    _check_draw(seed, moving, ON, budget=DRAW_BUDGET)


@settings(max_examples=80)
@given(seed=st.integers(0, 2**32 - 1))
@example(seed=549139)  # found by the fuzzing run: 27 s in the oracle at 50,000 states
@example(seed=10222)  # likewise: 15.6 s on a loaded machine, past the fuzzing deadline
def test_the_proof_holds_without_the_margin_on_moving_draws(seed):
    # The soundness argument does not use the margin (static goals, no first moves, no
    # obstacle on the corridor): with it switched off, moving draws stay optimal too.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(reasoning, "_quiet", lambda env, corridor, agents: True)
        _check_draw(seed, True, ON, budget=DRAW_BUDGET)


# ---------------------------------------------------------------- (c) where it must not fire
def _solve_both(env):
    brute = brute_force_soc(
        ROOMS,
        env.starts,
        env.goals,
        env.blocked_vertices,
        env.blocked_edges,
        first_moves=env.first_moves,
    )
    on = solve_cbs(env, time_limit=None, node_limit=10_000, options=ON)
    off = solve_cbs(env, time_limit=None, node_limit=10_000, options=OFF)
    assert on.status == off.status == "optimal" and on.soc == off.soc == brute
    return on


def test_no_corridor_split_with_a_moving_goal():
    # Agent 0's goal slides onto the far room's cell one step late: a goal track.
    env = _swap_env(goals=[[TAIL, RIGHT], [LEFT]])
    assert _solve_both(env).stats.corridor_splits == 0


def test_no_corridor_split_with_an_actor_in_the_corridor():
    # An actor stands on an inner corridor cell at step 0 only, then leaves the map.
    env = _swap_env(blocked_vertices=[frozenset({_cell(3, 1)}), frozenset()])
    assert _solve_both(env).stats.corridor_splits == 0


def test_no_corridor_split_with_an_actor_across_a_corridor_end():
    env = _swap_env(blocked_edges=[frozenset({(HEAD, _cell(1, 0))}), frozenset()])
    assert _solve_both(env).stats.corridor_splits == 0


def test_no_corridor_split_with_a_first_move():
    env = _swap_env(first_moves=[HEAD, None])
    assert _solve_both(env).stats.corridor_splits == 0


def test_an_actor_away_from_the_corridor_leaves_the_split_on():
    # The margin is local: an actor in the far corner of the bypass does not stop it.
    env = _swap_env(blocked_vertices=[frozenset({_cell(7, 0)}), frozenset()])
    assert _solve_both(env).stats.corridor_splits > 0


def test_no_corridor_split_with_a_start_inside_the_corridor():
    env = GridEnvironment(ROOMS, starts=[_cell(2, 1), RIGHT], goals=[[RIGHT], [LEFT]])
    r = solve_cbs(env, time_limit=None, node_limit=10_000, options=ON)
    assert r.status == "optimal" and r.soc == brute_force_soc(ROOMS, env.starts, env.goals)
    assert r.stats.corridor_splits == 0


def test_no_corridor_split_with_a_conflict_relation_on_the_corridor():
    moves = GridEnvironment(ROOMS, starts=[LEFT], goals=[[RIGHT]]).moves
    graph = [list(m[1:]) for m in moves]
    usable = [bool(m) for m in moves]
    # An inner corridor cell and a cell of the bypass may not be held together.
    rel = ConflictRelation(vertices=[(_cell(3, 1), _cell(3, 4))])
    starts, goals = [LEFT, RIGHT], [[RIGHT], [LEFT]]
    env = GraphEnvironment(graph, starts, goals, usable=usable, conflicts=rel)
    brute = brute_force_soc(
        env.moves, starts, goals, relation=(env.vertex_conflicts, env.edge_conflicts)
    )
    r = solve_cbs(env, time_limit=None, node_limit=10_000, options=ON)
    assert r.status == "optimal" and r.soc == brute and r.stats.corridor_splits == 0
    plain = GraphEnvironment(graph, starts, goals, usable=usable)
    assert solve_cbs(plain, time_limit=None, options=ON).stats.corridor_splits > 0
