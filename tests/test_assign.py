"""Tests of task assignment: tiny instances with known optima, brute force, the validator."""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from filmplan.assign import (
    Assignment,
    assign_ilp,
    assign_ring_greedy,
    assignment_problems,
    bearing_conflict,
    pair_cost,
    yaw_cliques,
)
from filmplan.errors import SceneError
from filmplan.grid import UNREACHABLE, Grid
from filmplan.scene import Actor, Drones, PlannerSettings, Scene
from filmplan.viewpoints import Viewpoint, ViewpointSet, make_viewpoints, ring_viewpoints

PLAIN = PlannerSettings(quality_weight=0.0, switch_penalty=0.0)


def vp(actor, vertex, bearing_deg=0.0, quality=1.0, covers=None):
    b = math.radians(bearing_deg)
    return Viewpoint(
        actor=actor,
        yaw=b,
        tilt=0.5,
        distance=4.0,
        vertex=vertex,
        position=(float(vertex), 0.0, 3.0),
        offset=(4 * math.cos(b), 4 * math.sin(b)),
        bearing=math.atan2(math.sin(b), math.cos(b)),
        quality=quality,
        covers=tuple(sorted(set(covers or ()) | {actor})),
    )


def vset(viewpoints, n_actors):
    viewpoints = tuple(sorted(viewpoints, key=lambda v: v.actor))
    per = tuple(sum(v.actor == a for v in viewpoints) for a in range(n_actors))
    return ViewpointSet(
        t=0.0, viewpoints=viewpoints, candidates=len(viewpoints), per_actor=per, rejected=()
    )


def line_dist(drone_cells, n=12):
    """Distances [steps] on a free 1 x n corridor: |i - j|."""
    return np.array([[abs(c - j) for j in range(n)] for c in drone_cells], dtype=np.int64)


def check(result, settings_=PLAIN):
    assert assignment_problems(result, settings_) == ()
    return result


# --------------------------------------------------------------------------- known optima
def test_two_drones_two_actors_take_the_crossing_assignment():
    # Drones at 0 and 5; actor 0's viewpoint at 3, actor 1's at 7 on a corridor. Actor 0's
    # nearest drone is drone 1 (2 steps), but the optimum crosses: 0 -> 3, 5 -> 7.
    vps = vset([vp(0, 3), vp(1, 7)], 2)
    dist = line_dist([0, 5])
    a = check(assign_ilp(vps, dist, 1.0, PLAIN))
    assert a.status == "optimal" and a.method == "ilp"
    assert a.actor == (0, 1) and a.vertices == (3, 7)
    assert a.cost == pytest.approx(5.0) and a.covered == (0, 1)
    assert a.n_variables == 4 + 2 and a.objective is not None
    # The paper's greedy, actor by actor, gives actor 0 the nearest drone: 2 + 7 = 9.
    g = check(assign_ring_greedy(vps, dist, 1.0, PLAIN))
    assert g.status == "greedy" and g.method == "ring-greedy"
    assert g.actor == (1, 0) and g.cost == pytest.approx(9.0)


def test_one_drone_two_actors_films_both_from_a_shared_viewpoint():
    # Viewpoint 1 of actor 0 also frames actor 1; it is farther, but covers both.
    vps = vset([vp(0, 2), vp(0, 8, 90, covers=(1,)), vp(1, 3)], 2)
    a = check(assign_ilp(vps, line_dist([0]), 1.0, PLAIN))
    assert a.vertices == (8,) and a.covered == (0, 1) and a.cost == pytest.approx(8.0)


def test_fewer_drones_than_actors_cover_as_many_as_possible():
    vps = vset([vp(0, 2), vp(1, 5), vp(2, 9)], 3)
    a = check(assign_ilp(vps, line_dist([0, 11]), 1.0, PLAIN))
    assert len(a.covered) == 2 and a.vertices == (2, 9)


def test_spare_drones_on_one_actor_are_yaw_separated():
    # 36 viewpoints 10 deg apart; the cheapest are clustered around bearing 0.
    vpts = [vp(0, k, 10 * k) for k in range(36)]
    dist = np.array([[min(k, 36 - k) for k in range(36)]] * 3)
    sep = PlannerSettings(quality_weight=0.0, switch_penalty=0.0, min_yaw_separation_deg=45.0)
    a = check(assign_ilp(vset(vpts, 1), dist, 1.0, sep), sep)
    assert a.n_assigned == 3
    # Unique best: bearings 0 and +-50 deg (cells 0, 5, 31), 0 + 5 + 5 steps.
    assert sorted(a.vertices) == [0, 5, 31] and a.cost == pytest.approx(10.0)
    bearings = sorted(math.degrees(v.bearing) % 360 for v in a.viewpoint)
    for x, y in itertools.combinations(bearings, 2):
        assert min(abs(x - y), 360 - abs(x - y)) >= 45 - 1e-9
    g = check(assign_ring_greedy(vset(vpts, 1), dist, 1.0, sep), sep)
    assert g.n_assigned == 3


