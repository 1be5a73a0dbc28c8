import math

import numpy as np
import pytest

from filmplan import generate
from filmplan.errors import InfeasibleError
from filmplan.generate import (
    ESCAPE_SHARE,
    random_scene,
    rest_to_rest,
    shortest_route,
    start_can_escape,
)
from filmplan.grid import Grid
from filmplan.scene import parse_scene, scene_to_dict


@pytest.mark.parametrize("drones, actors, density", [(3, 2, 0.07), (2, 2, 0.05), (10, 10, 0.15)])
def test_random_scene_is_valid_and_seeded(drones, actors, density):
    a = random_scene(drones, actors, density, size=24, seed=5)
    b = random_scene(drones, actors, density, size=24, seed=5)
    assert scene_to_dict(a) == scene_to_dict(b)
    # What the generator makes passes every rule of the format.
    again = parse_scene(scene_to_dict(a), source="generated")
    assert again.drones.count == drones and len(again.actors) == actors
    assert a.grid.blocked.sum() == round(density * 24 * 24)


def test_actors_walk_free_cells_and_stay_apart():
    s = random_scene(4, 5, 0.2, size=20, seed=11)
    t = np.arange(0, 40, 0.05)
    pos = [a.positions(t) for a in s.actors]
    for p in pos:
        cells = np.floor(p / s.grid.cell_size).astype(int)
        assert not s.grid.blocked[cells[:, 1], cells[:, 0]].any()
    for i in range(len(pos)):
        for j in range(i + 1, len(pos)):
            assert np.min(np.hypot(*(pos[i] - pos[j]).T)) >= 2 * 0.3 + 1.0 - 1e-9
    for st in s.drones.starts:
        for a in s.actors:
            assert np.hypot(*(st - a.position(0.0))) >= 1.0


def test_shortest_route():
    g = Grid.from_rows(["....", ".@@.", "...."])
    r = shortest_route(g, g.vertex(0, 1), g.vertex(3, 1))
    assert len(r) == 6 and r[0] == g.vertex(0, 1) and r[-1] == g.vertex(3, 1)
    walled = Grid.from_rows([".@."])
    with pytest.raises(InfeasibleError, match="cannot be reached"):
        shortest_route(walled, 0, 2)


def test_the_route_budget_is_per_actor_so_large_casts_can_be_drawn():
    # 40 actors on 64 x 64: the 200 tries were once a budget for the whole cast, spent
    # mostly on ends too close together, and this scene could not be set up.
    s = random_scene(50, 40, 0.15, size=64, seed=0)
    assert s.drones.count == 50 and len(s.actors) == 40
    # The budget per actor changes no scene the old budget could draw (same draws).
    assert scene_to_dict(random_scene(10, 10, 0.15, size=24, seed=5)) == scene_to_dict(
        random_scene(10, 10, 0.15, size=24, seed=5, max_tries=10**6)
    )
    with pytest.raises(InfeasibleError, match="could not draw a route for actor 1 of 1"):
        random_scene(1, 1, 0.0, size=4, seed=0, max_tries=0)


def test_too_crowded_raises():
    with pytest.raises(InfeasibleError, match="too few"):
        random_scene(30, 10, 0.1, size=6, seed=0)


# --------------------------------------------------------------------------- safe starts
def test_rest_to_rest_is_the_fastest_bounded_move():
    t = np.linspace(0.0, 4.0, 4001)
    for length, vmax, amax in ((3.0, 2.0, 3.0), (0.5, 2.0, 3.0), (2.0, 2.0, 2.0)):
        s = rest_to_rest(length, vmax, amax, t)
        v = np.diff(s) / np.diff(t)
        a = np.diff(v) / np.diff(t[1:])
        assert s[0] == 0.0 and s[-1] == pytest.approx(length)
        assert np.all(v >= -1e-9) and v.max() <= vmax + 1e-6
        assert np.abs(a).max() <= amax + 1e-3
        # Until it brakes it is where full acceleration, then full speed, takes a point.
        peak = min(vmax, math.sqrt(length * amax))
        early = t <= peak / amax
        np.testing.assert_allclose(s[early], 0.5 * amax * t[early] ** 2, atol=1e-12)


