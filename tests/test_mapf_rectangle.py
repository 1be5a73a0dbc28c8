"""Rectangle reasoning (CBSH2-RTC's "R"): barrier constraints, rectangles, the split,
that no pair of paths of a node breaks both barriers of a split, and that CBS with it
stays optimal (against the joint A* of ``mapf_oracles`` and CBS without it)."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from mapf_oracles import (
    Draw,
    OracleBudget,
    _bfs,
    _grid_moves,
    actor_walk,
    brute_force_soc,
    check_cbs,
)
from test_mapf_properties import KNOWN

from filmplan.grid import Grid
from filmplan.mapf import cbs as cbs_module
from filmplan.mapf import reasoning
from filmplan.mapf.cbs import CBSOptions, solve_cbs
from filmplan.mapf.env import BarrierConstraint, GraphEnvironment, GridEnvironment, SearchStats
from filmplan.mapf.reasoning import four_connected, rectangle_split
from filmplan.mapf.validate import join_times, validate_paths

ON = CBSOptions(rectangle_reasoning=True)
OFF = CBSOptions(rectangle_reasoning=False)

# An open 8 x 8 grid. Agent a crosses it from (0, 3) to (7, 6), agent b from (3, 0) to
# (6, 7): every pair of their shortest paths meets in the rectangle (3, 3) .. (6, 6).
OPEN = Grid.from_rows(["........"] * 8)
A_START, A_GOAL = OPEN.vertex(0, 3), OPEN.vertex(7, 6)
B_START, B_GOAL = OPEN.vertex(3, 0), OPEN.vertex(6, 7)


def _cells(*ij):
    return tuple(OPEN.vertex(i, j) for i, j in ij)


# Two shortest paths that meet on (4, 4) at step 5 only (a through (3, 4), b through (4, 3)).
PATH_A = _cells(
    (0, 3), (1, 3), (1, 4), (2, 4), (3, 4), (4, 4), (5, 4), (6, 4), (7, 4), (7, 5), (7, 6)
)
PATH_B = _cells(
    (3, 0), (4, 0), (4, 1), (4, 2), (4, 3), (4, 4), (4, 5), (4, 6), (4, 7), (5, 7), (6, 7)
)


def _crossing(**kw):
    goals = kw.pop("goals", [[A_GOAL], [B_GOAL]])
    return GridEnvironment(OPEN, [A_START, B_START], goals, **kw)


def _split_of(env, paths=(PATH_A, PATH_B)):
    """The rectangle split of the first vertex conflict of ``paths`` at the root."""
    conflict = next(c for c in env.conflicts(0, paths[0], 1, paths[1]) if not c.is_edge)
    mdds = tuple(env.mdd(x, [], env.join_time(x, paths[x])) for x in (0, 1))
    return conflict, rectangle_split(env, conflict, list(paths), mdds)


# ---------------------------------------------------------------- the pair oracle
def breaks_both(env, x, cons_x, cells_x, y, cons_y, cells_y):
    """A pair of paths of agents ``x`` and ``y`` that keep their constraints (and the
    world's obstacles and first moves), do not conflict with each other up to the last
    barrier step, and are each on a cell of their barrier at its step: the last joint
    state of one, or None if there is none. Breadth-first over joint states, pruned
    where an agent can no longer reach a barrier cell in time."""
    n = env.n_vertices
    moves = _grid_moves(env.grid, [bool(m) for m in env.moves])
    ins = {x: env.search_inputs(x, cons_x), y: env.search_inputs(y, cons_y)}
    last = max(k for _, k in (*cells_x, *cells_y))
    dist = {v: _bfs(moves, v) for v, _ in (*cells_x, *cells_y)}
    bars = {x: set(cells_x), y: set(cells_y)}

    def ok(agent, u, v, k):
        inputs = ins[agent]
        s = inputs.horizon
        if min(k + 1, s) * n + v in inputs.vertex_forbidden:
            return False
        return (min(k, s) * n + u) * n + v not in inputs.edge_forbidden

    def alive(agent, v, k, hit):
        return hit or any(dist[w].get(v, 1 << 30) <= kw - k for w, kw in bars[agent])

    sx, sy = env.start(x), env.start(y)
    if sx in ins[x].vertex_forbidden or sy in ins[y].vertex_forbidden:
        return None
    first = (0, sx, sy, (sx, 0) in bars[x], (sy, 0) in bars[y])
    seen, todo = {first}, deque([first])
    while todo:
        k, u, w, hu, hw = todo.popleft()
        if hu and hw:
            return k, u, w
        if k >= last or not alive(x, u, k, hu) or not alive(y, w, k, hw):
            continue
        for u1 in moves[u]:
            if not ok(x, u, u1, k):
                continue
            for w1 in moves[w]:
                if u1 == w1 or (u1 == w and w1 == u and u != u1) or not ok(y, w, w1, k):
                    continue
                state = (k + 1, u1, w1, hu or (u1, k + 1) in bars[x], hw or (w1, k + 1) in bars[y])
                if state not in seen:
                    seen.add(state)
                    todo.append(state)
    return None


def _check_pairs(env, rect, cons=((), ())):
    bx, by = rect.barriers
    return breaks_both(env, bx.agent, list(cons[0]), bx.cells, by.agent, list(cons[1]), by.cells)


# ---------------------------------------------------------------- barrier constraints
def test_barrier_constraint_in_the_low_level_and_the_mdd():
    env = GridEnvironment(Grid.from_rows(["....."]), starts=[0], goals=[[4]])
    assert env.plan(0).cost == 4
    # Not on 2 at step 2 nor on 3 at step 3: one wait before vertex 2.
    barrier = BarrierConstraint(agent=0, cells=((2, 2), (3, 3)))
    plan = env.plan(0, [barrier])
    assert plan.cost == 5 and plan.path[2] != 2 and plan.path[3] != 3
    m = env.mdd(0, [barrier], 5)
    assert sorted(m.levels[2]) == [1] and sorted(m.levels[3]) == [2]
    assert sorted(m.levels[4]) == [3]
    # On the goal at a late step: the agent may arrive only after it.
    late = BarrierConstraint(agent=0, cells=((4, 6),))
    plan = env.plan(0, [late])
    assert plan.cost == 7 and env.join_time(0, plan.path) == 7
    assert env.search_inputs(0, [late]).horizon > 6
    # A cell before step 0 forbids nothing; an empty barrier neither.
    assert env.plan(0, [BarrierConstraint(agent=0, cells=((2, -1),))]).cost == 4
    assert env.plan(0, [BarrierConstraint(agent=0, cells=())]).cost == 4


def test_barrier_constraints_are_values():
    one = BarrierConstraint(agent=1, cells=((3, 4), (5, 6)))
    assert one == BarrierConstraint(agent=1, cells=((3, 4), (5, 6)))
    assert len({one, BarrierConstraint(agent=1, cells=((3, 4), (5, 6)))}) == 1
    stats = SearchStats.total(
        [
            SearchStats(
                nodes_expanded=1,
                nodes_generated=1,
                low_level_calls=1,
                low_level_expansions=1,
                runtime_s=0.0,
                rectangle_splits=s,
            )
            for s in (2, 3)
        ]
    )
    assert stats.rectangle_splits == 5


# ---------------------------------------------------------------- grids
class _EightConnected(GridEnvironment):
    """A grid environment whose moves include the diagonals (not 4-connected)."""

    def _graph(self, neighbours):
        g = self._grid
        w, h = g.width, g.height
        out = []
        for v in range(g.n_vertices):
            i, j = v % w, v // w
            out.append(
                tuple(
                    b * w + a
                    for b in (j - 1, j, j + 1)
                    for a in (i - 1, i, i + 1)
                    if (a, b) != (i, j) and 0 <= a < w and 0 <= b < h and not g.blocked[b, a]
                )
            )
        return out


def _as_graph(env):
    graph = [list(m[1:]) for m in env.moves]
    usable = [bool(m) for m in env.moves]
    return GraphEnvironment(graph, list(env.starts), [list(t) for t in env.goals], usable=usable)


def test_four_connected_only_on_a_grid_with_its_four_neighbours():
    env = _crossing()
    assert four_connected(env)
    assert not four_connected(_as_graph(env))
    assert not four_connected(_EightConnected(OPEN, [A_START, B_START], [[A_GOAL], [B_GOAL]]))


# ---------------------------------------------------------------- (a) the open grid
def test_rectangle_split_of_the_crossing():
    env = _crossing()
    conflict, rect = _split_of(env)
    assert (conflict.k, OPEN.cell(conflict.v)) == (5, (4, 4))
    assert rect is not None and rect.kind == 2 and rect.corners == ((3, 3), (6, 6))
    # a enters on R_s's row and gets the far column at the steps it would be there on
    # time (t + (i - 4) + (j - 4)); b enters on R_s's column and gets the far row.
    a_cells = tuple((OPEN.vertex(6, j), 3 + j) for j in range(3, 7))
    b_cells = tuple((OPEN.vertex(i, 6), 3 + i) for i in range(3, 7))
    assert rect.barriers == (
        BarrierConstraint(agent=0, cells=a_cells),
        BarrierConstraint(agent=1, cells=b_cells),
    )
    # Each barrier blocks its agent: the shortest path under it is one step longer.
    assert env.plan(0, [rect.barriers[0]]).cost == 11
    assert env.plan(1, [rect.barriers[1]]).cost == 11
    # And no pair of paths of the two breaks both without a conflict.
    assert _check_pairs(env, rect) is None


def test_the_crossing_is_optimal_in_fewer_nodes():
    env = _crossing()
    brute = brute_force_soc(OPEN, env.starts, env.goals)
    on = solve_cbs(env, time_limit=None, node_limit=10_000, options=ON)
    off = solve_cbs(env, time_limit=None, node_limit=10_000, options=OFF)
    assert brute == 21
    assert on.status == off.status == "optimal" and on.soc == off.soc == brute
    assert on.stats.rectangle_splits > 0 and off.stats.rectangle_splits == 0
    assert on.stats.nodes_expanded < off.stats.nodes_expanded
    assert validate_paths(OPEN, env.starts, env.goals, on.paths) == []
    assert list(on.costs) == join_times(env.goals, on.paths)


def test_rectangle_reasoning_is_a_switch_of_mdd_selection_only():
    env = _crossing()
    for selection in ("earliest", "lookahead"):
        opts = CBSOptions(rectangle_reasoning=True, conflict_selection=selection)
        r = solve_cbs(env, time_limit=None, node_limit=10_000, options=opts)
        assert r.status == "optimal" and r.soc == 21 and r.stats.rectangle_splits == 0
    for heuristic in ("none", "cg", "dg"):
        opts = CBSOptions(rectangle_reasoning=True, heuristic=heuristic, disjoint_splitting=False)
        r = solve_cbs(env, time_limit=None, node_limit=10_000, options=opts)
        assert r.status == "optimal" and r.soc == 21 and r.stats.rectangle_splits > 0


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_known_optima_with_rectangle_reasoning(name):
    grid, starts, goals, bv, be, _ = KNOWN[name]
    brute = brute_force_soc(grid, starts, goals, bv, be)
    env = GridEnvironment(grid, starts, goals, blocked_vertices=bv, blocked_edges=be)
    r = solve_cbs(env, node_limit=5000, time_limit=None, options=ON)
    if brute is None:
        assert r.status != "optimal"
        return
    assert r.status == "optimal" and r.soc == brute


# ---------------------------------------------------------------- (b) where it must not fire
def _solve_both(env, world=OPEN):
    brute = brute_force_soc(
        world,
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


def test_no_rectangle_with_a_moving_goal():
    # Agent a's goal slides onto (7, 6) from (7, 5): a goal track.
    env = _crossing(goals=[[OPEN.vertex(7, 5), A_GOAL], [B_GOAL]])
    assert _split_of(env)[1] is None
    assert _solve_both(env).stats.rectangle_splits == 0


def test_no_rectangle_with_an_actor_in_the_rectangle():
    # An actor stands on (5, 5) at step 0 only, then leaves the map.
    env = _crossing(blocked_vertices=[frozenset({OPEN.vertex(5, 5)}), frozenset()])
    assert _split_of(env)[1] is None
    assert _solve_both(env).stats.rectangle_splits == 0


def test_no_rectangle_with_an_actor_across_its_border():
    # A move across the rectangle's border (from (2, 5) into (3, 5)) blocked at step 0.
    edge = (OPEN.vertex(2, 5), OPEN.vertex(3, 5))
    env = _crossing(blocked_edges=[frozenset({edge}), frozenset()])
    assert _split_of(env)[1] is None
    assert _solve_both(env).stats.rectangle_splits == 0


def test_an_actor_away_from_the_rectangle_leaves_the_split_on():
    env = _crossing(blocked_vertices=[frozenset({OPEN.vertex(0, 7)}), frozenset()])
    assert _split_of(env)[1] is not None
    assert _solve_both(env).stats.rectangle_splits > 0


def test_no_rectangle_with_a_first_move():
    env = _crossing(first_moves=[OPEN.vertex(1, 3), None])
    assert _split_of(env)[1] is None
    assert _solve_both(env).stats.rectangle_splits == 0


def test_no_rectangle_on_a_graph_or_with_diagonal_moves():
    graph = _as_graph(_crossing())
    r = solve_cbs(graph, time_limit=None, node_limit=10_000, options=ON)
    assert r.status == "optimal" and r.soc == 21 and r.stats.rectangle_splits == 0
    diagonal = _EightConnected(OPEN, [A_START, B_START], [[A_GOAL], [B_GOAL]])
    brute = brute_force_soc(diagonal.moves, diagonal.starts, diagonal.goals)
    r = solve_cbs(diagonal, time_limit=None, node_limit=10_000, options=ON)
    assert r.status == "optimal" and r.soc == brute and r.stats.rectangle_splits == 0


def test_no_rectangle_head_on():
    # Opposite directions along one row meet on (3, 3) at step 3: no rectangle.
    row = _cells(*((i, 3) for i in range(7)))
    env = GridEnvironment(OPEN, [row[0], row[-1]], [[row[-1]], [row[0]]])
    conflict, rect = _split_of(env, (row, row[::-1]))
    assert OPEN.cell(conflict.v) == (3, 3) and rect is None


def test_no_rectangle_for_a_straight_crossing():
    # One agent moves along the row only, the other along the column only: they can
    # meet on (3, 3) alone, the rectangle is that cell, and the normal split is exact.
    row = _cells(*((i, 3) for i in range(8)))
    column = _cells(*((3, j) for j in range(8)))
    env = GridEnvironment(OPEN, [row[0], column[0]], [[row[-1]], [column[-1]]])
    conflict, rect = _split_of(env, (row, column))
    assert OPEN.cell(conflict.v) == (3, 3) and rect is None


# ---------------------------------------------------------------- (c) random draws
def crossing_draw(seed, moving, max_side=6, agents=(2, 3)):
    """A random draw whose agents cross the map: each starts on one edge and heads for
    the opposite one (a rectangle needs crossings), on ``3..max_side`` cells a side with
    up to 15 % obstacles; with ``moving``, goal tracks for about half the agents and an
    actor walking the map as in ``mapf_oracles.claim_draw``. None if fewer than two
    agents could be placed."""
    rng = np.random.default_rng(seed)
    w, h = (int(x) for x in rng.integers(3, max_side + 1, size=2))
    grid = Grid.random(w, h, float(rng.uniform(0.0, 0.15)), rng)
    labels = grid.components().ravel()
    free = {int(v) for v in grid.free_vertices()}
    starts: list[int] = []
    goals: list[list[int]] = []
    for _ in range(int(rng.integers(agents[0], agents[1] + 1))):
        for _try in range(20):
            if rng.random() < 0.5:
                s, g = (0, int(rng.integers(0, h))), (w - 1, int(rng.integers(0, h)))
            else:
                s, g = (int(rng.integers(0, w)), 0), (int(rng.integers(0, w)), h - 1)
            if rng.random() < 0.5:
                s, g = (w - 1 - s[0], s[1]), (w - 1 - g[0], g[1])
            sv, gv = grid.vertex(*s), grid.vertex(*g)
            if (
                sv in free
                and gv in free
                and sv != gv
                and labels[sv] == labels[gv]
                and sv not in starts
                and gv not in (t[-1] for t in goals)
            ):
                starts.append(sv)
                goals.append([gv])
                break
    if len(starts) < 2:
        return None
    bv: list[frozenset[int]] = []
    be: list[frozenset[tuple[int, int]]] = []
    if moving:
        for a, (final,) in enumerate(goals):
            if rng.random() < 0.5:
                track = [final]
                for _ in range(int(rng.integers(1, 4))):
                    track.append(int(rng.choice([track[-1], *grid.neighbours(track[-1])])))
                track.reverse()
                track[-1] = final
                goals[a] = track
        if rng.random() < 0.7:
            finals = [t[-1] for t in goals]
            v = int(rng.choice(sorted(free - set(starts))))
            bv, be = actor_walk(grid, rng, v, finals)
    return Draw(seed, grid, starts, goals, bv, be)


#: Joint states the oracle may expand on a Hypothesis draw (as test_mapf_corridor's).
DRAW_BUDGET = 10_000
#: CBS's node budget on a draw: 298 of 298 feasible random draws take at most 15 nodes;
#: seed 74822 (moving, 3 x 6, three agents; sum of costs 39) is not solved in 2,000
#: (lower bound 32), which with the weighted dependency graph's pair searches took
#: 6.5 s per option set, past the fuzz run's 10 s an example.
CBS_NODES = 500


def _check_draw(seed, moving, budget=DRAW_BUDGET, side=6, agents=3):
    """CBS with rectangle reasoning against the joint A* and CBS without it on one
    crossing draw; its rectangle splits, or None when the draw is empty or the oracle's
    budget runs out."""
    d = crossing_draw(seed, moving, max_side=side, agents=(2, agents))
    if d is None:
        return None
    try:
        brute = brute_force_soc(
            d.grid, d.starts, d.goals, d.blocked_vertices, d.blocked_edges, budget=budget
        )
    except OracleBudget:
        return None
    on = check_cbs(d, brute, ON, seed, node_limit=CBS_NODES)
    check_cbs(d, brute, OFF, seed, node_limit=CBS_NODES)
    return on.stats.rectangle_splits


#: Static crossing draws ``crossing_draw(seed, False)`` on which CBS splits a rectangle
#: (found by scanning seeds 0..2999; fixed, not drawn).
FIRING_SEEDS = (144, 187, 393, 876, 1200, 1333, 1441, 1477, 1648, 1715)


def test_rectangle_reasoning_fires_and_stays_optimal_on_fixed_draws():
    splits = [_check_draw(seed, False, budget=200_000) for seed in FIRING_SEEDS]
    assert all(splits), splits


@settings(max_examples=150)
@given(seed=st.integers(0, 2**32 - 1), moving=st.booleans())
@example(seed=144, moving=False)
@example(seed=187, moving=True)
@example(seed=74822, moving=True)  # fuzzing: 13 s at 2,000 nodes (CBS_NODES)
def test_rectangle_reasoning_matches_brute_force(seed, moving):
    _check_draw(seed, moving)


def _rectangles_of_run(env, node_limit=100):
    """Every rectangle split :func:`rectangle_split` finds for any vertex conflict of
    any node CBS (rectangle reasoning on) expands, with the two agents' constraints in
    that node: many more than CBS itself takes, from nodes deep in the tree too."""
    found = []
    plain = cbs_module._CBS.children

    def children(self, node):
        for c in node.conflicts:
            if not c.is_edge and not c.is_relation:
                mdds = (self.mdd_of(node, c.a), self.mdd_of(node, c.b))
                rect = rectangle_split(self.env, c, node.paths, mdds)
                if rect is not None:
                    cons = (list(node.constraints_of(c.a)), list(node.constraints_of(c.b)))
                    found.append((rect, cons))
        return plain(self, node)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cbs_module._CBS, "children", children)
        solve_cbs(env, time_limit=None, node_limit=node_limit, options=ON)
    return found


def _no_pair_breaks_both(seed, moving):
    """Check every rectangle of a CBS run on one crossing draw (up to 10 x 10, up to six
    agents) with the pair oracle; how many there were."""
    d = crossing_draw(seed, moving, max_side=10, agents=(2, 6))
    if d is None:
        return 0
    env = d.environment()
    found = _rectangles_of_run(env)
    for rect, cons in found:
        assert _check_pairs(env, rect, cons) is None, (seed, rect)
    return len(found)


#: Static draws of :func:`_no_pair_breaks_both` with at least four rectangles in nodes
#: below the root (64 in all, 54 below the root; found by scanning seeds 0..99; fixed).
PAIR_SEEDS = (3, 47, 81, 94)


def test_no_pair_of_paths_breaks_both_barriers_on_fixed_draws():
    assert sum(_no_pair_breaks_both(seed, False) for seed in PAIR_SEEDS) == 64


@settings(max_examples=300)
@given(seed=st.integers(0, 2**32 - 1))
def test_no_pair_of_paths_breaks_both_barriers(seed):
    # The soundness claim itself, for every pair of paths (not only optimal ones) that
    # keeps the constraints of the node the split is made in.
    _no_pair_breaks_both(seed, False)


@settings(max_examples=150)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_proof_holds_without_the_margin_on_moving_draws(seed):
    # The argument does not use the margin (static goals, no first moves, nothing
    # moving at the rectangle): with it switched off, goal tracks and actors keep it.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(reasoning, "_settled", lambda env, agents: True)
        mp.setattr(reasoning, "_calm", lambda env, box, width: True)
        _no_pair_breaks_both(seed, True)
        _check_draw(seed, True)


def _full_barrier(m, side, tau, width):
    """Every cell of the side at its step, in the MDD or not."""
    return [(j * width + i, tau((i, j))) for i, j in side if tau((i, j)) >= 0]


def _any_corner(path, m, t, c, width, forward):
    """Start and goal corners on any MDD level, with one cell or more."""
    last = len(path) - 1
    out = []
    for k in range(t, m.cost + 1) if forward else range(t, -1, -1):
        v = path[k if k < last else last]
        i, j = v % width, v // width
        if abs(i - c[0]) + abs(j - c[1]) != abs(k - t):
            break
        out.append((k, (i, j)))
    return out if len(out) <= 3 else [out[0], out[len(out) // 2], out[-1]]


#: Draws of :func:`_no_pair_breaks_both` on which each unsound variant admits a pair of
#: paths breaking both barriers (the first five found in seeds 0..999).
UNSOUND = {
    "_barrier": (_full_barrier, (314, 428, 585, 613, 623)),
    "_corners": (_any_corner, (0, 3, 11, 21, 26)),
}


@pytest.mark.parametrize("name", sorted(UNSOUND))
def test_the_pair_oracle_catches_an_unsound_split(name):
    # Step 1 of the proof needs the barrier kept to MDD states and the start corner on
    # a single-cell MDD level: with the whole border, or with any corner, pairs of paths
    # break both barriers without meeting, and the oracle finds them. A check that it can.
    variant, seeds = UNSOUND[name]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(reasoning, name, variant)
        seen = [_no_pair_breaks_both_or_witness(seed) for seed in seeds]
    assert all(seen), seen


def _no_pair_breaks_both_or_witness(seed):
    d = crossing_draw(seed, False, max_side=10, agents=(2, 6))
    env = d.environment()
    witnesses = 0
    for rect, cons in _rectangles_of_run(env):
        witnesses += _check_pairs(env, rect, cons) is not None
    return witnesses


# ---------------------------------------------------------------- (d) larger open grids
@settings(max_examples=40)
@given(seed=st.integers(0, 2**32 - 1))
@example(seed=0)
def test_on_and_off_agree_on_open_grids(seed):
    rng = np.random.default_rng(seed)
    side = int(rng.integers(6, 11))
    grid = Grid.random(side, side, float(rng.uniform(0.0, 0.1)), rng)
    free = [int(v) for v in grid.free_vertices()]
    labels = grid.components().ravel()
    big = np.bincount(labels[free]).argmax()
    free = [v for v in free if labels[v] == big]
    m = int(rng.integers(3, 8))
    if len(free) < m:
        return
    starts = [int(v) for v in rng.choice(free, size=m, replace=False)]
    goals = [[int(v)] for v in rng.choice(free, size=m, replace=False)]
    env = GridEnvironment(grid, starts, goals)
    on = solve_cbs(env, time_limit=None, node_limit=300, options=ON)
    off = solve_cbs(env, time_limit=None, node_limit=300, options=OFF)
    if on.status == off.status == "optimal":
        assert on.soc == off.soc
    for r, other in ((on, off), (off, on)):
        if r.status == "optimal" and other.lower_bound is not None:
            assert other.lower_bound <= r.soc
    if on.status == "optimal":
        assert validate_paths(grid, starts, goals, on.paths) == []