def test_no_two_drones_share_a_cell():
    # Viewpoints of two actors on cell 5; both drones sit on it.
    vps = vset([vp(0, 5), vp(1, 5, covers=(0,)), vp(1, 9)], 2)
    dist = line_dist([5, 5])
    a = check(assign_ilp(vps, dist, 1.0, PLAIN))
    assert sorted(a.vertices) == [5, 9] and a.covered == (0, 1)
    g = check(assign_ring_greedy(vps, dist, 1.0, PLAIN))
    assert sorted(g.vertices) == [5, 9]


def test_unreachable_pairs_are_left_out():
    vps = vset([vp(0, 3), vp(1, 7)], 2)
    dist = line_dist([0, 5])
    dist[:, 7] = UNREACHABLE
    a = check(assign_ilp(vps, dist, 1.0, PLAIN))
    assert a.covered == (0,) and a.vertices.count(None) == 1
    dist[:, 3] = UNREACHABLE
    a = assign_ilp(vps, dist, 1.0, PLAIN)
    assert a.status == "no_viewpoints" and a.viewpoint == (None, None) and a.objective is None
    assert assign_ring_greedy(vps, dist, 1.0, PLAIN).status == "no_viewpoints"


def test_switch_penalty_keeps_the_previous_assignment_when_costs_tie():
    vps = vset([vp(0, 2), vp(1, 8)], 2)
    dist = np.array([[3] * 12, [3] * 12])
    pen = PlannerSettings(quality_weight=0.0, switch_penalty=3.0)
    for prev_actors in ((1, 0), (0, 1)):
        prev = Assignment(
            method="ilp",
            viewpoint=(vps.viewpoints[prev_actors[0]], vps.viewpoints[prev_actors[1]]),
            actor=prev_actors,
            covered=(0, 1),
            status="optimal",
        )
        a = check(assign_ilp(vps, dist, 1.0, pen, previous=prev), pen)
        assert a.actor == prev_actors and a.cost == pytest.approx(6.0)
        g = check(assign_ring_greedy(vps, dist, 1.0, pen, previous=prev), pen)
        assert g.actor == prev_actors
    # No penalty for a drone that was unassigned.
    prev = Assignment(
        method="ilp", viewpoint=(None, None), actor=(None, None), covered=(), status="optimal"
    )
    assert assign_ilp(vps, dist, 1.0, pen, previous=prev).cost == pytest.approx(6.0)


def test_quality_enters_the_cost():
    vps = vset([vp(0, 4, quality=0.0), vp(0, 6, 90, quality=1.0)], 1)
    s = PlannerSettings(quality_weight=2.0, switch_penalty=0.0)
    a = assign_ilp(vps, line_dist([5]), 1.0, s)
    assert a.vertices == (6,) and a.cost == pytest.approx(1.0)
    assert pair_cost(vps.viewpoints[0], 1, 2.0, s, None) == pytest.approx(4.0)
    assert pair_cost(vps.viewpoints[0], 1, 2.0, PlannerSettings(), 1) == pytest.approx(2 + 10 + 3)


def test_time_limit_is_a_status_not_an_exception():
    rng = np.random.default_rng(4)
    vpts = [
        vp(a, int(v), float(b), covers=tuple(rng.choice(6, 2)))
        for a in range(6)
        for v, b in zip(rng.choice(400, 40, replace=False), rng.uniform(0, 360, 40), strict=True)
    ]
    dist = rng.integers(0, 30, size=(8, 400))
    a = assign_ilp(vset(vpts, 6), dist, 1.0, PlannerSettings(), time_limit=1e-9)
    assert a.status in ("optimal", "user_limit", "user_limit_greedy")
    assert a.n_assigned > 0 and len(a.covered) == 6
    check(a, PlannerSettings())


