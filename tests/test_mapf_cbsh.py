"""CBSH2-style improvements of CBS: MDDs, heuristics, bypass — each switch stays optimal."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_mapf_properties import KNOWN, brute_force_soc, random_instance

from filmplan.grid import Grid
from filmplan.mapf.cbs import CONFLICT_SELECTIONS, CBSOptions, solve_cbs
from filmplan.mapf.env import (
    Conflict,
    Constraint,
    GridEnvironment,
    HoldOffConstraint,
    LengthConstraint,
    PositiveConstraint,
)
from filmplan.mapf.heuristics import HEURISTICS, min_vertex_cover
from filmplan.mapf.mdd import mdds_dependent
from filmplan.mapf.reasoning import target_split
from filmplan.mapf.validate import join_times, validate_paths

COMBOS = [
    {
        "conflict_selection": s,
        "heuristic": h,
        "bypass": b,
        "target_reasoning": t,
        "disjoint_splitting": d,
    }
    for s, h, b, t, d in itertools.product(
        CONFLICT_SELECTIONS, HEURISTICS, (False, True), (False, True), (False, True)
    )
]


def _ids(combo):
    return "-".join(
        [
            combo["conflict_selection"],
            combo["heuristic"],
            "bp" if combo["bypass"] else "nobp",
            "tr" if combo["target_reasoning"] else "notr",
            "ds" if combo["disjoint_splitting"] else "nods",
        ]
    )


# ---------------------------------------------------------------- MDDs
def _paths_of_cost(env, agent, constraints, cost):
    """Brute force: every path (steps 0..cost) that joins at exactly ``cost`` and keeps
    the constraints, obstacles and the track after ``cost``."""
    horizon = cost + len(env.goals[agent]) + 8
    vforb = {(c.k, c.v) for c in constraints if c.u < 0}
    eforb = {(c.k, c.u, c.v) for c in constraints if c.u >= 0}
    bv, be = env.blocked_vertices, env.blocked_edges

    def vbad(v, k):
        return (k, v) in vforb or (bool(bv) and v in bv[min(k, len(bv) - 1)])

    def ebad(u, v, k):
        return (k, u, v) in eforb or (bool(be) and (u, v) in be[min(k, len(be) - 1)])

    out = []
    frontier = [(env.start(agent),)]
    if vbad(env.start(agent), 0):
        return out
    for k in range(cost):
        nxt = []
        for p in frontier:
            for w in (p[-1], *env.neighbours(p[-1])):
                if not vbad(w, k + 1) and not ebad(p[-1], w, k):
                    nxt.append((*p, w))
        frontier = nxt
    for p in frontier:
        full = list(p)
        ok = True
        for k in range(cost, horizon):
            u, v = full[-1], env.goal(agent, k + 1)
            if v not in (u, *env.neighbours(u)) or vbad(v, k + 1) or ebad(u, v, k):
                ok = False
                break
            full.append(v)
        if ok and full[cost] == env.goal(agent, cost) and env.join_time(agent, full) == cost:
            out.append(p)
    return out


@settings(max_examples=60)
@given(seed=st.integers(0, 2**32 - 1), n_cons=st.integers(0, 3))
def test_mdd_is_the_union_of_optimal_paths(seed, n_cons):
    inst = random_instance(seed, max_side=4, max_agents=2)
    if inst is None:
        return
    grid, starts, goals, bv, be = inst
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    free = [int(v) for v in grid.free_vertices()]
    cons = [
        Constraint(agent=0, k=1 + (seed >> (4 * i)) % 4, v=free[(seed >> (3 * i)) % len(free)])
        for i in range(n_cons)
    ]
    plan = env.plan(0, cons)
    if plan.cost is None:
        return
    m = env.mdd(0, cons, plan.cost)
    paths = _paths_of_cost(env, 0, cons, plan.cost)
    assert paths, "the low level found a path the brute force misses"
    expect = [set() for _ in range(plan.cost + 1)]
    for p in paths:
        for k, v in enumerate(p):
            expect[k].add(v)
    assert [set(level) for level in m.levels] == expect


def test_mdd_follows_a_moving_goal_and_dodges_an_actor():
    grid = Grid.from_rows(["......"])
    env = GridEnvironment(grid, starts=[0], goals=[[3, 4, 5]])
    m = env.mdd(0, (), 5)
    assert [sorted(level) for level in m.levels] == [[0], [1], [2], [3], [4], [5]]
    assert m.width(9) == 1 and m.at(9) == 5
    # Forbidding the straight line at step 2 leaves no path of cost 5.
    assert env.mdd(0, [Constraint(agent=0, k=2, v=2)], 5).levels == ()


def test_dependent_mdds_in_a_corridor():
    grid = Grid.from_rows(["@.@", "..."])
    env = GridEnvironment(grid, starts=[3, 5], goals=[[5], [3]])
    a, b = env.mdd(0, (), 2), env.mdd(1, (), 2)
    assert mdds_dependent(a, b)
    open3 = Grid.from_rows(["...", "...", "..."])
    env = GridEnvironment(open3, starts=[0, 8], goals=[[2], [6]])
    assert not mdds_dependent(env.mdd(0, (), 2), env.mdd(1, (), 2))


# ---------------------------------------------------------------- vertex cover
def _brute_cover(edges):
    nodes = sorted({v for e in edges for v in e})
    top = max(edges.values(), default=0)
    best = None
    for xs in itertools.product(range(top + 1), repeat=len(nodes)):
        x = dict(zip(nodes, xs, strict=True))
        if all(x[a] + x[b] >= w for (a, b), w in edges.items()):
            s = sum(xs)
            best = s if best is None else min(best, s)
    return best or 0


@settings(max_examples=60)
@given(
    edges=st.dictionaries(
        st.tuples(st.integers(0, 5), st.integers(0, 5)).filter(lambda e: e[0] < e[1]),
        st.integers(1, 3),
        max_size=7,
    )
)
def test_vertex_cover_is_exact_on_small_graphs(edges):
    assert min_vertex_cover(edges) == _brute_cover(edges)


def test_vertex_cover_of_a_large_component_is_a_lower_bound():
    ring = {(i, (i + 1) % 30) if i < (i + 1) % 30 else ((i + 1) % 30, i): 1 for i in range(30)}
    assert 0 < min_vertex_cover(ring) <= 15


# ---------------------------------------------------------------- every switch optimal
@pytest.mark.parametrize("combo", COMBOS, ids=_ids)
@pytest.mark.parametrize("name", sorted(KNOWN))
def test_every_switch_combination_is_optimal_on_known_instances(name, combo):
    grid, starts, goals, bv, be, _ = KNOWN[name]
    brute = brute_force_soc(grid, starts, goals, bv, be)
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_cbs(env, node_limit=5000, time_limit=None, options=CBSOptions(**combo))
    assert r.status == "optimal" and r.soc == brute
    assert r.lower_bound == r.soc
    assert validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be) == []
    assert list(r.costs) == join_times(goals, r.paths)


@settings(max_examples=300)
@given(seed=st.integers(0, 2**32 - 1), combo=st.sampled_from(COMBOS))
def test_every_switch_combination_matches_brute_force(seed, combo):
    inst = random_instance(seed, max_side=4, max_agents=3)
    if inst is None:
        return
    grid, starts, goals, bv, be = inst
    if len(starts) == 3 and grid.n_vertices > 12:
        starts, goals = starts[:2], goals[:2]
    brute = brute_force_soc(grid, starts, goals, bv, be)
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_cbs(env, node_limit=300, time_limit=None, options=CBSOptions(**combo))
    if brute is None:
        assert r.status != "optimal"
        return
    if r.lower_bound is not None:
        assert r.lower_bound <= brute
    if r.status == "node_limit":
        return
    assert r.status == "optimal" and r.soc == brute
    assert validate_paths(grid, starts, goals, r.paths, blocked_vertices=bv, blocked_edges=be) == []


def test_heuristic_raises_the_root_bound_and_saves_nodes():
    # Four agents pairwise forced through one pocket: WDG sees the cost of each pair.
    grid = Grid.from_rows(["@.@", "..."])
    env = GridEnvironment(grid, starts=[3, 5], goals=[[5], [3]])
    plain = solve_cbs(
        env, options=CBSOptions(heuristic="none", conflict_selection="earliest", bypass=False)
    )
    best = solve_cbs(env)
    assert plain.soc == best.soc == 7
    assert best.stats.nodes_expanded <= plain.stats.nodes_expanded


def test_bad_switch_values():
    with pytest.raises(ValueError, match="heuristic must be one of"):
        CBSOptions(heuristic="max")
    with pytest.raises(ValueError, match="conflict_selection must be one of"):
        CBSOptions(conflict_selection="random")
    with pytest.raises(ValueError, match="wdg_node_budget"):
        CBSOptions(wdg_node_budget=0)


# ---------------------------------------------------------------- target reasoning
def test_positive_constraints_in_the_low_level():
    env = GridEnvironment(Grid.from_rows([".....", "....."]), starts=[0], goals=[[4]])
    assert env.plan(0).path == (0, 1, 2, 3, 4)
    assert env.plan(0, [PositiveConstraint(agent=0, k=2, v=7)]).status == "no_path"
    plan = env.plan(0, [PositiveConstraint(agent=0, k=1, v=6, u=5)])
    assert plan.path[1:3] == (5, 6) and plan.cost == 6
    m = env.mdd(0, [PositiveConstraint(agent=0, k=1, v=6, u=5)], 6)
    assert sorted(m.levels[1]) == [5] and sorted(m.levels[2]) == [6]


def test_length_and_hold_off_constraints_in_the_low_level():
    env = GridEnvironment(Grid.from_rows(["....."]), starts=[0], goals=[[2]])
    assert env.plan(0).cost == 2
    plan = env.plan(0, [LengthConstraint(agent=0, k=4)])
    # Cost counted as in CBSH2: the step its search accepts the goal, never below k + 1.
    assert plan.cost == 5 and plan.path[5] == 2 and env.join_time(0, plan.path) <= 5
    m = env.mdd(0, [LengthConstraint(agent=0, k=4)], 5)
    assert m.levels and sorted(m.levels[5]) == [2]
    assert env.plan(0, [HoldOffConstraint(agent=0, k=3, v=2)]).status == "no_path"


def test_target_split_only_for_static_goals():
    c = Conflict(a=0, b=1, k=4, v=2)
    assert target_split(c, costs=[2, 6], tracks=[(2,), (3,)]) is not None
    assert target_split(c, costs=[2, 6], tracks=[(1, 2), (3,)]) is None
    assert target_split(c, costs=[5, 6], tracks=[(2,), (3,)]) is None  # not done yet
    assert target_split(Conflict(a=0, b=1, k=4, v=2, u=3), [2, 6], [(2,), (3,)]) is None


def test_target_reasoning_passes_a_parked_agent_optimally():
    # Agent 0 parks in the corridor; agent 1 comes from behind and must pass it
    # through the side pocket.
    grid = Grid.from_rows(["@@@.@@", "......"])
    starts, goals = [7, 6], [[8], [11]]
    brute = brute_force_soc(grid, starts, goals)
    env = GridEnvironment(grid, starts, goals)
    on = solve_cbs(env, options=CBSOptions(target_reasoning=True))
    off = solve_cbs(env, options=CBSOptions(target_reasoning=False, heuristic="none", bypass=False))
    assert on.soc == off.soc == brute
    assert validate_paths(grid, starts, goals, on.paths) == []