def _head_on(speed: float, rows=None, start=(5.5, 1.5), actor_from=(8.5, 1.5)):
    """A drone start and an actor walking at it along -x at ``speed`` [m/s]."""
    g = Grid.from_rows(rows or ["..........", "..........", ".........."])
    times = np.linspace(0.0, 6.0, 601)
    x = np.maximum(actor_from[0] - speed * times, 0.5)
    actor_xy = np.stack([np.column_stack([x, np.full_like(x, actor_from[1])])])
    return g, np.array(start), times, actor_xy


def test_a_start_an_actor_never_nears_is_safe():
    g, xy, times, actor_xy = _head_on(2.0, start=(1.5, 0.5), actor_from=(9.5, 2.5))
    actor_xy[..., 0] = 9.5  # standing still
    assert start_can_escape(g, xy, times, actor_xy, np.array([0.3]), 0.25, 2.0, 3.0)


def test_a_drone_in_the_open_steps_aside_from_a_fast_actor():
    # 3 m ahead of an actor at 4 m/s: its grown disc (0.65 m) is on the start in 0.6 s,
    # when a drone at 3 m/s^2 is 0.5 m away; moving away and aside it gets clear.
    g, xy, times, actor_xy = _head_on(4.0)
    assert start_can_escape(g, xy, times, actor_xy, np.array([0.3]), 0.25, 2.0, 3.0)
    # With a tenth of the acceleration it cannot: every escape is run over.
    assert not start_can_escape(g, xy, times, actor_xy, np.array([0.3]), 0.25, 2.0, 0.3)


def test_a_drone_at_the_end_of_a_dead_end_corridor_cannot_escape_a_faster_actor():
    rows = ["@@@@@@@@@@", "..........", "@@@@@@@@@@"]  # a one-cell corridor along y = 1.5
    g, xy, times, actor_xy = _head_on(3.0, rows=rows, start=(1.5, 1.5), actor_from=(9.5, 1.5))
    # It can only run ahead of the actor, which is faster, into the map's end.
    assert not start_can_escape(g, xy, times, actor_xy, np.array([0.3]), 0.25, 2.0, 3.0)
    # In the open the same start has a way out sideways.
    g_open, *_ = _head_on(3.0)
    assert start_can_escape(g_open, xy, times, actor_xy, np.array([0.3]), 0.25, 2.0, 3.0)


def test_safe_starts_only_replace_the_starts_that_fail_the_escape_test():
    kw = dict(size=12, seed=784, actor_speed=2.5)
    old = random_scene(1, 3, 0.2, safe_starts=False, **kw)
    new = random_scene(1, 3, 0.2, **kw)
    d_old, d_new = scene_to_dict(old), scene_to_dict(new)
    assert d_old["map"] == d_new["map"] and d_old["actors"] == d_new["actors"]
    times = np.linspace(0.0, old.time.duration, 3001)
    actor_xy = np.stack([a.positions(times) for a in old.actors])
    radii = np.array([a.radius for a in old.actors])

    def safe(scene, xy):
        dr = scene.drones
        return start_can_escape(
            scene.grid, xy, times, actor_xy, radii, dr.radius, dr.max_speed, dr.max_accel
        )

    # The old generator put the drone in a dead-end corridor an actor runs down.
    assert not safe(old, old.drones.starts[0])
    assert safe(new, new.drones.starts[0])
    assert not np.array_equal(old.drones.starts, new.drones.starts)


def test_safe_starts_have_an_escape_at_the_shares_of_the_bounds_the_stage_flies(monkeypatch):
    kw = dict(size=12, seed=100, actor_speed=2.5)  # found by fuzzing (test_pipeline.py)
    new = random_scene(2, 3, 0.2, **kw)
    monkeypatch.setattr(generate, "ESCAPE_SHARE", (1.0, 1.0))
    full = random_scene(2, 3, 0.2, **kw)
    times = np.linspace(0.0, new.time.duration, 3001)
    actor_xy = np.stack([a.positions(times) for a in new.actors])
    radii = np.array([a.radius for a in new.actors])
    dr = new.drones
    speed, accel = ESCAPE_SHARE[0] * dr.max_speed, ESCAPE_SHARE[1] * dr.max_accel

    def safe(xy, speed, accel):
        return start_can_escape(new.grid, xy, times, actor_xy, radii, dr.radius, speed, accel)

    assert all(safe(xy, speed, accel) for xy in new.drones.starts)
    # At the full bounds the test let through a start whose one escape needs 95 % of them.
    (moved,) = [xy for xy in full.drones.starts if not any(np.all(xy == new.drones.starts, 1))]
    assert safe(moved, dr.max_speed, dr.max_accel) and not safe(moved, speed, accel)


