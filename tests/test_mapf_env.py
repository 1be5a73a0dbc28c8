"""GridEnvironment: input checks, heuristic, low-level modes, conflicts and constraints."""

import numpy as np
import pytest

from filmplan.errors import SceneError
from filmplan.grid import UNREACHABLE, Grid
from filmplan.mapf import solve_cbs, validate_paths
from filmplan.mapf.env import (
    Conflict,
    Constraint,
    Environment,
    GridEnvironment,
    path_conflicts,
)

OPEN = Grid.from_rows(["....", "....", "...."])  # 4 x 3, v = j * 4 + i
WALLED = Grid.from_rows(["..@.", "..@.", "..@."])  # column 2 blocked: two parts


def test_is_an_environment():
    assert isinstance(GridEnvironment(OPEN, [0], [[1]]), Environment)


@pytest.mark.parametrize(
    ("starts", "goals", "kw", "match"),
    [
        ([0, 1], [[3]], {}, "got 2 starts but 1 goal tracks"),
        ([2], [[3]], {"grid": WALLED}, r"start of agent 0: vertex 2 \(cell \(2, 0\)\) is blocked"),
        ([0], [[6]], {"grid": WALLED}, "final goal of agent 0: vertex 6"),
        ([0], [[99]], {}, "goal track of agent 0: vertex 99 is outside the map"),
        ([0], [[]], {}, "goal track of agent 0 is empty"),
        ([0], [3], {}, "must be a track"),
        ([0, 0], [[3], [4]], {}, "agents 0 and 1 share the start vertex 0"),
        ([0, 1], [[3], [3]], {}, "agents 0 and 1 share the final goal vertex 3"),
        ([0], [[3]], {"passable": [True] * 5}, r"passable must have one entry per vertex \(12\)"),
        ([0], [[3]], {"passable": [False] + [True] * 11}, "start of agent 0: vertex 0"),
        ([0], [[3]], {"blocked_vertices": [frozenset({12})]}, r"blocked_vertices\[0\]: vertex 12"),
        ([0], [[3]], {"blocked_edges": [frozenset({(0, 1.5)})]}, "must be integers"),
    ],
)
def test_input_errors(starts, goals, kw, match):
    grid = kw.pop("grid", OPEN)
    with pytest.raises(SceneError, match=match):
        GridEnvironment(grid, starts, goals, **kw)


def test_non_adjacent_track_vertices_are_allowed():
    env = GridEnvironment(OPEN, [0], [[11, 0, 5]])  # jumps: no error, only later join
    plan = env.plan(0)
    assert plan.path[-1] == 5 and plan.cost == env.join_time(0, plan.path) == 2


def brute_heuristic(grid, track, v, k):
    """The formula of the brief, from Grid.distance_map."""
    big_t = len(track) - 1
    d = [grid.distance_map(g) for g in track]
    best = [kk - k for kk in range(k, big_t) if d[kk][v] <= kk - k]
    return min(best + [max(big_t - k, int(d[big_t][v]))])


@pytest.mark.parametrize("track", [[5], [0, 1, 2, 3], [11, 10, 6, 2, 2, 1], [3, 8, 11]])
def test_heuristic_is_the_exact_formula(track):
    env = GridEnvironment(OPEN, [0], [track])
    for k in range(len(track) + 2):
        for v in range(OPEN.n_vertices):
            assert env.heuristic(0, v, k) == brute_heuristic(OPEN, track, v, k)


def test_heuristic_unreachable_and_passable_graph():
    env = GridEnvironment(WALLED, [0], [[3]])
    assert env.heuristic(0, 0, 0) == UNREACHABLE
    passable = np.ones(12, dtype=bool)
    passable[5] = False  # cell (1, 1): the detour must go around it
    env = GridEnvironment(OPEN, [4], [[6]], passable=passable)
    assert env.heuristic(0, 4, 0) == 4
    assert sorted(env.neighbours(4)) == [0, 8]


def test_unreachable_goal_gives_no_path_fast():
    env = GridEnvironment(WALLED, [0], [[3]])
    assert env.plan(0).status == "no_path"


def test_moving_obstacle_held_forever_on_goal_gives_no_path():
    env = GridEnvironment(OPEN, [0], [[3]], blocked_vertices=[frozenset(), frozenset({3})])
    plan = env.plan(0)
    assert plan.status == "no_path" and plan.expanded < 100