def test_same_input_same_assignment():
    rng = np.random.default_rng(1)
    vpts = [
        vp(a, int(v), float(b))
        for a in range(3)
        for v, b in zip(rng.choice(50, 8, replace=False), rng.uniform(0, 360, 8), strict=True)
    ]
    dist = rng.integers(0, 20, size=(5, 50))
    first = assign_ilp(vset(vpts, 3), dist, 1.0, PlannerSettings())
    again = assign_ilp(vset(vpts, 3), dist, 1.0, PlannerSettings())
    assert replace(first, solve_time_s=0.0) == replace(again, solve_time_s=0.0)


# --------------------------------------------------------------------------- brute force
def filmed_rule(vps, dist):
    """The counting rule of assign_ilp, written again: with a drone for every targetable
    actor, a viewpoint films its own actor (and framed actors nobody can target); with
    fewer drones, every actor it frames."""
    m = dist.shape[0]
    targetable = {v.actor for v in vps.viewpoints if (dist[:, v.vertex] < UNREACHABLE).any()}

    def filmed(v):
        if m < len(targetable):
            return set(v.covers)
        return {a for a in v.covers if a == v.actor or a not in targetable}

    return filmed


def n_filmed(assignment, filmed):
    return len(set().union(*(filmed(v) for v in assignment.viewpoint if v is not None)))


def brute_force(vps, dist, cell, s, previous):
    """Best (covered, assigned, -cost) over every choice of one viewpoint or none per drone."""
    m = dist.shape[0]
    vpts = vps.viewpoints
    prev = previous.actor if previous is not None else (None,) * m
    options = [
        [None] + [i for i, v in enumerate(vpts) if dist[d, v.vertex] < UNREACHABLE]
        for d in range(m)
    ]
    filmed = filmed_rule(vps, dist)
    best = None
    for pick in itertools.product(*options):
        chosen = [i for i in pick if i is not None]
        if len({vpts[i].vertex for i in chosen}) < len(chosen):
            continue
        ok = True
        for i, j in itertools.combinations(chosen, 2):
            if vpts[i].actor == vpts[j].actor:
                gap = abs(math.degrees(vpts[i].bearing) - math.degrees(vpts[j].bearing)) % 360
                if min(gap, 360 - gap) < s.min_yaw_separation_deg:
                    ok = False
        if not ok:
            continue
        covered = {a for i in chosen for a in filmed(vpts[i])}
        cost = sum(
            pair_cost(vpts[i], dist[d, vpts[i].vertex], cell, s, prev[d])
            for d, i in enumerate(pick)
            if i is not None
        )
        key = (len(covered), len(chosen), -cost)
        if best is None or key > best:
            best = key
    return best


@settings(max_examples=60)
@given(data=st.data())
def test_ilp_matches_brute_force_on_tiny_instances(data):
    n = data.draw(st.integers(1, 3), label="actors")
    m = data.draw(st.integers(1, 3), label="drones")
    n_v = data.draw(st.integers(1, 5), label="viewpoints")
    vpts = []
    for _ in range(n_v):
        a = data.draw(st.integers(0, n - 1))
        vpts.append(
            vp(
                a,
                data.draw(st.integers(0, 3)),
                7 * data.draw(st.integers(0, 51)),  # no pair exactly at a threshold
                data.draw(st.sampled_from([0.0, 0.25, 0.5, 1.0])),
                data.draw(st.sets(st.integers(0, n - 1), max_size=n)),
            )
        )
    vps = vset(vpts, n)
    dist = np.array(
        [
            [data.draw(st.sampled_from([0, 1, 2, 3, 5, 8, UNREACHABLE])) for _ in range(4)]
            for _ in range(m)
        ],
        dtype=np.int64,
    )
    s = PlannerSettings(
        min_yaw_separation_deg=data.draw(st.sampled_from([0.0, 30.0, 44.5, 90.0])),
        quality_weight=data.draw(st.sampled_from([0.0, 2.0])),
        switch_penalty=data.draw(st.sampled_from([0.0, 3.0])),
    )
    prev = None
    if data.draw(st.booleans()):
        acts = tuple(data.draw(st.one_of(st.none(), st.integers(0, n - 1))) for _ in range(m))
        prev = Assignment(
            method="ilp", viewpoint=(None,) * m, actor=acts, covered=(), status="optimal"
        )
    cell = data.draw(st.sampled_from([0.5, 1.0]))
    a = assign_ilp(vps, dist, cell, s, previous=prev)
    best = brute_force(vps, dist, cell, s, prev)
    if a.status == "no_viewpoints":
        assert best == (0, 0, 0)
        return
    assert a.status == "optimal"
    assert assignment_problems(a, s) == ()
    filmed = filmed_rule(vps, dist)
    assert (n_filmed(a, filmed), a.n_assigned) == best[:2]
    assert a.cost == pytest.approx(-best[2], abs=1e-6)
    g = assign_ring_greedy(vps, dist, cell, s, previous=prev)
    assert assignment_problems(g, s) == ()
    assert (n_filmed(g, filmed), g.n_assigned, -g.cost) <= (best[0], best[1], -best[2] + 1e-6)


