"""The reach-limited coverage bound: an upper bound (never below what any drone could
film by the coverage rule) that still says no where nothing can film."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from filmplan import plan, random_scene
from filmplan.bound import assignment_bound, coverable_by, coverage_bound, reach
from filmplan.grid import Grid, wrap_angle
from filmplan.metrics import coverage_mask
from filmplan.scene import Camera, Drones, TimeSettings


def _drones(starts, max_speed=2.0, max_accel=3.0):
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    ids = tuple(f"d{i + 1}" for i in range(len(starts)))
    return Drones(ids=ids, max_speed=max_speed, max_accel=max_accel, starts=starts)


def test_reach_is_the_farthest_straight_flight_from_rest():
    v, a = 2.0, 3.0
    t = np.linspace(0.0, 5.0, 51)
    r = reach(t, v, a)
    # Integrate the bang-coast flight: accelerate at a up to v, then cruise.
    dt = 1e-4
    ts = np.arange(0.0, 5.0 + dt, dt)
    speed = np.minimum(a * ts, v)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    assert np.allclose(r, np.interp(t, ts, dist), atol=1e-6)
    assert reach(-1.0, v, a) == 0.0


def _oracle(grid, camera, drones, x, t, rng, points=400):
    """Whether one of ``points`` random points (and the centres and corners of every
    cell's quarters, each start and points on and in its reach's circle) qualifies by the
    exact rule: a free cell, in reach of a start, in range of ``x``, a clear sight line
    by the coverage rule's ``line_of_sight``."""
    s = grid.cell_size
    fine = (np.arange(4 * grid.width + 1) / 4) * s
    finey = (np.arange(4 * grid.height + 1) / 4) * s
    gx, gy = np.meshgrid(fine, finey)
    r = float(reach(t, drones.max_speed, drones.max_accel))
    ang = rng.uniform(0, 2 * np.pi, (len(drones.starts), points // 4))
    scale = np.sqrt(rng.uniform(0, 1, ang.shape))
    scale[:, ::2] = 1.0 - 1e-12  # half of them on the circle, where reach ends
    disc = drones.starts[:, None] + (r * scale)[..., None] * np.stack(
        [np.cos(ang), np.sin(ang)], axis=-1
    )
    pts = np.concatenate(
        [
            np.column_stack([gx.ravel(), gy.ravel()]),
            rng.uniform([0, 0], [grid.width * s, grid.height * s], size=(points, 2)),
            drones.starts,
            disc.reshape(-1, 2),
        ]
    )
    ok = (np.min(np.linalg.norm(pts[:, None] - drones.starts[None], axis=-1), axis=1) <= r) & (
        np.abs(np.linalg.norm(pts - x, axis=1) - 0.5 * (camera.min_range + camera.max_range))
        <= 0.5 * (camera.max_range - camera.min_range)
    )
    for p in pts[ok]:
        i, j = math.floor(p[0] / s), math.floor(p[1] / s)
        if not (0 <= i < grid.width and 0 <= j < grid.height) or grid.blocked[j, i]:
            continue
        if grid.line_of_sight(tuple(p), tuple(x)):
            return True
    return False


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    side=st.integers(3, 10),
    density=st.floats(0.0, 0.45),
    subdivision=st.integers(1, 3),
)
@example(seed=0, side=6, density=0.3, subdivision=1)
@example(seed=7, side=10, density=0.45, subdivision=2)
def test_the_bound_holds_wherever_some_point_could_film(seed, side, density, subdivision):
    rng = np.random.default_rng(seed)
    grid = Grid.random(side, int(rng.integers(3, 11)), density, rng, cell_size=1.0)
    free = grid.free_vertices()
    if len(free) == 0:
        return
    lo_r = float(rng.uniform(0.0, 2.0))
    camera = Camera(min_range=lo_r, max_range=lo_r + float(rng.uniform(0.5, 5.0)))
    starts = [np.add(grid.cell(int(v)), rng.uniform(0, 1, 2)) for v in rng.choice(free, 2)]
    drones = _drones(starts, float(rng.uniform(0.5, 3.0)), float(rng.uniform(0.5, 4.0)))
    samples = []
    for _ in range(6):
        v = int(rng.choice(free))
        samples.append([float(rng.uniform(0, 4)), *np.add(grid.cell(v), rng.uniform(0, 1, 2))])
    actors = np.array([samples])
    bound = coverage_bound(grid, camera, drones, actors, subdivision=subdivision)
    for k, (t, *x) in enumerate(samples):
        if _oracle(grid, camera, drones, np.array(x), t, rng):
            assert bound[0, k], f"sample {k} at t={t}, x={x} is coverable but bounded out"


def _best_filmed(grid, camera, drones, xs, t, rng, points=150):
    """A lower estimate of how many of the actors at ``xs`` (``(n, 2)``) the drones can
    film at once at time ``t``: per drone, sampled free points in its reach with yaws at
    each actor and at the edges of the field of view around it; the best choice of one
    (point, yaw) per drone, exhaustively."""
    s, r = grid.cell_size, float(reach(t, drones.max_speed, drones.max_accel))
    per_drone = []
    for start in drones.starts:
        ang = rng.uniform(0, 2 * np.pi, points)
        pts = start + np.sqrt(rng.uniform(0, 1, points))[:, None] * r * np.column_stack(
            [np.cos(ang), np.sin(ang)]
        )
        sets = {0}
        for p in np.concatenate([start[None], pts]):
            i, j = math.floor(p[0] / s), math.floor(p[1] / s)
            if not (0 <= i < grid.width and 0 <= j < grid.height) or grid.blocked[j, i]:
                continue
            rel = xs - p
            dist, bearing = np.hypot(*rel.T), np.arctan2(rel[:, 1], rel[:, 0])
            can = [
                camera.min_range <= dist[a] <= camera.max_range
                and grid.line_of_sight(tuple(p), tuple(xs[a]))
                for a in range(len(xs))
            ]
            for b in bearing:
                for yaw in (b, b + 0.999 * camera.half_fov, b - 0.999 * camera.half_fov):
                    off = np.abs(wrap_angle(bearing - yaw)) <= camera.half_fov
                    sets.add(sum(1 << a for a in range(len(xs)) if can[a] and off[a]))
        per_drone.append(sets)
    best = {0}
    for sets in per_drone:
        best = {b | m for b in best for m in sets}
    return max(bin(b).count("1") for b in best)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), side=st.integers(4, 10), density=st.floats(0.0, 0.35))