def test_plan_modes():
    # An obstacle sweeps over the start at step 1 and stays there from step 3 on.
    bv = [frozenset(), frozenset({0}), frozenset(), frozenset({0})]
    env = GridEnvironment(OPEN, [0], [[3]], blocked_vertices=bv)
    assert env.plan(0).path == (0, 1, 2, 3)
    assert env.plan(0, mode="stay").status == "no_path"  # start is taken forever
    park = env.plan(0, mode="park")
    assert park.status == "found" and park.path[-1] != 0 and park.path[1] != 0
    with pytest.raises(ValueError, match="mode must be one of"):
        env.plan(0, mode="fly")


def test_stay_mode_dodges_and_returns():
    bv = [frozenset(), frozenset({0}), frozenset()]
    env = GridEnvironment(OPEN, [0], [[3]], blocked_vertices=bv)
    plan = env.plan(0, mode="stay")
    assert plan.path[0] == 0 and plan.path[1] != 0 and plan.path[-1] == 0
    assert plan.cost == 2


def test_blocked_edges_forbid_both_directions():
    # Row 0 only: 0 - 1 - 2 - 3. The edge {1, 2}, given as (2, 1), is closed for the
    # moves from steps 0, 1 and 2.
    g = Grid.from_rows(["...."])
    be = [frozenset({(2, 1)})] * 3 + [frozenset()]
    env = GridEnvironment(g, [0], [[3]], blocked_edges=be)
    plan = env.plan(0)
    assert plan.cost == 5 and plan.path == (0, 1, 1, 1, 2, 3)


def test_reserved_paths_are_held_at_their_end():
    g = Grid.from_rows(["....", "@@.@"])
    env = GridEnvironment(g, [0, 3], [[3], [0]])
    # Agent 1 ducks into the pocket (vertex 6) and leaves the corridor free; held on
    # vertex 2 forever it blocks agent 0 for good.
    assert env.plan(0, reserved=[(3, 2, 6)]).path == (0, 1, 2, 3)
    assert env.plan(0, reserved=[(3, 3, 2, 6)]).path == (0, 1, 1, 2, 3)
    assert env.plan(0, reserved=[(3, 2)]).status == "no_path"


def test_constraints():
    env = GridEnvironment(OPEN, [0], [[3]])
    assert env.plan(0).cost == 3
    assert env.plan(0, [Constraint(agent=0, k=3, v=3)]).cost == 4
    late = env.plan(0, [Constraint(agent=0, k=9, v=3)])
    assert late.cost == 10 and late.path[9] != 3
    edge = env.plan(0, [Constraint(agent=0, k=0, u=0, v=1)])
    assert edge.path == (0, 0, 1, 2, 3)


def test_conflicts_and_split():
    env = GridEnvironment(OPEN, [0, 2], [[2], [0]])
    vc = path_conflicts(0, (0, 1, 2), 1, (2, 1, 0))
    assert vc == [Conflict(a=0, b=1, k=1, v=1)]
    sw = path_conflicts(1, (2, 1), 0, (1, 2))
    assert sw == [Conflict(a=0, b=1, k=0, v=2, u=1)]
    c0, c1 = env.split(sw[0])
    assert (c0.agent, c0.u, c0.v, c0.k) == (0, 1, 2, 0)
    assert (c1.agent, c1.u, c1.v, c1.k) == (1, 2, 1, 0)
    assert env.split(vc[0]) == (Constraint(agent=0, k=1, v=1), Constraint(agent=1, k=1, v=1))


def test_conflicts_with_matches_pairwise():
    rng = np.random.default_rng(3)
    env = GridEnvironment(OPEN, [0, 1, 2, 3], [[8], [9], [10], [11]])
    for _ in range(200):
        paths = []
        for _a in range(4):
            v = int(rng.integers(12))
            p = [v]
            for _k in range(int(rng.integers(0, 7))):
                v = int(rng.choice((v, *env.neighbours(v))))
                p.append(v)
            paths.append(tuple(p))
        paths = tuple(paths)
        new = paths[1][::-1]
        got = env.conflicts_with(1, new, paths)
        want = [c for b in (0, 2, 3) for c in env.conflicts(1, new, b, paths[b])]
        assert sorted(got, key=repr) == sorted(want, key=repr)


