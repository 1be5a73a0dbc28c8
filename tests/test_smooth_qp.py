"""Tests of the safe corridors and of offline smoothing (:func:`filmplan.smooth.smooth_route`),
which runs the online loop's own tracking QP (:mod:`filmplan.smooth.track`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from filmplan.collision import ObstacleWorld
from filmplan.errors import FilmplanError, SceneError
from filmplan.grid import Grid
from filmplan.smooth import Aims, Flight, FlightStage, hover, safe_boxes, smooth_route
from filmplan.smooth.corridors import NoFreeBox, free_box
from filmplan.smooth.stage import SAMPLES
from filmplan.smooth.track import sample_points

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


# ------------------------------------------------------------------ offline smoothing
#: A 6 x 4 map with a wall; the route turns around it and waits twice (1 m cells, 1 s
#: steps: at most 1 m/s asked of a 3 m/s drone, so the QP can follow the schedule). It
#: ends with two waits: the spline ends at rest, and stops short of a route that doesn't.
ROWS = ["......", ".@@@..", "......", "......"]
CELLS = [(0, 0), (0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (4, 1), (4, 2), (4, 2), (3, 2), (2, 2)]
CELLS += [(2, 2), (2, 2)]


def _clearance(g: Grid, p: np.ndarray) -> np.ndarray:
    """Distance [m] from each ``(N, 2)`` point to the nearest blocked cell or the border."""
    s = g.cell_size
    out = np.minimum.reduce([p[:, 0], p[:, 1], g.width * s - p[:, 0], g.height * s - p[:, 1]])
    for j, i in zip(*np.nonzero(g.blocked), strict=True):
        dx = np.maximum.reduce([i * s - p[:, 0], p[:, 0] - (i + 1) * s, np.zeros(len(p))])
        dy = np.maximum.reduce([j * s - p[:, 1], p[:, 1] - (j + 1) * s, np.zeros(len(p))])
        out = np.minimum(out, np.hypot(dx, dy))
    return out


def test_smoothed_route_follows_the_route_in_free_space_within_the_bounds():
    g = Grid.from_rows(ROWS)
    route = _route(g, CELLS)
    res = smooth_route(g, route, 1.0, **KW)
    assert res.status == "solved" and res.solved and res.flyable
    sp = res.spline
    assert sp.dims == 4 and sp.pieces == len(route) - 1
    assert sp.breaks.tolist() == pytest.approx(list(range(len(route))))
    centres = np.array([g.center(v) for v in route])
    # From rest at the first centre (exact), at rest at the end, near every centre.
    assert sp(0.0)[:3] == pytest.approx([*centres[0], 3.0], abs=1e-9)
    assert np.abs(sp.derivative(1)(0.0)).max() < 1e-9
    assert np.abs(sp.derivative(1)(sp.t1)).max() < 1e-9
    assert np.abs(sp.derivative(2)(sp.t1)).max() < 1e-9
    at_steps = sp(np.arange(len(route), dtype=float))
    assert np.linalg.norm(at_steps[:, :2] - centres, axis=1).max() < 0.15
    assert np.linalg.norm(at_steps[-1, :2] - centres[-1]) < 0.05
    # The drone's disc stays in free space (the boxes hold it at the samples; between
    # them a quintic bulges by far less than the stage's 2 cm box margin).
    t, p, speed, accel = _fd(sp)
    assert _clearance(g, p[:, :2]).min() >= KW["radius"]
    assert np.all((p[:, 2] >= 2.0 - 1e-9) & (p[:, 2] <= 6.0 + 1e-9))
    assert speed.max() <= KW["max_speed"] and accel.max() <= KW["max_accel"]
    # Every QP sample lies in its corridor box, and the boxes are free space.
    ts = np.arange(sp.pieces)[:, None] + sample_points(SAMPLES)[None, :]
    xy = sp(ts.ravel())[:, :2].reshape(ts.shape + (2,))
    assert np.all(xy >= res.box_lo - 1e-6) and np.all(xy <= res.box_hi + 1e-6)
    corners = np.stack([res.box_lo, res.box_hi]).reshape(-1, 2)
    assert _clearance(g, corners).min() >= KW["radius"] - 1e-9


def test_yaw_is_tracked_within_its_rate_bound():
    g = Grid.from_rows(ROWS)
    route = _route(g, CELLS)
    yaw = np.linspace(0.0, 3.0, len(route))
    res = smooth_route(g, route, 1.0, yaw=yaw, max_yaw_rate=0.5, **KW)
    assert res.flyable
    t = np.linspace(0.0, res.spline.t1, 2001)
    rate = res.spline.derivative(1)(t)[:, 3]
    assert np.abs(rate).max() <= 0.5 * 1.02  # bounded at the samples; a little between
    assert res.spline(0.0)[3] == pytest.approx(0.0, abs=1e-9)
    assert res.spline(res.spline.t1)[3] == pytest.approx(3.0, abs=0.1)


def test_start_state_is_kept_exactly():
    g = Grid.from_rows(ROWS)
    route = _route(g, CELLS[1:])
    res = smooth_route(g, route, 1.0, start_velocity=(0.5, 0.0, 0.0), start_accel=(0.2, 0, 0), **KW)
    assert res.flyable
    assert res.spline.derivative(1)(0.0)[:3] == pytest.approx([0.5, 0.0, 0.0], abs=1e-9)
    assert res.spline.derivative(2)(0.0)[:3] == pytest.approx([0.2, 0.0, 0.0], abs=1e-9)


def test_a_drone_that_cannot_stop_in_its_corridor_gets_no_spline():
    # A dead-end corridor one cell wide, the drone flying into it at 3 m/s.
    g = Grid.from_rows(["....", "@@@@"])
    route = _route(g, [(1, 0), (2, 0), (3, 0)])
    kw = dict(KW, max_accel=0.5)
    res = smooth_route(g, route, 1.0, start_velocity=(3.0, 0.0, 0.0), **kw)
    assert res.spline is None and not res.flyable and not res.solved
    assert res.status in ("primal_infeasible", "maximum_iterations_reached")


def test_the_workspace_is_reused():
    g = Grid.from_rows(ROWS)
    route = _route(g, CELLS)
    first = smooth_route(g, route, 1.0, **KW)
    solver = first.workspace.solver
    again = smooth_route(g, route, 1.0, workspace=first.workspace, **KW)
    assert again.workspace is first.workspace and again.workspace.solver is solver
    t = np.linspace(0.0, first.spline.t1, 200)
    assert np.abs(again.spline(t) - first.spline(t)).max() < 1e-2


def test_offline_smoothing_is_the_loops_first_attempt():
    """The stage's window for one drone, with no actors, flies exactly what
    smooth_route returns for its route (the same reference, boxes and QP)."""
    g = Grid.from_rows(ROWS)
    route = _route(g, CELLS)
    res = smooth_route(g, route, 1.0, max_yaw_rate=2.0, **KW)
    stage = FlightStage(
        grid=g,
        world=ObstacleWorld.from_grid(g),
        radius=KW["radius"],
        max_speed=KW["max_speed"],
        max_accel=KW["max_accel"],
        altitude=KW["altitude"],
        max_yaw_rate=2.0,
        dt=1.0,
    )
    state = np.zeros((1, 3, 4))
    state[0, 0, :3] = [*g.center(route[0]), 3.0]
    steps = len(route) - 1
    win = stage.window(
        0.0,
        steps,
        [route],
        state,
        [Flight(spline=hover(0.0, float(steps), state[0, 0]), source="start")],
        Aims(np.array([3.0]), np.array([-1]), np.array([math.nan])),
        lambda times: np.zeros((0,) + np.shape(times) + (2,)),
        np.zeros(0),
    )
    (flight,) = win.flights
    assert flight.source == "qp" and flight.certified
    assert win.qp_solves == 1
    t = np.linspace(0.0, float(steps), 500)
    assert np.abs(flight.spline(t) - res.spline(t)).max() < 1e-9


def test_smooth_route_rejects_bad_input():
    g = Grid.from_rows(["...", ".@."])
    with pytest.raises(SceneError, match="dt must be"):
        smooth_route(g, [0, 1], 0.0, **KW)
    with pytest.raises(SceneError, match="z must be"):
        smooth_route(g, [0, 1], 1.0, **dict(KW, z=[3.0]))
    with pytest.raises(SceneError, match="altitude band"):
        smooth_route(g, [0, 1], 1.0, **dict(KW, z=9.0))
    with pytest.raises(SceneError, match="not a 4-connected move"):
        smooth_route(g, [0, 2], 1.0, **KW)
    with pytest.raises(SceneError, match="blocked cell"):
        smooth_route(g, [1, 4], 1.0, **KW)
    with pytest.raises(SceneError, match="radius must be"):
        smooth_route(g, [0, 1], 1.0, **dict(KW, radius=0.5))
    with pytest.raises(SceneError, match="start_velocity"):
        smooth_route(g, [0, 1], 1.0, start_velocity=(1.0,), **KW)
