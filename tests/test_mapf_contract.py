"""The search contract: every MAPF solver on a graph that is not a grid.

A hand-made graph (vertex degrees 1 to 6) as a :class:`GraphEnvironment`, with static
goals, goal tracks, moving obstacles and first moves. Every solver's answer is checked
by :func:`validate_on` against the environment's own description and by the joint
searches of ``tests/mapf_oracles.py`` (optimum, feasibility), the same claims the grid
tests make: CBS and a completed LaCAM* optimal, ECBS and EECBS within ``w``, LaCAM
complete, PIBT and prioritized planning valid when they say so.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from mapf_oracles import brute_force_soc, joint_feasible

from filmplan.mapf.cbs import CBSOptions, solve_cbs
from filmplan.mapf.ecbs import solve_ecbs, solve_eecbs
from filmplan.mapf.env import ConflictRelation, GraphEnvironment, UnsupportedError
from filmplan.mapf.lacam import solve_lacam
from filmplan.mapf.pibt import solve_pibt
from filmplan.mapf.prioritized import solve_prioritized
from filmplan.mapf.validate import join_times, validate_on

#: A hub (0, degree 6) with a triangle (0, 1, 2), a square (0, 3, 4) - (3, 8, 4), a
#: pocket (5) and three leaves (6, 7, 9).
GRAPH = [
    [1, 2, 3, 4, 5, 6],
    [0, 2, 7],
    [0, 1, 3],
    [0, 2, 4, 8],
    [0, 3, 5, 8, 9],
    [0, 4],
    [0],
    [1],
    [3, 4],
    [4],
]
W = 1.5
#: The conflict relation: leaves 7 and 9 are too close to be held together, and so are
#: the moves 1 -> 7 and 4 -> 9 (and their reverses), which share no vertex.
VERTEX_CONFLICTS = [(7, 9)]
EDGE_CONFLICTS = [
    ((1, 7), (4, 9)),
    ((7, 1), (9, 4)),
    ((1, 7), (9, 4)),
    ((7, 1), (4, 9)),
]
RELATION = ConflictRelation(vertices=VERTEX_CONFLICTS, edges=EDGE_CONFLICTS)


def test_the_graph_has_every_degree_from_1_to_6_and_is_no_grid():
    assert sorted({len(nb) for nb in GRAPH}) == [1, 2, 3, 4, 5, 6]
    env = GraphEnvironment(GRAPH, [6], [[7]])
    assert "grid" not in env.capabilities
    assert not hasattr(env, "grid")


def _instance(seed: int):
    """Starts, goal tracks, obstacles, first moves and whether the conflict relation
    holds, drawn on GRAPH."""
    rng = np.random.default_rng(seed)
    n = len(GRAPH)
    m = int(rng.integers(2, 5))
    order = rng.permutation(n)
    starts, finals = [int(v) for v in order[:m]], [int(v) for v in rng.permutation(n)[:m]]
    goals = []
    for g in finals:
        track = [g]
        if rng.random() < 0.4:  # a goal that walks: a random walk ending on g
            for _ in range(int(rng.integers(1, 4))):
                track.insert(0, int(rng.choice([track[0], *GRAPH[track[0]]])))
        goals.append(track)
    bv, be = [], []
    if rng.random() < 0.5:  # an obstacle walking a few steps, then gone
        v = int(rng.integers(n))
        for _ in range(int(rng.integers(1, 4))):
            w = int(rng.choice([v, *GRAPH[v]]))
            bv.append(frozenset({v}) - set(starts) if not bv else frozenset({v}))
            be.append(frozenset({(v, w)}))
            v = w
        bv.append(frozenset())
        be.append(frozenset())
    firsts = [int(rng.choice([s, *GRAPH[s]])) if rng.random() < 0.3 else None for s in starts]
    related = bool(rng.random() < 0.5)
    for x, y in VERTEX_CONFLICTS:  # related starts or final goals are refused
        if {x, y} <= set(starts) or {x, y} <= set(finals):
            related = False
    return starts, goals, bv, be, firsts, related


def _env(inst) -> GraphEnvironment:
    starts, goals, bv, be, firsts, related = inst
    return GraphEnvironment(
        GRAPH,
        starts,
        goals,
        blocked_vertices=bv,
        blocked_edges=be,
        first_moves=firsts,
        conflicts=RELATION if related else None,
    )


def _oracles(env: GraphEnvironment, inst):
    """The optimum by the joint A* (None: no plan), checked against the joint BFS."""
    starts, goals, bv, be, firsts, _ = inst
    args = (list(env.moves), starts, goals, bv, be)
    rel = (env.vertex_conflicts, env.edge_conflicts)
    optimum = brute_force_soc(*args, first_moves=firsts, relation=rel)
    if len(starts) <= 3:  # the BFS of 4 agents is seconds
        assert joint_feasible(*args, first_moves=firsts, relation=rel) == (optimum is not None)
    return optimum is not None, optimum


def _check(env: GraphEnvironment, r) -> None:
    assert validate_on(env, r.paths) == []
    assert list(r.costs) == join_times(env.goals, r.paths)
    assert r.soc == sum(r.costs)


@settings(max_examples=100)
@given(seed=st.integers(0, 2**32 - 1))
@example(seed=0)
# LaCAM* fixed an agent done from the start twice (its track and its first move), so
# that root could never move: it missed the optimum (8 for 7). Found by the fuzzing run.
@example(seed=262603)
def test_every_solver_keeps_its_claims_on_a_graph(seed):
    inst = _instance(seed)
    env = _env(inst)
    feasible, optimum = _oracles(env, inst)

    # CBS cannot always prove a draw infeasible: then a small budget runs out.
    budget = 2000 if feasible else 100
    cbs = solve_cbs(env, time_limit=None, node_limit=budget)
    assert cbs.status in ("optimal", "infeasible", "node_limit")
    assert (cbs.status == "optimal") == feasible
    if feasible:
        _check(env, cbs)
        assert cbs.soc == optimum

    star = solve_lacam(env, anytime=True, time_limit=None, node_limit=20_000)
    if star.status == "optimal":
        _check(env, star)
        assert star.soc == optimum
    lacam = solve_lacam(env, time_limit=None, node_limit=20_000)
    assert lacam.status == ("solved" if feasible else "infeasible")
    if feasible:
        _check(env, lacam)
        assert lacam.soc >= optimum

    for solve in (solve_ecbs, solve_eecbs):
        r = solve(env, w=W, time_limit=None, node_limit=budget)
        assert r.status in ("solved", "infeasible", "node_limit")
        assert (r.status == "solved") == feasible
        if feasible:
            _check(env, r)
            assert r.lower_bound <= optimum <= r.soc <= W * optimum

    pibt = solve_pibt(env, max_steps=100)
    if pibt.status == "solved":
        _check(env, pibt)
        assert pibt.soc >= optimum
    else:
        assert pibt.status in ("failed", "infeasible")
    safe = solve_prioritized(env, safe=True)
    if safe.status == "solved":
        _check(env, safe)
        assert safe.soc >= optimum


def test_first_moves_are_kept_by_every_solver():
    # Agent 0 from leaf 6 to leaf 9, agent 1 from 9 to 6; agent 0 must wait at step 1.
    env = GraphEnvironment(GRAPH, [6, 9], [[9], [6]], first_moves=[6, None])
    for r in (
        solve_cbs(env, time_limit=None),
        solve_ecbs(env, w=W, time_limit=None),
        solve_eecbs(env, w=W, time_limit=None),
        solve_lacam(env, time_limit=None),
        solve_lacam(env, anytime=True, time_limit=None),
        solve_pibt(env),
        solve_prioritized(env, safe=True),
    ):
        assert r.paths[0][1] == 6, r.solver
        _check(env, r)


def test_the_conflict_relation_is_kept_by_every_solver():
    # Agent 0 from 1 to leaf 7, agent 1 from leaf 9 to 8. Alone each takes its shortest
    # way (1 + 2 steps), but 1 -> 7 beside 9 -> 4 is forbidden, and agent 1 may not
    # wait on 9 while agent 0 is on 7: agent 0 waits a step (sum of costs 4).
    env = GraphEnvironment(GRAPH, [1, 9], [[7], [8]], conflicts=RELATION)
    free = GraphEnvironment(GRAPH, [1, 9], [[7], [8]])
    assert solve_cbs(free, time_limit=None).soc == 3
    for r in (
        solve_cbs(env, time_limit=None),
        solve_ecbs(env, w=W, time_limit=None),
        solve_eecbs(env, w=W, time_limit=None),
        solve_lacam(env, time_limit=None),
        solve_lacam(env, anytime=True, time_limit=None),
        solve_pibt(env, max_steps=50),
        solve_prioritized(env, safe=True),
    ):
        if r.solver in ("pibt", "prioritized") and r.status == "failed":
            continue  # incomplete; they say so
        _check(env, r)
        assert r.soc >= 4, r.solver
    assert solve_cbs(env, time_limit=None).soc == 4
    assert any("conflicting moves" in e for e in validate_on(env, [(1, 7), (9, 4, 8)]))


def test_a_solver_asked_for_a_capability_the_world_lacks_says_so():
    class Bare(GraphEnvironment):
        __slots__ = ()
        capabilities = frozenset()

    env = Bare(GRAPH, [6, 9], [[9], [6]])
    with pytest.raises(UnsupportedError, match="'mdd' capability"):
        solve_cbs(env, time_limit=None)
    r = solve_cbs(
        env, time_limit=None, options=CBSOptions(conflict_selection="earliest", heuristic="none")
    )
    assert r.status == "optimal" and validate_on(env, r.paths) == []


def test_a_graph_that_is_not_undirected_is_refused():
    from filmplan.errors import SceneError

    with pytest.raises(SceneError, match="undirected"):
        GraphEnvironment([[1], []], [0], [[1]])
    with pytest.raises(SceneError, match="starts of agents 0 and 1 .* conflict"):
        GraphEnvironment(GRAPH, [7, 9], [[0], [1]], conflicts=RELATION)
    with pytest.raises(SceneError, match="final goals of agents 0 and 1 .* conflict"):
        GraphEnvironment(GRAPH, [0, 1], [[7], [9]], conflicts=RELATION)