def test_join_time():
    env = GridEnvironment(OPEN, [0], [[3, 2, 1]])
    assert env.join_time(0, (0, 1)) == 2
    assert env.join_time(0, (0, 4)) is None
    assert env.join_time(0, ()) is None


def test_a_committed_first_move_is_kept_by_the_low_level_and_by_cbs():
    # A drone at vertex 0 flying south (into 5) cannot turn east at once: its route
    # to 4 goes through 5 first, a step longer than the free one.
    g = Grid.from_rows([".....", "....."])
    free = GridEnvironment(g, [0], [[4]])
    env = GridEnvironment(g, [0], [[4]], first_moves=[5])
    assert free.plan(0).path == (0, 1, 2, 3, 4)
    path = env.plan(0).path
    assert path[:2] == (0, 5) and len(path) == 7
    r = solve_cbs(env)
    assert r.status == "optimal" and r.paths[0][1] == 5 and r.soc == 6
    # Two agents heading at each other along the row: each keeps its first move and
    # CBS routes one of them around the other.
    both = GridEnvironment(g, [0, 4], [[4], [0]], first_moves=[1, 3])
    r = solve_cbs(both)
    assert r.status == "optimal" and (r.paths[0][1], r.paths[1][1]) == (1, 3)
    assert validate_paths(g, both.starts, both.goals, r.paths) == []


def test_a_first_move_must_be_a_move_from_the_start():
    g = Grid.from_rows(["...", "..."])
    with pytest.raises(SceneError, match="first move of agent 0: vertex 2"):
        GridEnvironment(g, [0], [[5]], first_moves=[2])
    with pytest.raises(SceneError, match="1 starts but 2 first moves"):
        GridEnvironment(g, [0], [[5]], first_moves=[1, None])


def test_environments_share_move_tables_and_refuse_another_graph():
    from filmplan.mapf import MoveTables

    g = Grid.random(9, 7, 0.2, np.random.default_rng(3))
    free = [int(v) for v in g.free_vertices()]
    tables = MoveTables()
    a = GridEnvironment(g, [free[0]], [[free[-1]]], tables=tables)
    b = GridEnvironment(g, [free[1]], [[free[-1]]], tables=tables)
    assert a.distances(free[-1]) is b.distances(free[-1])
    assert a.heuristic_rows(0) is b.heuristic_rows(0)  # the same goal track
    alone = GridEnvironment(g, [free[1]], [[free[-1]]])
    assert alone.heuristic_rows(0) == b.heuristic_rows(0)
    assert alone.plan(0).path == b.plan(0).path
    with pytest.raises(SceneError, match="another graph or usable mask"):
        GridEnvironment(
            g, [free[0]], [[free[-1]]], passable=np.arange(g.n_vertices) != free[2], tables=tables
        )


def test_blocked_sets_and_lists_give_the_same_environment():
    # Sets of plain ints take a one-pass check; lists, numpy ints and bad entries the
    # per-item one: the same blocks, the same errors.
    g = Grid.from_rows(["....", "....", "...."])
    bv = [frozenset({1, 5}), frozenset({6})]
    be = [frozenset({(0, 1), (5, 6)}), frozenset({(2, 2)})]
    fast = GridEnvironment(g, [0], [[11]], blocked_vertices=bv, blocked_edges=be)
    slow = GridEnvironment(
        g,
        [0],
        [[11]],
        blocked_vertices=[sorted(b) for b in bv],
        blocked_edges=[[tuple(np.int64(x) for x in e) for e in sorted(b)] for b in be],
    )
    assert fast.plan(0).path == slow.plan(0).path
    assert fast.blocked_vertices == slow.blocked_vertices
    assert fast.blocked_edges == slow.blocked_edges
    assert (1, 0) in fast.blocked_edges[0]  # both directions
    with pytest.raises(SceneError, match="outside the map"):
        GridEnvironment(g, [0], [[11]], blocked_vertices=[frozenset({99})])
    with pytest.raises(SceneError, match="must be integers"):
        GridEnvironment(g, [0], [[11]], blocked_vertices=[frozenset({1.5})])
    with pytest.raises(SceneError, match="outside the map"):
        GridEnvironment(g, [0], [[11]], blocked_edges=[frozenset({(0, 99)})])