def test_a_fractional_relaxation_goes_on_to_the_integer_program(monkeypatch):
    # Two drones, four actors, one actor's viewpoints framing the others (found by a
    # random search): the relaxation's optimum is fractional, so assign_ilp must solve
    # the integer program, and its answer is the brute-force optimum.
    import filmplan.assign as assign

    calls = []
    solve = assign._solve_program

    def recorded(*args, integer, **kwargs):
        out = solve(*args, integer=integer, **kwargs)
        calls.append((integer, out.integral))
        return out

    monkeypatch.setattr(assign, "_solve_program", recorded)
    vps = vset(
        [vp(3, 0, 133.0, 1.0, [2]), vp(3, 1, 28.0, 0.25, [1, 2, 3])]
        + [vp(3, 2, 350.0, 1.0, []), vp(3, 0, 49.0, 1.0, [0, 1, 3])],
        4,
    )
    dist = np.array([[8, 8, 5, 2, 2, 8], [2, 8, 8, 0, 3, 2]], dtype=np.int64)
    s = PlannerSettings(min_yaw_separation_deg=30.0, quality_weight=0.0, switch_penalty=0.0)
    a = assign_ilp(vps, dist, 1.0, s)
    assert calls == [(False, False), (True, True)]
    best = brute_force(vps, dist, 1.0, s, None)
    assert (n_filmed(a, filmed_rule(vps, dist)), a.n_assigned, -a.cost) == pytest.approx(best)


# --------------------------------------------------------------------------- yaw cliques
@settings(max_examples=200)
@given(
    degrees=st.lists(st.integers(0, 71).map(lambda k: 5 * k + 1), min_size=1, max_size=7),
    sep_deg=st.sampled_from([0.0, 12.0, 33.0, 47.0, 90.0, 133.0, 180.0]),
)
def test_yaw_cliques_are_exactly_pairwise_separation(degrees, sep_deg):
    bearings = [math.radians(d) for d in degrees]
    sep = math.radians(sep_deg)
    cliques = yaw_cliques(bearings, sep)
    for size in range(len(bearings) + 1):
        for subset in itertools.combinations(range(len(bearings)), size):
            pairwise = all(
                min(abs(degrees[i] - degrees[j]) % 360, 360 - abs(degrees[i] - degrees[j]) % 360)
                >= sep_deg
                for i, j in itertools.combinations(subset, 2)
            )
            by_cliques = all(len(c.intersection(subset)) <= 1 for c in cliques)
            assert pairwise == by_cliques, (subset, cliques)


def test_bearing_conflict_is_circular():
    assert bearing_conflict(math.radians(350), math.radians(10), math.radians(45))
    assert not bearing_conflict(math.radians(350), math.radians(40), math.radians(45))
    assert not bearing_conflict(0.0, math.pi, math.pi)


# --------------------------------------------------------------------------- validator
def test_validator_finds_hand_made_faults():
    v0, v1 = vp(0, 5, 0), vp(0, 5, 20)
    both = Assignment(method="ilp", viewpoint=(v0, v1), actor=(0, 0), covered=(0,), status="x")
    problems = assignment_problems(both, PlannerSettings(min_yaw_separation_deg=45))
    assert any("share vertex 5" in p for p in problems)
    assert any("20.0 deg apart, below 45 deg" in p for p in problems)
    wrong_actor = replace(both, viewpoint=(v0, None), actor=(1, None))
    assert any("does not match" in p for p in assignment_problems(wrong_actor, PLAIN))
    wrong_cover = replace(both, viewpoint=(v0, None), actor=(0, None), covered=(0, 1))
    assert any("not the union of covers" in p for p in assignment_problems(wrong_cover, PLAIN))
    good = replace(both, viewpoint=(v0, vp(0, 6, 90)), actor=(0, 0))
    assert assignment_problems(good, PlannerSettings(min_yaw_separation_deg=45)) == ()


