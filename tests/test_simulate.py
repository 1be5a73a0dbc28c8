"""The online loop's pieces: route fallbacks, goal tracks, execution and sampling."""

import numpy as np
import pytest

from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.mapf import GridEnvironment
from filmplan.pipeline import plan
from filmplan.scene import PlannerSettings, parse_scene
from filmplan.simulate import (
    DODGE_STEPS,
    SAMPLE_DT,
    _run_down,
    _start_cells,
    evasive_route,
    run_online,
    sample,
)


def _swap_env():
    # Two agents swap ends of a corridor with one side pocket: CBS needs several nodes.
    g = Grid.from_rows([".....", "@@.@@"])
    return g, GridEnvironment(g, [0, 4], [[4], [0]])


def test_run_online_and_sample(scene_dict):
    scene = parse_scene(scene_dict)
    ex = run_online(scene)
    K = scene.time.total_steps
    assert ex.routes.shape == (2, K + 1) and len(ex.replans) == 3  # t = 0, 2, 4 of a 6 s shot
    # Consecutive cells are equal or 4-adjacent: one cell per step at most.
    for d in range(2):
        cells = [scene.grid.cell(int(v)) for v in ex.routes[d]]
        assert all(
            abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(cells, cells[1:], strict=False)
        )
    lo, hi = scene.drones.altitude
    assert ((ex.altitude >= lo - 1e-9) & (ex.altitude <= hi + 1e-9)).all()
    times, drones, actors = sample(scene, ex)
    assert times[0] == 0.0 and times[-1] == scene.time.duration
    assert np.allclose(np.diff(times), SAMPLE_DT)
    assert drones.shape == (2, times.size, 5) and actors.shape == (1, times.size, 3)
    # Speeds between samples stay within max_speed (3D, with the climb).
    v = np.linalg.norm(np.diff(drones[:, :, 1:4], axis=1), axis=2) / SAMPLE_DT
    assert v.max() <= scene.drones.max_speed + 1e-6


def test_yaw_points_at_the_filmed_actor(scene_dict):
    # Linear flight (the paper's model) turns the camera exactly at its actor.
    scene_dict["planner"] = {"trajectory": "linear"}
    scene = parse_scene(scene_dict)
    p = plan(scene)
    targets = p.execution.targets
    step = np.minimum(np.floor(p.times / scene.time.dt + 1e-9).astype(int), targets.shape[1] - 1)
    for d in range(p.drones.shape[0]):
        for k in range(p.times.size):
            a = targets[d, step[k]]
            if a < 0:
                continue
            rel = p.actors[a, k, 1:3] - p.drones[d, k, 1:3]
            if np.hypot(*rel) > 1e-9:
                assert (
                    abs(np.angle(np.exp(1j * (np.arctan2(rel[1], rel[0]) - p.drones[d, k, 4]))))
                    < 1e-5
                )


def test_evasive_route_keeps_dodge_steps_away_from_the_actors_and_the_accepted():
    # A corridor 0..6 with a side pocket above vertex 3 (vertex 10). The drone rests on 3;
    # an actor walks in from the left, over 2 at step 3 and 3 at step 4. The CBS rule
    # only asks the drone off 3 at step 4; the evasive route must be off every cell the
    # actor is on within DODGE_STEPS steps, and off the cells the accepted drones hold.
    g = Grid.from_rows([".......", "@@@.@@@"])
    passable = ~g.blocked.ravel()
    actor = {1: 0, 2: 1, 3: 2, 4: 3, 5: 4, 6: 5, 7: 6}  # step -> actor vertex
    blocked = tuple(frozenset({actor[k]}) if k in actor else frozenset() for k in range(9))
    edges = tuple(frozenset() for _ in range(9))
    occupied = [frozenset({6}) for _ in range(9)]  # an accepted drone parked on 6
    route = evasive_route(g, passable, [3], [[3] * 9], (blocked, edges), 8, 0, occupied)
    assert route is not None and route[0] == 3 and len(route) == 9
    for k in range(1, 9):
        near = {actor[j] for j in range(k - DODGE_STEPS, k + DODGE_STEPS + 1) if j in actor}
        assert route[k] not in near | occupied[k], (k, route)
        assert route[k] == route[k - 1] or route[k] in g.neighbours(route[k - 1])
    # The only place to wait is the pocket; the drone goes back to its goal at the end.
    assert 10 in route and route[-1] == 3
    # Nowhere to go (pocket blocked too, actor everywhere): no evasive route.
    passable[10] = False
    assert evasive_route(g, passable, [3], [[3] * 9], (blocked, edges), 8, 0, occupied) is None
    # Inputs the re-plan's own search could not have been built from are a defect, not
    # "no route": the environment's error surfaces.
    with pytest.raises(SceneError, match="blocked or not passable"):
        evasive_route(g, passable, [10], [[3] * 9], (blocked, edges), 8, 0, occupied)


