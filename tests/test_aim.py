"""Where a camera looks: the actor that most needs it (filmplan.smooth.aim)."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from filmplan import plan, random_scene
from filmplan.grid import Grid, wrap_angle
from filmplan.metrics import coverage_mask
from filmplan.scene import Camera, PlannerSettings, TimeSettings
from filmplan.smooth.aim import (
    FRAME_SHIFT,
    GROUP_SHIFT,
    GROUP_TRIES,
    choose_targets,
    clear_frame,
    filmed,
    start_yaws,
)

K = 12


def _pick(own, can, taken=None, assigned=None, min_run=1):
    can = np.asarray(can, dtype=bool)
    n = can.shape[0]
    taken = np.zeros_like(can) if taken is None else np.asarray(taken, dtype=bool)
    assigned = np.ones(n, dtype=bool) if assigned is None else np.asarray(assigned)
    xy = np.zeros((can.shape[1], 2))
    actors = np.stack([np.full((can.shape[1], 2), float(a + 1)) for a in range(n)])
    return choose_targets(own, can, taken, assigned, xy, actors, min_run=min_run).tolist()


def test_the_own_actor_first_when_nobody_else_films_it():
    # Both in sight, the other unassigned: the own actor, which nobody else films, stays.
    assert _pick(0, [[1] * 4, [1] * 4], assigned=[True, False]) == [0] * 4


def test_an_unassigned_actor_before_another_drones_actor():
    can = [[0] * 4, [1] * 4, [1] * 4]
    assert _pick(0, can, assigned=[True, True, False]) == [2] * 4


def test_the_own_actor_filmed_by_another_drone_gives_way_to_one_nobody_films():
    can = [[1] * 4, [1] * 4]
    taken = [[1] * 4, [0] * 4]
    assert _pick(0, can, taken=taken) == [1] * 4
    # When both are filmed already, the own one.
    assert _pick(0, can, taken=[[1] * 4, [1] * 4]) == [0] * 4


def test_nothing_in_sight_keeps_the_own_actor_or_the_nearest_without_one():
    assert _pick(1, [[0] * 4, [0] * 4]) == [1] * 4
    assert _pick(-1, [[0] * 4, [0] * 4]) == [0] * 4  # actor 0 is the nearer


def test_short_looks_away_are_dropped():
    can = [[1, 0, 0, 1, 0, 0, 0, 1], [0, 1, 1, 0, 1, 1, 1, 0]]
    assert _pick(0, can, min_run=3) == [0, 0, 0, 0, 1, 1, 1, 0]
    assert _pick(0, can, min_run=1) == [0, 1, 1, 0, 1, 1, 1, 0]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_filmed_is_the_coverage_rule(seed):
    rng = np.random.default_rng(seed)
    grid = Grid.random(10, 8, 0.2, rng)
    cam = Camera(fov_deg=float(rng.uniform(30, 180)), min_range=0.5, max_range=5.0)
    n = 3
    t = np.arange(K) * 0.1
    drone = np.column_stack(
        [t, rng.uniform(0, 10, K), rng.uniform(0, 8, K), np.full(K, 3.0), rng.uniform(-4, 4, K)]
    )
    actors = np.stack(
        [np.column_stack([t, rng.uniform(0, 10, K), rng.uniform(0, 8, K)]) for _ in range(n)]
    )
    rule = coverage_mask(grid, cam, drone[None], actors)
    mine = filmed(grid, cam, drone[:, [1, 2, 4]], actors[:, :, 1:3])
    assert (rule == mine).all()


@pytest.mark.parametrize(
    ("yaw", "frame", "reaim"),
    [
        ("needed", "group", "flown"),
        ("needed", "group", "planned"),
        ("needed", "clear", "flown"),
        ("assigned", "centred", "flown"),
    ],
)
def test_plans_with_either_aim_keep_every_bound(yaw, frame, reaim):
    scene = random_scene(
        2,
        4,
        0.1,
        size=16,
        seed=2,
        time=TimeSettings(duration=8.0),
        planner=PlannerSettings(yaw=yaw, frame=frame, reaim=reaim),
    )
    p = plan(scene)
    m = p.metrics
    assert m["collisions"] == 0 and m["certificate"]["ok"]
    assert m["dynamics"]["speed_violations"] == 0 and m["dynamics"]["accel_violations"] == 0
    # The yaw rate stays within the planner's bound (the flown splines, densely).
    t = np.linspace(0.0, scene.time.duration, 801)
    rate = np.abs(np.stack([f.derivative(1)(t)[:, 3] for f in p.execution.flights]))
    assert rate.max() <= scene.planner.max_yaw_rate * 1.02


def _in_shot(cam, xy, yaw, others):
    rel = others - xy
    dist = np.hypot(rel[..., 0], rel[..., 1])
    off = np.abs(wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - yaw))
    return int(np.sum((dist >= cam.min_range) & (dist <= cam.max_range) & (off <= cam.half_fov)))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_clear_frame_leaves_no_more_drones_in_the_shot_and_keeps_the_actor_in_it(seed):
    """Against every turn of a fine sweep of [-FRAME_SHIFT, FRAME_SHIFT]: the chosen turn
    leaves no more other drones in the shot than the centred one, never turns more than
    FRAME_SHIFT (the actor stays half_fov - FRAME_SHIFT inside the frame's edge), and
    with no drone in the centred shot does not turn."""
    rng = np.random.default_rng(seed)
    cam = Camera(fov_deg=90.0, min_range=1.0, max_range=8.0)
    k = int(rng.integers(0, 5))
    xy = rng.uniform(0, 10, (K, 2))
    target = xy + rng.uniform(-6, 6, (K, 2))
    others = rng.uniform(0, 10, (k, K, 2))
    look = np.arctan2(target[:, 1] - xy[:, 1], target[:, 0] - xy[:, 0])
    turn = clear_frame(xy, look, others, cam)
    assert np.all(np.abs(turn) <= FRAME_SHIFT + 1e-12)
    for s in range(K):
        centred = _in_shot(cam, xy[s], look[s], others[:, s])
        chosen = _in_shot(cam, xy[s], look[s] + turn[s], others[:, s])
        assert chosen <= centred
        if centred == 0:
            assert turn[s] == 0.0


def _held(cam, xy, yaw, actors, want):
    off = np.abs(wrap_angle(np.arctan2(actors[:, 1] - xy[1], actors[:, 0] - xy[0]) - yaw))
    return int(np.sum(want & (off <= cam.half_fov)))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_group_frame_holds_the_most_wanted_actors_then_the_fewest_drones(seed):
    """Against a fine sweep of [-GROUP_SHIFT, GROUP_SHIFT]: the group turn holds as many
    wanted actors in the field of view as any turn of the sweep's grid of tries does
    (at least as many as the centred and the clear frame), and among the turns that do,
    no fewer drones are in the shot than it leaves; it never turns more than
    GROUP_SHIFT, and with nothing wanted it is the clear frame's turn."""
    rng = np.random.default_rng(seed)
    cam = Camera(fov_deg=90.0, min_range=1.0, max_range=8.0)
    k, n = int(rng.integers(0, 4)), int(rng.integers(1, 6))
    xy = rng.uniform(0, 10, (K, 2))
    target = xy + rng.uniform(-6, 6, (K, 2))
    others = rng.uniform(0, 10, (k, K, 2))
    actors = xy[None] + rng.uniform(-8, 8, (n, K, 2))
    want = rng.random((n, K)) < 0.6
    look = np.arctan2(target[:, 1] - xy[:, 1], target[:, 0] - xy[:, 0])
    turn = clear_frame(xy, look, others, cam, actors=actors, want=want)
    clear = clear_frame(xy, look, others, cam)
    assert np.all(np.abs(turn) <= GROUP_SHIFT + 1e-12)
    tries = np.linspace(-GROUP_SHIFT, GROUP_SHIFT, GROUP_TRIES)
    for s in range(K):
        got = _held(cam, xy[s], look[s] + turn[s], actors[:, s], want[:, s])
        best = max(_held(cam, xy[s], look[s] + t, actors[:, s], want[:, s]) for t in tries)
        assert got == best
        assert got >= _held(cam, xy[s], look[s] + clear[s], actors[:, s], want[:, s])
        drones = _in_shot(cam, xy[s], look[s] + turn[s], others[:, s])
        for t in tries:
            if _held(cam, xy[s], look[s] + t, actors[:, s], want[:, s]) == best:
                assert drones <= _in_shot(cam, xy[s], look[s] + t, others[:, s])
    nothing = clear_frame(xy, look, others, cam, actors=actors, want=np.zeros_like(want))
    assert np.array_equal(nothing, clear)


def test_a_clear_frame_lowers_the_drones_in_the_shot_and_films_no_less():
    """Two 10 x 10 scenes planned both ways: with ``frame: clear`` fewer (drone, sample)
    shots hold another drone, and coverage is not lower by more than a point."""
    base = dict(time=TimeSettings(duration=10.0))
    got = {}
    for frame in ("centred", "clear"):
        rows = []
        for seed in (0, 1):
            p = plan(
                random_scene(
                    10, 10, 0.1, size=24, seed=seed, planner=PlannerSettings(frame=frame), **base
                )
            )
            rows.append((p.metrics["drones_in_frame"], p.metrics["coverage"]))
        got[frame] = np.mean(rows, axis=0)
    assert got["clear"][0] < got["centred"][0]
    assert got["clear"][1] >= got["centred"][1] - 0.01


def _mean_coverage(drones, actors, density, seeds, **planner):
    """Mean coverage of 10 s shots of ``random_scene`` on a 32 x 32 map over ``seeds``,
    planned with ``planner`` over the defaults."""
    return np.mean(
        [
            plan(
                random_scene(
                    drones,
                    actors,
                    density,
                    size=32,
                    seed=seed,
                    time=TimeSettings(duration=10.0),
                    planner=PlannerSettings(**planner),
                )
            ).metrics["coverage"]
            for seed in seeds
        ]
    )


def test_a_group_frame_films_more_with_fewer_drones_than_actors():
    """Two 4-drone, 12-actor scenes planned with ``frame: clear`` and ``frame: group``:
    holding the actors nobody films in the frame films at least a point more (measured:
    +4.4 and +3.9 points on these two with stop 31's defaults; +2.2 and +2.1 before,
    +2.6 and +2.0 with ``reaim: planned``)."""
    got = {frame: _mean_coverage(4, 12, 0.1, (2, 3), frame=frame) for frame in ("clear", "group")}
    assert got["group"] >= got["clear"] + 0.01


def test_aiming_again_on_the_flown_positions_films_more():
    """Two 10-drone, 10-actor scenes at 15 % obstacles planned with ``reaim: planned``
    and ``reaim: flown``: choosing each camera's yaw again on its flown positions,
    against every other camera, films at least a point more (measured: +1.3 and +2.5
    points on these two, 10 s shots, with stop 31's defaults; +1.5 and +1.2 before)."""
    got = {how: _mean_coverage(10, 10, 0.15, (1, 2), reaim=how) for how in ("planned", "flown")}
    assert got["flown"] >= got["planned"] + 0.01


def _films(grid, camera, starts, yaws, actors):
    pose = np.column_stack([starts, yaws])
    return filmed(
        grid, camera, pose, np.broadcast_to(actors[:, None], (len(actors), *starts.shape))
    )


def test_before_take_off_a_camera_faces_what_it_can_film_not_its_far_actor():
    # Drone 0 is assigned the actor 12 m east of it, out of range; the actor 4 m west is
    # drone 1's, 20 m from it. Facing their own actors, only drone 1 films (actor 1, 4 m
    # west of it); from the start yaws drone 0 films actor 0 as well.
    grid = Grid.from_rows(["." * 32] * 3)
    starts = np.array([[10.0, 1.5], [26.0, 1.5]])
    actors = np.array([[6.0, 1.5], [22.0, 1.5]])
    assigned = np.array([1, 0])
    own = np.arctan2(*(actors[assigned] - starts)[:, ::-1].T)
    yaws = start_yaws(grid, Camera(), starts, actors, assigned)
    assert _films(grid, Camera(), starts, own, actors).any(axis=1).tolist() == [False, True]
    assert _films(grid, Camera(), starts, yaws, actors).any(axis=1).tolist() == [True, True]
    # Nothing in range: the cameras face their own actors.
    short = Camera(max_range=3.0)
    assert np.allclose(start_yaws(grid, short, starts, actors, assigned), own)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
@example(seed=124)  # the greedy choice alone filmed fewer here
@example(seed=387)
def test_start_yaws_film_no_fewer_actors_than_facing_the_own_ones(seed):
    rng = np.random.default_rng(seed)
    grid = Grid.random(12, 12, 0.15, rng, cell_size=1.0)
    free = grid.free_vertices()
    m, n = int(rng.integers(1, 5)), int(rng.integers(1, 7))

    def pick(k):
        cells = np.array([grid.cell(int(v)) for v in rng.choice(free, k)])
        return cells + rng.uniform(0, 1, (k, 2))

    starts, actors = pick(m), pick(n)
    assigned = rng.integers(-1, n, m)
    camera = Camera(max_range=float(rng.uniform(3.0, 10.0)))
    rel = actors[None] - starts[:, None]
    nearest = np.argmin(np.hypot(rel[..., 0], rel[..., 1]), axis=1)
    who = np.where(assigned >= 0, assigned, nearest)
    own = np.arctan2(rel[np.arange(m), who, 1], rel[np.arange(m), who, 0])
    yaws = start_yaws(grid, camera, starts, actors, assigned)
    start = _films(grid, camera, starts, yaws, actors).any(axis=1).sum()
    facing = _films(grid, camera, starts, own, actors).any(axis=1).sum()
    assert start >= facing