# --------------------------------------------------------------------------- input checks
def test_bad_inputs_raise_with_a_message():
    vps = vset([vp(0, 3)], 1)
    with pytest.raises(
        SceneError, match=r"drone_dist must be a 2D array \(drones, vertices\), got shape \(12,\)"
    ):
        assign_ilp(vps, np.zeros(12, dtype=int), 1.0, PLAIN)
    with pytest.raises(
        SceneError, match="drone_dist has 2 vertex columns but a viewpoint lies on vertex 3"
    ):
        assign_ilp(vps, np.zeros((1, 2), dtype=int), 1.0, PLAIN)
    prev = Assignment(
        method="ilp", viewpoint=(None, None), actor=(None, None), covered=(), status="optimal"
    )
    with pytest.raises(SceneError, match="previous assignment has 2 drones, drone_dist has 1 rows"):
        assign_ring_greedy(vps, line_dist([0]), 1.0, PLAIN, previous=prev)
    with pytest.raises(SceneError, match="cell_size must be positive, got 0"):
        assign_ilp(vps, line_dist([0]), 0, PLAIN)


# --------------------------------------------------------------------------- end to end
def _random_scene(seed, n_actors, n_drones, size=20):
    rng = np.random.default_rng(seed)
    grid = Grid.random(size, size, 0.10, rng)
    comp = grid.components()
    big = np.bincount(comp[comp >= 0]).argmax()
    cells = rng.choice(np.flatnonzero(comp == big), n_actors + n_drones, replace=False)
    actors = tuple(
        Actor(id=f"a{k}", waypoints=[[0.0, *grid.center(int(v))]])
        for k, v in enumerate(cells[:n_actors])
    )
    starts = [grid.center(int(v)) for v in cells[n_actors:]]
    scene = Scene(
        name="r",
        grid=grid,
        actors=actors,
        drones=Drones(ids=tuple(f"d{k}" for k in range(n_drones)), starts=starts),
    )
    dist = np.stack([grid.distance_map(int(v)) for v in cells[n_actors:]])
    xy = np.array([a.position(0.0) for a in actors])
    return scene, xy, grid.clear_of_obstacles(scene.drones.radius), dist


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lattice_viewpoints_cover_every_coverable_actor(seed):
    scene, xy, ok, dist = _random_scene(seed, 3, 5)
    vps = make_viewpoints(scene, 0.0, xy, ok)
    a = check(assign_ilp(vps, dist, 1.0, scene.planner), scene.planner)
    reachable = {
        x for v in vps.viewpoints if (dist[:, v.vertex] < UNREACHABLE).any() for x in v.covers
    }
    assert a.status == "optimal" and set(a.covered) == reachable and a.n_assigned == 5
    ring = ring_viewpoints(scene, 0.0, xy, ok)
    g = check(assign_ring_greedy(ring, dist, 1.0, scene.planner), scene.planner)
    assert g.status == "greedy"