def test_safe_starts_keep_slow_actor_scenes_and_pass_the_acceleration_through():
    for seed in range(5):
        a = random_scene(5, 5, 0.1, size=24, seed=seed, max_accel=4.0)
        b = random_scene(5, 5, 0.1, size=24, seed=seed, max_accel=4.0, safe_starts=False)
        assert scene_to_dict(a) == scene_to_dict(b)
        assert a.drones.max_accel == 4.0
    assert random_scene(2, 1, 0.0, size=10, seed=0).drones.max_accel == 3.0


def test_a_drone_in_a_dead_end_escapes_round_a_corner_into_a_side_pocket(monkeypatch):
    rows = ["@@@@@@@@@@", "@@@@......", "@@@@.@@@@@", "@@@@.@@@@@", "@@@@@@@@@@"]
    g = Grid.from_rows(rows)  # a dead end along y = 1.5, a pocket up from (4, 1)
    times = np.linspace(0.0, 8.0, 801)
    x = np.interp(times, [0.0, 5.0], [9.5, 4.5])  # an actor walks to the dead end
    actor_xy = np.column_stack([x, np.full_like(x, 1.5)])[None]
    args = (times, actor_xy, np.array([0.3]), 0.25, 2.0, 3.0)
    # No straight move gets out (the actor ends where the corridor does); the route
    # round the corner into the pocket does.
    assert start_can_escape(g, np.array([6.5, 1.5]), *args)
    monkeypatch.setattr(generate, "ESCAPE_STEPS", 0)
    assert not start_can_escape(g, np.array([6.5, 1.5]), *args)
    monkeypatch.undo()
    walled = Grid.from_rows([rows[0], rows[1], rows[0], rows[0], rows[0]])
    assert not start_can_escape(walled, np.array([6.5, 1.5]), *args)


@pytest.mark.parametrize("group", sorted(generate.GROUPS))
def test_group_scenes_walk_from_their_places_to_theirs_and_stay_apart(group):
    s = random_scene(6, 6, 0.1, size=32, seed=3, group=group)
    again = parse_scene(scene_to_dict(s), source="generated")
    assert len(again.actors) == 6 and s.name.startswith(group)
    extent = 32 * s.grid.cell_size
    t = np.arange(0, s.time.duration + s.time.horizon, 0.05)
    pos = [a.positions(t) for a in s.actors]
    for i, p in enumerate(pos):
        (start, goal) = generate.GROUPS[group][i % 2]
        # Within the pool of cells nearest each place (26 cells: under 4 m here).
        assert np.hypot(*(p[0] - np.multiply(start, extent))) < 5.0
        assert np.hypot(*(a_goal(s.actors[i]) - np.multiply(goal, extent))) < 5.0
        cells = np.floor(p / s.grid.cell_size).astype(int)
        assert not s.grid.blocked[cells[:, 1], cells[:, 0]].any()
    for i in range(len(pos)):
        for j in range(i + 1, len(pos)):
            assert np.min(np.hypot(*(pos[i] - pos[j]).T)) >= 2 * 0.3 + generate.GROUP_GAP - 1e-9
    # The two groups' starts are staggered, not all at once.
    assert len({float(a.waypoints[0, 0]) for a in s.actors}) > 1


def a_goal(actor):
    return actor.waypoints[-1, 1:]


def test_an_unknown_group_is_refused():
    with pytest.raises(ValueError, match="group must be one of"):
        random_scene(2, 2, 0.0, size=12, seed=0, group="dancing")