def test_start_cells_commit_a_drone_that_cannot_stop_to_the_cell_it_flies_into():
    g = Grid.from_rows(["....", "....", "...."])  # v = j * 4 + i
    passable = np.ones(12, dtype=bool)
    xy = np.array([[0.5, 0.5], [2.5, 2.5]])
    # Drone 0 at its cell's centre at 2 m/s east (stops 0.74 m on at 2.7 m/s^2),
    # drone 1 at rest.
    vel = np.array([[2.0, 0.0], [0.0, 0.0]])
    starts, firsts, late = _start_cells(g, passable, xy, vel, 2.7, 0.27)
    assert starts == [0, 10] and firsts == [1, None] and late == [1, 10]
    # Two drones flying into the same cell cannot both be committed to it.
    xy = np.array([[0.5, 0.5], [2.5, 0.5]])
    vel = np.array([[2.0, 0.0], [-2.0, 0.0]])
    starts, firsts, late = _start_cells(g, passable, xy, vel, 2.7, 0.27)
    assert starts == [0, 2] and firsts is None and late == [1, 2]


def test_smoothed_routes_start_in_the_drones_cells_and_never_stop_a_fast_drone_dead():
    from dataclasses import replace

    from filmplan.generate import random_scene

    base = random_scene(5, 5, 0.10, size=16, seed=0)
    p = plan(replace(base, time=replace(base.time, duration=8.0)))
    g, ex, tm = p.scene.grid, p.execution, p.scene.time
    fast = 0
    for r in p.execution.replans[1:]:
        k0 = round(r.t / tm.dt)
        i = int(np.argmin(np.abs(p.times - r.t)))
        assert r.mapf.status == "optimal"
        for d in range(p.drones.shape[0]):
            x, y = p.drones[d, i, 1:3]
            assert ex.routes[d, k0] == g.vertex(*g.cell_of(x, y))
            v = (p.drones[d, i + 1, 1:3] - p.drones[d, i - 1, 1:3]) / (2 * SAMPLE_DT)
            if np.hypot(*v) > 1.5:  # cannot stop within 0.5 m at 2.7 m/s^2
                fast += 1
                assert ex.routes[d, k0 + 1] != ex.routes[d, k0]
    assert fast >= 3


def test_committed_routes_fall_back_to_the_late_starts_when_the_commitment_is_infeasible():
    from functools import partial

    from filmplan.simulate import _committed_routes

    g = Grid.from_rows(["....", "...."])
    # Drone 0 at vertex 0 is committed to vertex 1, which an actor holds at step 1.
    blocked = [frozenset(), frozenset({1}), frozenset()]
    env = GridEnvironment(g, [0], [[3]], blocked_vertices=blocked, first_moves=[1])
    late = partial(GridEnvironment, g, [4], [[3]], blocked_vertices=blocked)
    result, starts_late = _committed_routes(env, PlannerSettings(), late)
    assert starts_late and result.status == "optimal" and result.paths[0][0] == 4
    assert result.stats.low_level_calls == 2  # both searches counted
    # Without the actor the commitment holds and the own-cell routes come back.
    free = GridEnvironment(g, [0], [[3]], first_moves=[1])
    result, starts_late = _committed_routes(free, PlannerSettings(), late)
    assert not starts_late and result.paths[0][:2] == (0, 1)


def test_run_down_flags_a_route_an_actor_enters_right_after_it():
    # Step k: the cells an actor blocks (the last entry held, as the route search does).
    blocked = (frozenset(), frozenset({5}), frozenset({4}), frozenset({3}), frozenset())
    # The route waits on 3 until step 2 and leaves as the actor comes: 3 is entered by
    # the actor at step 3, one step after the route was there.
    assert _run_down([3, 3, 3, 2, 1], blocked)
    # Leaving a step earlier is not enough: DODGE_STEPS (2) steps after step 1 is 3.
    assert _run_down([3, 3, 2, 1, 0], blocked)
    # Leaving at once, it is DODGE_STEPS + 1 steps ahead of the actor everywhere.
    assert not _run_down([3, 2, 1, 0, 0], blocked)
    # Following the actor (entering its cells after it) is not being run down.
    assert not _run_down([7, 6, 5, 5, 4], blocked)


def test_the_loop_marks_drones_in_reach_of_a_faster_actor_urgent(monkeypatch):
    from pathlib import Path

    from filmplan.scene import load_scene
    from filmplan.smooth import FlightStage

    seen = []
    window = FlightStage.window

    def spy(self, *args, urgent=None, **kwargs):
        seen.append(urgent)
        return window(self, *args, urgent=urgent, **kwargs)

    monkeypatch.setattr(FlightStage, "window", spy)
    # An actor at 3.7 m/s runs at a drone (2.6 m/s) resting in its way.
    doc = {
        "format": "filmplan.scene/1",
        "name": "run-at",
        "seed": 0,
        "map": {"cell_size": 1.0, "rows": ["............"] * 7},
        "drones": {"starts": [[5.5, 3.5]], "max_speed": 2.6, "max_accel": 5.7},
        "actors": [{"id": "a1", "waypoints": [[0, 7.5, 3.5], [7.0 / 3.7, 0.5, 3.5]]}],
        "time": {"duration": 2.0},
    }
    run_online(parse_scene(doc, source="run-at"))
    assert seen == [[True]]
    # No actor faster than the drones: nothing is marked, nothing is computed.
    seen.clear()
    run_online(load_scene(Path(__file__).parent / "scenes" / "crossing.yaml"))
    assert seen and all(u is None for u in seen)
