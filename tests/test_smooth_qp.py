"""Tests of the OSQP smoothing stage and its safe corridors (issue 4, items 1-2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from filmplan.errors import FilmplanError, SceneError
from filmplan.grid import Grid
from filmplan.smooth import safe_boxes, smooth_route
from filmplan.smooth.corridors import NoFreeBox, free_box

KW = dict(z=3.0, max_speed=3.0, max_accel=6.0, altitude=(2.0, 6.0), radius=0.2)


def _route(g: Grid, cells: list[tuple[int, int]]) -> list[int]:
    return [g.vertex(i, j) for i, j in cells]


def _fd(spline, rate: float = 100.0):
    """Speed and acceleration norms by finite differences of 100 Hz samples."""
    t = np.arange(0.0, spline.t1 + 1e-12, 1.0 / rate)
    p = spline(t)[:, :3]
    v = np.diff(p, axis=0) * rate
    a = np.diff(v, axis=0) * rate
    return t, p, np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)


# ------------------------------------------------------------------ corridors
def test_boxes_free_and_hold_both_centres():
    g = Grid.from_rows(["....@", ".@...", "....."])
    route = _route(g, [(0, 0), (1, 0), (2, 0), (2, 1), (3, 1), (3, 1), (3, 2)])
    boxes = safe_boxes(g, route, radius=0.2)
    assert len(boxes) == len(route) - 1
    for k, (lo, hi) in enumerate(boxes):
        for v in route[k : k + 2]:
            c = np.array(g.center(v))
            assert np.all(lo <= c) and np.all(c <= hi)
        # Every cell the box grown by the radius touches is free.
        i0, j0 = math.floor(lo[0] - 0.2 + 1e-9), math.floor(lo[1] - 0.2 + 1e-9)
        i1, j1 = math.ceil(hi[0] + 0.2 - 1e-9) - 1, math.ceil(hi[1] + 0.2 - 1e-9) - 1
        assert not g.blocked[j0 : j1 + 1, i0 : i1 + 1].any()


def test_boxes_reject_bad_input():
    g = Grid.from_rows(["...", ".@."])
    with pytest.raises(SceneError, match="radius must be in"):
        safe_boxes(g, [0, 1], radius=0.5)
    with pytest.raises(SceneError, match="not a 4-connected move"):
        safe_boxes(g, [0, 2], radius=0.1)
    with pytest.raises(SceneError, match="blocked cell"):
        safe_boxes(g, [1, 4], radius=0.1)


def test_free_box_without_a_free_box_is_an_answer_not_an_input_error():
    g = Grid.from_rows(["...", ".@."])  # v = j * 3 + i; cell (1, 1) blocked
    lo, hi = free_box(g, {0, 1}, 0.1)
    assert lo.tolist() == pytest.approx([0.1, 0.1]) and hi.tolist() == pytest.approx([2.9, 0.9])
    # Cells 3 and 1: their bounding box holds the blocked cell (1, 1).
    with pytest.raises(NoFreeBox, match="blocked cell") as info:
        free_box(g, {3, 1}, 0.1)
    # Not a FilmplanError: the command line would report it as bad input (exit 2).
    assert not isinstance(info.value, FilmplanError)


# ------------------------------------------------------------------ QP
def test_single_segment_is_the_min_jerk_quintic():
    g = Grid.from_rows(["..", ".."])
    dt = 2.0
    res = smooth_route(g, [0, 1], dt, **KW)
    assert res.status == "solved"
    t = np.linspace(0.0, dt, 201)
    s = t / dt
    x_ref = 0.5 + 1.0 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    p = res.spline(t)
    np.testing.assert_allclose(p[:, 0], x_ref, atol=1e-4)
    np.testing.assert_allclose(p[:, 1], 0.5, atol=1e-6)
    np.testing.assert_allclose(p[:, 2], 3.0, atol=1e-6)
    # Known optimum: int jerk^2 = 720 L^2 / T^5.
    assert res.objective == pytest.approx(720.0 / dt**5, rel=1e-4)


def test_symmetric_route_is_symmetric_and_c2():
    g = Grid.from_rows(["....."])
    route = list(range(5))
    res = smooth_route(g, route, 1.0, **KW)
    assert res.solved
    sp = res.spline
    for order in (0, 1, 2):
        assert sp.continuity_error(order) < 1e-6
    t = np.linspace(0.0, 4.0, 81)
    # Rest-to-rest along a line: x(t) - 2.5 is odd about t = 2.
    np.testing.assert_allclose(sp(t)[:, 0] - 2.5, -(sp(4.0 - t)[:, 0] - 2.5), atol=1e-5)


def test_waypoints_at_their_times_and_yaw_axis():
    g = Grid.from_rows(["....", "....", "...."])
    route = _route(g, [(0, 0), (1, 0), (1, 1), (1, 1), (2, 1), (2, 2), (3, 2)])
    yaw = np.linspace(3.0, 3.6, len(route))
    yaw[-1] -= 2 * math.pi  # a wrap that must be unwrapped
    res = smooth_route(g, route, 1.0, yaw=yaw, **KW)
    assert res.solved and res.spline.dims == 4
    got = res.spline(np.arange(len(route)) * 1.0)
    want = np.array([g.center(v) for v in route])
    np.testing.assert_allclose(got[:, :2], want, atol=1e-6)
    np.testing.assert_allclose(got[:, 3], np.unwrap(yaw), atol=1e-6)
    assert res.spline.continuity_error(2) < 1e-6


def test_waypoint_tolerance_is_a_box():
    g = Grid.from_rows(["....", "....", "...."])
    route = _route(g, [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)])
    exact = smooth_route(g, route, 1.0, **KW)
    loose = smooth_route(g, route, 1.0, waypoint_tol=0.2, **KW)
    assert loose.solved and loose.objective < exact.objective
    got = loose.spline(np.arange(len(route)) * 1.0)[:, :2]
    want = np.array([g.center(v) for v in route])
    assert np.all(np.abs(got - want) <= 0.2 + 1e-4)  # OSQP eps_abs


@pytest.mark.parametrize("polygon", ["octagon", "box"])
def test_speed_and_accel_bounds_hold_under_finite_differences(polygon):
    g = Grid.from_rows(["......", "......", "......"])
    route = _route(g, [(0, 0), (1, 0), (2, 0), (2, 1), (3, 1), (4, 1), (4, 2), (5, 2)])
    vmax, amax = 2.5, 5.0
    res = smooth_route(
        g,
        route,
        1.0,
        z=3.0,
        max_speed=vmax,
        max_accel=amax,
        altitude=(2.0, 6.0),
        radius=0.2,
        samples=8,
        speed_polygon=polygon,
    )
    assert res.solved
    _, _, speed, accel = _fd(res.spline)
    assert speed.max() <= vmax * 1.02
    assert accel.max() <= amax * 1.02
    # A bound that actually binds: tighter speed, still solved, still respected.
    tight = smooth_route(
        g,
        route,
        1.0,
        z=3.0,
        max_speed=2.0,
        max_accel=amax,
        altitude=(2.0, 6.0),
        radius=0.2,
        samples=8,
        speed_polygon=polygon,
    )
    assert tight.solved
    _, _, speed, _ = _fd(tight.spline)
    assert speed.max() <= 2.0 * 1.02


def test_corridor_keeps_a_corner_inside_free_cells():
    # An L around a blocked cell: the unconstrained min-jerk curve cuts the corner.
    g = Grid.from_rows(["...", "@@.", "@@.", "@@."])
    route = _route(g, [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3)])
    res = smooth_route(
        g,
        route,
        1.0,
        z=3.0,
        max_speed=4.0,
        max_accel=8.0,
        altitude=(2.0, 6.0),
        radius=0.2,
        samples=8,
    )
    assert res.solved
    _, p, _, _ = _fd(res.spline)
    for x, y in p[:, :2]:
        assert g.is_free(*g.cell_of(x, y)), (x, y)
    # With a huge radius-free corridor the same route would cut into (1, 1):
    # the sampled points stay at least ~radius away from blocked cells.
    near = p[(p[:, 0] < 2.0) & (p[:, 1] > 0.8)]
    assert near.size == 0 or near[:, 1].max() <= 1.0 - 0.2 + 0.02


def test_altitude_track_and_band():
    g = Grid.from_rows(["...."])
    z = [2.5, 3.0, 4.0, 4.0]
    res = smooth_route(
        g,
        [0, 1, 2, 3],
        1.0,
        z=z,
        max_speed=3.0,
        max_accel=6.0,
        altitude=(2.0, 4.2),
        radius=0.2,
        samples=8,
    )
    assert res.solved
    np.testing.assert_allclose(res.spline(np.arange(4.0))[:, 2], z, atol=1e-6)
    zs = res.spline(np.linspace(0, 3, 301))[:, 2]
    assert zs.max() <= 4.2 + 0.02 and zs.min() >= 2.0 - 0.02
    with pytest.raises(SceneError, match="altitude band"):
        smooth_route(
            g,
            [0, 1, 2, 3],
            1.0,
            z=7.0,
            max_speed=3.0,
            max_accel=6.0,
            altitude=(2.0, 6.0),
            radius=0.2,
        )


def test_infeasible_speed_is_a_status_not_an_exception():
    g = Grid.from_rows(["......"])
    res = smooth_route(
        g, list(range(6)), 0.5, z=3.0, max_speed=0.5, max_accel=3.0, altitude=(2.0, 6.0), radius=0.2
    )
    assert res.status != "solved"
    assert res.spline is None and res.warm is None and math.isnan(res.objective)


def test_warm_start_reuses_the_workspace():
    g = Grid.from_rows(["......", "......", "......"])
    a = _route(g, [(0, 0), (1, 0), (2, 0), (2, 1), (3, 1), (4, 1), (4, 2)])
    b = _route(g, [(0, 1), (1, 1), (2, 1), (2, 2), (3, 2), (4, 2), (5, 2)])
    kw = dict(KW, max_speed=4.0, max_accel=16.0, waypoint_tol=0.1)
    first = smooth_route(g, a, 0.5, **kw)
    again = smooth_route(g, a, 0.5, warm=first.warm, **kw)
    assert first.solved
    assert again.solved and again.warm.solver is first.warm.solver
    assert again.iterations <= first.iterations
    other = smooth_route(g, b, 0.5, warm=first.warm.shifted(1), **kw)
    cold = smooth_route(g, b, 0.5, **kw)
    assert other.solved and cold.solved
    assert other.objective == pytest.approx(cold.objective, rel=1e-3, abs=1e-6)
    np.testing.assert_allclose(
        other.spline(np.arange(7) * 0.5)[:, :2], cold.spline(np.arange(7) * 0.5)[:, :2], atol=1e-3
    )


def test_snap_objective_is_c3():
    g = Grid.from_rows(["....", "...."])
    route = _route(g, [(0, 0), (1, 0), (1, 1), (2, 1), (3, 1)])
    res = smooth_route(g, route, 1.0, objective="snap", **KW)
    assert res.solved
    assert res.spline.continuity_error(3) < 1e-6


def test_bad_arguments_raise_scene_error():
    g = Grid.from_rows(["...."])
    with pytest.raises(SceneError, match="objective must be"):
        smooth_route(g, [0, 1], 1.0, objective="crackle", **KW)
    with pytest.raises(SceneError, match="degree must be"):
        smooth_route(g, [0, 1], 1.0, degree=3, **KW)
    with pytest.raises(SceneError, match="dt must be"):
        smooth_route(g, [0, 1], 0.0, **KW)
    with pytest.raises(SceneError, match="z must be"):
        smooth_route(g, [0, 1], 1.0, **dict(KW, z=[3.0]))