@example(seed=3, side=8, density=0.2)
def test_the_assignment_bound_holds_for_every_choice_of_camera_poses(seed, side, density):
    """No sampled (point, yaw) per drone films more actors at once than the assignment
    bound allows, and the bound is at most the count of coverable actors."""
    rng = np.random.default_rng(seed)
    grid = Grid.random(side, int(rng.integers(4, 11)), density, rng, cell_size=1.0)
    free = grid.free_vertices()
    if len(free) == 0:
        return
    lo_r = float(rng.uniform(0.0, 1.5))
    camera = Camera(
        min_range=lo_r,
        max_range=lo_r + float(rng.uniform(1.0, 5.0)),
        fov_deg=float(rng.uniform(30.0, 120.0)),
    )
    cells = rng.choice(free, int(rng.integers(1, 3)))
    drones = _drones([np.add(grid.cell(int(v)), rng.uniform(0, 1, 2)) for v in cells])
    # More actors than drones, in a group (several in one frame), at three times.
    n, times = int(rng.integers(3, 7)), np.sort(rng.uniform(0.0, 3.0, 3))
    centre = np.asarray(grid.cell(int(rng.choice(free))), dtype=float)
    near = [v for v in free if np.hypot(*(np.asarray(grid.cell(int(v))) - centre)) <= 3.0]
    xs = np.stack(
        [
            [np.add(grid.cell(int(v)), rng.uniform(0, 1, 2)) for v in rng.choice(near, n)]
            for _ in times
        ]
    )  # (T, n, 2)
    actors = np.stack([np.column_stack([times, xs[:, a]]) for a in range(n)])
    bound = assignment_bound(grid, camera, drones, actors, yaw_bins=int(rng.integers(1, 25)))
    count = coverage_bound(grid, camera, drones, actors).sum(axis=0)
    assert (bound <= count).all()
    for k, t in enumerate(times):
        assert _best_filmed(grid, camera, drones, xs[k], t, rng) <= bound[k], k


def test_one_drone_between_two_actors_films_one_at_a_time_but_two_side_by_side():
    g = Grid.from_rows(["." * 12] * 5)
    d = _drones([[6.0, 2.5]])
    apart = np.array([[[0.0, 2.0, 2.5]], [[0.0, 10.0, 2.5]]])
    together = np.array([[[0.0, 10.0, 2.0]], [[0.0, 10.0, 3.0]]])
    assert assignment_bound(g, Camera(), d, apart).tolist() == [1]
    assert assignment_bound(g, Camera(), d, together).tolist() == [2]