def test_highs_prints_nothing():
    # HiGHS prints its banner once per process, so a fresh interpreter is needed.
    code = (
        "import numpy as np\n"
        "from filmplan.assign import assign_ilp\n"
        "from filmplan.scene import PlannerSettings\n"
        "from filmplan.viewpoints import Viewpoint, ViewpointSet\n"
        "v = Viewpoint(actor=0, yaw=0.0, tilt=0.5, distance=4.0, vertex=1,\n"
        "              position=(1.5, 0.5, 3.0), offset=(4.0, 0.0), bearing=0.0,\n"
        "              quality=1.0, covers=(0,))\n"
        "vps = ViewpointSet(t=0.0, viewpoints=(v,), candidates=1, per_actor=(1,), rejected=())\n"
        "a = assign_ilp(vps, np.array([[1, 0, 1]]), 1.0, PlannerSettings())\n"
        "assert a.status == 'optimal', a.status\n"
    )
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    out = subprocess.run(
        [sys.executable, "-W", "error", "-c", code],
        capture_output=True,
        text=True,
        cwd=root,
        env=env,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and out.stderr == ""


# --------------------------------------------------------------------------- moving views
def _walk_reach(grid, start, cells, steps):
    """The earliest step ``j <= steps`` at which a drone moving at most one cell a step
    (waiting allowed) from ``start`` can stand on ``cells[j]``, by growing the set of
    cells it can be on step by step (None: not within ``steps``)."""
    can = {start}
    for j in range(steps + 1):
        if cells[j] in can:
            return j
        can |= {w for v in can for w in grid.neighbours(v)}
    return None


@settings(max_examples=60, deadline=None)
@given(
    rows=st.lists(st.text("..@", min_size=7, max_size=7), min_size=5, max_size=5),
    start=st.integers(0, 34),
    point=st.tuples(st.floats(0.0, 7.0), st.floats(0.0, 5.0)),
    velocity=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
    offset=st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
)
def test_intercept_steps_is_the_earliest_step_a_drone_can_join_the_moving_view(
    rows, start, point, velocity, offset
):
    """``intercept_steps`` against an independent space-time reachability: the set of
    cells a drone can stand on grows by one move a step; the first step whose viewpoint
    point lies in that set is the intercept (beyond the horizon: the formula's value,
    past the horizon)."""
    from filmplan.assign import intercept_steps

    g = Grid.from_rows(rows)
    h = 8
    if g.blocked.flat[start]:
        start = int(np.flatnonzero(~g.blocked.ravel())[0]) if (~g.blocked).any() else None
    if start is None:
        return
    track = np.array(point) + np.outer(np.arange(h + 1) * 0.5, velocity)
    own = g.vertex_of(*(track[0] + offset))
    if own is None or g.blocked.flat[own]:
        return
    centre = np.array(g.center(own))
    view = replace(vp(0, own), offset=tuple(centre - track[0]))
    dist = g.distance_maps([start])
    got = int(intercept_steps(g, [view], track[None], dist)[0, 0])
    points = track + (centre - track[0])
    cells = [g.vertex_of(*q) for q in points]
    walk = _walk_reach(
        g, start, [c if c is not None and not g.blocked.flat[c] else -1 for c in cells], h
    )
    if walk is not None:
        assert got == walk
    else:
        assert got > h


def test_the_view_caught_first_is_taken_not_the_one_nearest_now():
    """On an open corridor an actor walks past a drone towards +x at 1 m/s. The view 3 m
    ahead of the actor is nearer now (2 steps against 3) but runs away; the one 2 m
    behind it comes to the drone. With the time to catch the moving viewpoint as the
    cost the drone takes the view behind; with the distance at planning time, the one
    ahead."""
    from filmplan.assign import intercept_steps

    g = Grid.from_rows(["." * 24])
    track = np.array([[[9.5 + 0.5 * k, 0.5] for k in range(21)]])
    behind = replace(vp(0, 7, bearing_deg=180.0), offset=(-2.0, 0.0))  # x = 7.5 + 0.5 k
    ahead = replace(vp(0, 12, bearing_deg=0.0), offset=(3.0, 0.0))  # x = 12.5 + 0.5 k
    views = vset([behind, ahead], 1)
    dist = g.distance_maps([10])
    reach = intercept_steps(g, views.viewpoints, track, dist)
    assert dist[0, [7, 12]].tolist() == [3, 2]
    # behind: cell 8 at step 2 (x = 8.5); ahead: cell 14 at step 4 (x = 14.5).
    assert reach.tolist() == [[2, 4]]
    assert assign_ilp(views, dist, 1.0, PLAIN, reach=reach).viewpoint[0] is behind
    assert assign_ilp(views, dist, 1.0, PLAIN).viewpoint[0] is ahead


@settings(max_examples=80, deadline=None)
@given(
    window=st.lists(st.booleans(), min_size=0, max_size=10),
    reach=st.lists(st.integers(0, 14) | st.just(UNREACHABLE), min_size=1, max_size=4),
)
def test_missed_steps_counts_the_steps_before_the_catch_and_after_it_where_the_view_fails(
    window, reach
):
    """Step by step: a step ``j`` of the horizon is missed when the drone is not there
    yet (``j < reach``) or the carried view fails there (``window[j - 1]``)."""
    from filmplan.assign import missed_steps

    view = replace(vp(0, 0), window=tuple(window))
    got = missed_steps([view], np.array(reach)[:, None])[:, 0].tolist()
    h = len(window)
    for r, g in zip(reach, got, strict=True):
        if r >= UNREACHABLE:
            assert g == UNREACHABLE
        elif r > h:
            assert g == r
        else:
            assert g == sum(j < r or (j >= 1 and not window[j - 1]) for j in range(h + 1))


def test_reach_of_the_wrong_shape_is_refused():
    views = vset([vp(0, 1)], 1)
    with pytest.raises(SceneError, match=r"reach must have shape \(drones, viewpoints\)"):
        assign_ilp(views, line_dist([0]), 1.0, PLAIN, reach=np.zeros((2, 1)))