def test_an_actor_walled_in_is_not_coverable():
    grid = Grid.from_rows(
        [".......", ".@@@@@.", ".@...@.", ".@...@.", ".@...@.", ".@@@@@.", "......."]
    )
    camera = Camera(min_range=2.2, max_range=8.0)  # nothing inside the room is that far
    drones = _drones([[0.5, 0.5], [6.5, 6.5]])
    actors = np.array([[[t, 3.5, 3.5] for t in (0.0, 5.0, 50.0)]])
    assert not coverage_bound(grid, camera, drones, actors, subdivision=3).any()
    # With the room's far wall open, the gap is in sight from outside.
    open_grid = Grid.from_rows(
        [".......", ".@@@@@.", ".@...@.", ".@...@.", ".@...@.", ".@@.@@.", "......."]
    )
    assert coverage_bound(open_grid, camera, drones, actors).tolist() == [[False, True, True]]


def test_reach_limits_the_bound_exactly_along_a_row():
    # A point in range of the actor (3 m) is 16 m from the drone's start at best; the
    # bound says yes from 16 m of reach on, not before (the patch that far was counted
    # from 15.5 m on before only the points in reach were tested).
    grid = Grid.from_rows(["." * 20] * 3)
    camera = Camera(min_range=1.0, max_range=3.0)
    drones = _drones([[0.5, 1.5]], max_speed=1.0, max_accel=1.0)
    ts = [0.0, 16.4, 16.5, 30.0]  # reach 0, 15.9, 16, 29.5 m
    actors = np.array([[[t, 19.5, 1.5] for t in ts]])
    assert coverage_bound(grid, camera, drones, actors).tolist() == [[False, False, True, True]]


def test_early_in_the_shot_only_the_points_in_reach_are_tested():
    # At t = 0 the drone is at its start, 8.05 m from the actor (max_range 8): not
    # coverable, though the start's patch comes to 7.95 m. By 0.3 s (reach 0.135 m) it is.
    grid = Grid.from_rows(["." * 12] * 3)
    drones = _drones([[0.4, 1.25]], max_speed=2.0, max_accel=3.0)
    actors = np.array([[[0.0, 8.45, 1.25], [0.3, 8.45, 1.25]]])
    assert coverage_bound(grid, Camera(), drones, actors).tolist() == [[False, True]]


def test_the_bound_is_one_in_the_open_once_reach_covers_the_annulus():
    grid = Grid.from_rows(["." * 12] * 12)
    drones = _drones([[0.5, 0.5]])
    actors = np.array([[[30.0, 6.0, 6.0], [30.0, 11.5, 0.5]]])
    assert coverage_bound(grid, Camera(min_range=1.0, max_range=4.0), drones, actors).all()


def test_subdivision_must_be_positive():
    with pytest.raises(ValueError, match="subdivision"):
        coverage_bound(
            Grid.from_rows(["..."]),
            Camera(),
            _drones([[0.5, 0.5]]),
            np.zeros((1, 1, 3)),
            subdivision=0,
        )


@pytest.mark.parametrize("seed", [1, 4])
def test_every_covered_pair_of_a_plan_is_coverable(seed):
    scene = random_scene(3, 3, 0.15, size=16, seed=seed, time=TimeSettings(duration=6.0))
    p = plan(scene)
    covered = coverage_mask(scene.grid, scene.camera, p.drones, p.actors)
    bound = coverage_bound(scene.grid, scene.camera, scene.drones, p.actors)
    assert not (covered & ~bound).any()
    assert (
        covered.sum(axis=0) <= assignment_bound(scene.grid, scene.camera, scene.drones, p.actors)
    ).all()
    assert p.metrics["coverage_bound"] == pytest.approx(float(bound.mean()))
    assert p.metrics["coverage"] <= p.metrics["coverage_bound"]
    # Each drone could film, by itself, every pair it films; together the drones are the
    # coverage bound's patches, so a pair some drone could film is coverable.
    by = coverable_by(scene.grid, scene.camera, scene.drones, p.actors)
    for d in range(len(p.drones)):
        own = coverage_mask(scene.grid, scene.camera, p.drones[d : d + 1], p.actors)
        assert not (own & ~by[d]).any()
    assert not (by.any(axis=0) & ~bound).any()
    assert (by.sum(axis=0) < len(p.drones)).any()  # it tells the drones apart
