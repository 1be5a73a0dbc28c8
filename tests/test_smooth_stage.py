"""Tests of the continuous stage (filmplan.smooth.stage): what every re-plan hands back.

The windows are taken from real runs of the online loop (a spy on ``FlightStage.window``
records its inputs and outputs), and checked with oracles that do not use the stage's
own checks: dense sampling of the splines against the grid's blocked cells, each other
and the actors.
"""

from __future__ import annotations

import copy
import math
from dataclasses import FrozenInstanceError
from pathlib import Path

import numpy as np
import pytest
from conftest import BASE_SCENE

import filmplan.smooth.stage as stage_mod
from filmplan.collision import ObstacleWorld, certify
from filmplan.grid import Grid
from filmplan.scene import load_scene, parse_scene
from filmplan.simulate import run_online
from filmplan.smooth import CERT_DT, Aims, Flight, FlightStage, dynamics_ok, hover
from filmplan.smooth.aim import filmed
from filmplan.smooth.corridors import NoFreeBox
from filmplan.smooth.retime import retime
from filmplan.smooth.stage import CORNER_DEVIATION, REF_ACCEL, REF_SPEED, SAMPLES
from filmplan.smooth.track import TrackingResult, sample_points
from filmplan.spline import PiecewisePolynomial

SCENES = Path(__file__).parent / "scenes"
SOURCES = {"qp", "qp_scp", "stretched", "refined", "rerouted", "held", "escape", "dash"}


class _Spy:
    """Records every ``FlightStage.window`` call of a run: (stage, args, window)."""

    def __init__(self) -> None:
        self.calls: list[tuple[FlightStage, tuple, object]] = []
        self.original = FlightStage.window

    def __call__(self, stage, *args, **kwargs):
        win = self.original(stage, *args, **kwargs)
        self.calls.append((stage, copy.deepcopy(args[:5]) + args[5:], win))
        return win


def _record(scene):
    spy = _Spy()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(FlightStage, "window", lambda self, *a, **k: spy(self, *a, **k))
        ex = run_online(scene)
    return ex, spy.calls


@pytest.fixture(scope="module", params=["tiny", "bottleneck"])
def recorded(request):
    if request.param == "tiny":
        scene = parse_scene(copy.deepcopy(BASE_SCENE))
    else:
        scene = load_scene(SCENES / "bottleneck.yaml")
    ex, calls = _record(scene)
    return scene, ex, calls


def _dense_oracle(grid: Grid, splines, t0, t1, radius, actors_at, actor_radii, step=0.01):
    """Problems found by dense sampling: a disc in a blocked cell or off the map, two
    discs overlapping horizontally, a disc overlapping an actor."""
    t = np.arange(t0, t1 + 1e-12, step)
    xy = np.stack([s(t)[:, :2] for s in splines])  # (m, T, 2)
    s = grid.cell_size
    problems = []
    for d in range(len(splines)):
        x, y = xy[d, :, 0], xy[d, :, 1]
        if np.any((x < radius) | (y < radius) | (x > grid.width * s - radius)):
            problems.append(f"drone {d} leaves the map")
        if np.any(y > grid.height * s - radius):
            problems.append(f"drone {d} leaves the map")
        for j, i in zip(*np.nonzero(grid.blocked), strict=True):
            dx = np.maximum(np.maximum(i * s - x, 0.0), x - (i + 1) * s)
            dy = np.maximum(np.maximum(j * s - y, 0.0), y - (j + 1) * s)
            if np.any(np.hypot(dx, dy) < radius - 1e-9):
                problems.append(f"drone {d} in blocked cell {(i, j)}")
        for e in range(d + 1, len(splines)):
            if np.linalg.norm(xy[d] - xy[e], axis=1).min() < 2 * radius - 1e-9:
                problems.append(f"drones {d} and {e} overlap")
        actors = np.asarray(actors_at(t))  # (n, T, 2)
        for a in range(len(actors)):
            gap = np.linalg.norm(xy[d] - actors[a], axis=1).min()
            if gap < radius + actor_radii[a] - 1e-9:
                problems.append(f"drone {d} overlaps actor {a}")
    return problems


# --------------------------------------------------------------------- every window
def test_every_flight_is_certified_flyable_and_spans_the_horizon(recorded):
    scene, _, calls = recorded
    assert calls
    for stage, args, win in calls:
        t0, steps, routes, states, previous = args[:5]
        assert len(win.flights) == len(routes)
        for d, f in enumerate(win.flights):
            assert isinstance(f, Flight) and f.source in SOURCES
            assert f.certified, (t0, d, f.source)
            sp = f.spline
            assert (sp.dims, sp.t0) == (4, pytest.approx(t0, abs=1e-9))
            assert sp.t1 == pytest.approx(t0 + steps * stage.dt, abs=1e-9)
            assert dynamics_ok(sp, stage.max_speed, stage.max_accel, stage.altitude)
            # Ends at rest.
            np.testing.assert_allclose(sp.derivative(1)(sp.t1)[:3], 0.0, atol=1e-4)
            np.testing.assert_allclose(sp.derivative(2)(sp.t1)[:3], 0.0, atol=1e-4)
            assert sp.continuity_error(0) < 1e-9 and sp.continuity_error(2) < 1e-6
        # Every QP solve of the window has its OSQP status counted.
        assert sum(win.qp_status.values()) == win.qp_solves
        assert set(win.timing) >= {"qp", "refine", "fcl", "total"}


def test_every_window_starts_at_the_state_flown(recorded):
    # Position, velocity and acceleration continuous with what was flown, to the QP's
    # equality tolerance (see the strict test below for 1e-6).
    _, _, calls = recorded
    for _, args, win in calls:
        t0, _, _, states, _ = args[:5]
        for d, f in enumerate(win.flights):
            for m in range(3):
                np.testing.assert_allclose(
                    f.spline.derivative(m)(t0)[:3], states[d, m, :3], atol=1e-3, err_msg=f"{m}"
                )


def test_every_window_starts_at_the_state_flown_to_1e_6():
    ex, calls = _record(load_scene(SCENES / "bottleneck.yaml"))
    worst = 0.0
    for _, args, win in calls:
        t0, states = args[0], args[3]
        for d, f in enumerate(win.flights):
            for m in range(3):
                got = f.spline.derivative(m)(t0)[:3]
                worst = max(worst, float(np.abs(got - states[d, m, :3]).max()))
    assert worst <= 1e-6
    assert max(tr.continuity_error(1) for tr in ex.flights) <= 1e-6


def test_windows_pass_an_independent_dense_check(recorded):
    scene, _, calls = recorded
    radii = np.array([a.radius for a in scene.actors])

    def actors_at(t):
        return np.stack([a.positions(t) for a in scene.actors])

    for stage, args, win in calls:
        t0, steps = args[0], args[1]
        splines = [f.spline for f in win.flights]
        problems = _dense_oracle(
            scene.grid, splines, t0, t0 + steps * stage.dt, stage.radius, actors_at, radii
        )
        assert problems == [], (t0, problems)


def test_windows_are_certified_jointly(recorded):
    # The stage certifies each drone against the ones accepted before it; the set as a
    # whole must pass one certificate (all pairs, the same margin).
    scene, _, calls = recorded
    world = ObstacleWorld.from_grid(scene.grid)
    radii = np.array([a.radius for a in scene.actors])
    for stage, args, win in calls:
        t0, steps = args[0], args[1]
        t1 = t0 + steps * stage.dt
        n = round((t1 - t0) / CERT_DT)
        t = t0 + (t1 - t0) * np.arange(n + 1) / n
        drones = np.stack([np.column_stack([t, f.spline(t)[:, :3]]) for f in win.flights])
        actors = np.stack([np.column_stack([t, a.positions(t)]) for a in scene.actors])
        margin = stage.max_accel * CERT_DT**2 / 4.0
        cert = certify(world, drones, stage.radius, actors, radii, margin=margin, planar=True)
        assert cert.ok, (t0, cert.violations[:3])


def test_flown_track_is_the_committed_part_of_each_window(recorded):
    scene, ex, calls = recorded
    R = scene.time.replan_steps
    for _, args, win in calls:
        t0 = args[0]
        t_end = min(t0 + R * scene.time.dt, scene.time.duration)
        t = np.linspace(t0, t_end, 21)[:-1]  # t_end starts the next window's part
        for d, f in enumerate(win.flights):
            np.testing.assert_allclose(ex.flights[d](t), f.spline(t), atol=1e-9)


# --------------------------------------------------------------------- fallback
def _infeasible_qp(*args, **kwargs):
    return TrackingResult(
        spline=None, status="primal_infeasible", iterations=0, setup_time_s=0.0, solve_time_s=0.0
    )


def _fresh_copy(stage: FlightStage, **changes) -> FlightStage:
    kw = dict(
        grid=stage.grid,
        world=stage.world,
        radius=stage.radius,
        max_speed=stage.max_speed,
        max_accel=stage.max_accel,
        altitude=stage.altitude,
        max_yaw_rate=stage.max_yaw_rate,
        dt=stage.dt,
        refine=stage.refine,
    )
    kw.update(changes)
    return FlightStage(**kw)


def test_no_new_flight_falls_back_to_the_previous_tail(recorded, monkeypatch):
    scene, _, calls = recorded
    stage, args, _ = calls[1]  # the second re-plan: previous flights are QP flights
    t0, steps, _, _, previous = args[:5]
    assert all(f.source != "start" for f in previous)
    monkeypatch.setattr(stage_mod, "track_reference", _infeasible_qp)
    win = _fresh_copy(stage, refine="off").window(*args)
    t1 = t0 + steps * stage.dt
    # The certified flag is an honest re-check: the previous flight was certified only up
    # to its own end; hovering after it may meet an actor (bottleneck.yaml: drone 0 at
    # t = 6.2 s), and then the flag says so.
    n = round((t1 - t0) / CERT_DT)
    tc = t0 + (t1 - t0) * np.arange(n + 1) / n
    actors = np.stack([np.column_stack([tc, a.positions(tc)]) for a in scene.actors])
    radii = np.array([a.radius for a in scene.actors])
    margin = stage.max_accel * CERT_DT**2 / 4.0
    for d, f in enumerate(win.flights):
        assert f.source == "held"
        # Drone d is re-checked against the held drones before it (all are held here).
        mine = [np.column_stack([tc, g.spline(tc)[:, :3]]) for g in win.flights[: d + 1]]
        cert = certify(
            stage.world,
            np.stack(mine[::-1]),
            stage.radius,
            actors,
            radii,
            margin=margin,
            focus=0,
            planar=True,
        )
        flyable = dynamics_ok(f.spline, stage.max_speed, stage.max_accel, stage.altitude)
        assert f.certified is (cert.ok and flyable), (scene.name, d)
        prev = previous[d].spline
        assert (f.spline.t0, f.spline.t1) == (pytest.approx(t0), pytest.approx(t1))
        t = np.linspace(t0, min(prev.t1, t1), 101)
        np.testing.assert_allclose(f.spline(t), prev(t), atol=1e-12)
        after = np.linspace(prev.t1, t1, 11)
        np.testing.assert_allclose(f.spline(after), np.broadcast_to(prev(prev.t1), (11, 4)))
    assert win.qp_solves > 0
    assert set(win.qp_status) == {"primal_infeasible"}


@pytest.mark.parametrize("refine", ["off", "repair"])
def test_the_refinement_runs_only_when_asked_and_every_run_is_counted(
    recorded, monkeypatch, refine
):
    """With every QP infeasible, ``repair`` tries the refinement for each drone (on its
    CBS route, and on an evasive one where there is one); ``off`` never does."""
    import filmplan.smooth.refine as refine_mod

    _, _, calls = recorded
    stage, args, _ = calls[1]
    runs = []
    monkeypatch.setattr(stage_mod, "track_reference", _infeasible_qp)
    monkeypatch.setattr(refine_mod, "refine", lambda *a, **k: runs.append(1))
    win = _fresh_copy(stage, refine=refine).window(*args)
    assert win.refine_solves == len(runs)
    assert len(runs) >= (len(win.flights) if refine == "repair" else 0)
    assert len(runs) == 0 or refine == "repair"


def test_first_window_without_flights_holds_the_start(recorded, monkeypatch):
    _, _, calls = recorded
    stage, args, _ = calls[0]
    states, previous = args[3], args[4]
    assert all(f.source == "start" for f in previous)
    monkeypatch.setattr(stage_mod, "track_reference", _infeasible_qp)
    win = _fresh_copy(stage, refine="off").window(*args)
    for d, f in enumerate(win.flights):
        assert f.source == "held"
        t = np.linspace(f.spline.t0, f.spline.t1, 11)
        np.testing.assert_allclose(f.spline(t), np.broadcast_to(states[d, 0], (11, 4)))


# ------------------------------------------------------------------- re-aiming
def _committed_union(stage, win, t0, t_next, actors_at):
    """How many (actor, sample) pairs the window's cameras film together before
    ``t_next``, by the coverage rule, on a 0.05 s grid."""
    t = np.arange(t0, t_next - 1e-9, 0.05)
    actors = np.asarray(actors_at(t))
    seen = np.zeros(actors.shape[:2], dtype=bool)
    for f in win.flights:
        seen |= filmed(stage.grid, stage.camera, f.spline(t)[:, [0, 1, 3]], actors)
    return int(seen.sum())


@pytest.fixture(scope="module")
def busy():
    """The windows of a 10-drone, 10-actor scene at 15 % obstacles, 8 s: cameras with
    actors out of sight and actors nobody films (``reaim`` matters here)."""
    from filmplan import random_scene
    from filmplan.scene import TimeSettings

    scene = random_scene(10, 10, 0.15, size=32, seed=1, time=TimeSettings(duration=8.0))
    ex, calls = _record(scene)
    return scene, ex, calls


def _replanned(stage, args, reaim):
    """A recorded window planned again by a fresh copy of its stage with ``reaim``."""
    return _fresh_copy(
        stage, camera=stage.camera, yaw=stage.yaw, frame=stage.frame, reaim=reaim
    ).window(*args)


def _both_ways(calls):
    """Each recorded window planned again with ``reaim: planned`` and ``flown``:
    ``(stage, args, {how: window})``."""
    return [
        (stage, args, {how: _replanned(stage, args, how) for how in ("planned", "flown")})
        for stage, args, _ in calls
    ]


@pytest.fixture(scope="module")
def busy_both_ways(busy):
    return _both_ways(busy[2])


def _yaw_changes(replanned) -> int:
    """Asserts that the windows planned both ways (:func:`_both_ways`) have the same
    flights to the last bit in x, y, z (so the certificate stands) and the yaw from the
    same state; returns on how many flights the yaw differs."""
    changed = 0
    for stage, args, wins in replanned:
        assert stage.reaim == "flown"
        t0, steps = args[0], args[1]
        t = np.linspace(t0, t0 + steps * stage.dt, 201)
        for a, b in zip(wins["planned"].flights, wins["flown"].flights, strict=True):
            assert a.source == b.source and a.certified == b.certified
            np.testing.assert_array_equal(a.spline(t)[:, :3], b.spline(t)[:, :3])
            for k in range(3):
                np.testing.assert_allclose(
                    a.spline.derivative(k)(t0)[3], b.spline.derivative(k)(t0)[3], atol=1e-9
                )
            changed += not np.array_equal(a.spline(t)[:, 3], b.spline(t)[:, 3])
    return changed


def test_reaiming_changes_only_the_yaw_from_the_same_state(recorded):
    _yaw_changes(_both_ways(recorded[2]))


def test_reaiming_changes_the_yaw_of_some_flights_of_a_busy_scene(busy_both_ways):
    assert _yaw_changes(busy_both_ways) >= 3


def test_reaiming_films_more_before_the_next_replan(busy, busy_both_ways):
    """On the busy scene's windows the re-aimed cameras film together, until the next
    re-plan, more (actor, sample) pairs than the planned ones, and on no window fewer
    than 97 % as many. Counted on a 0.05 s grid, finer than the QP samples the choice is
    made on, so not the rule restated: on that grid a window may lose a little (measured
    with ``view_cost: intercept``: 252 against 255 on one window)."""
    scene = busy[0]
    R = scene.time.replan_steps
    total = {"planned": 0, "flown": 0}
    for stage, args, wins in busy_both_ways:
        t0, actors_at = args[0], args[6]
        t_next = min(t0 + R * stage.dt, scene.time.duration)
        got = {how: _committed_union(stage, w, t0, t_next, actors_at) for how, w in wins.items()}
        assert got["flown"] >= 0.97 * got["planned"], (t0, got)
        for how in total:
            total[how] += got[how]
    assert total["flown"] > total["planned"], total


def test_cameras_that_cannot_film_more_are_not_aimed_again_and_no_flight_changes(
    busy_both_ways, monkeypatch
):
    """The busy scene's windows planned again with every camera aimed again (the skip
    of :func:`could_film_more` off) give the same flights, to the last bit, as with the
    skip: a skipped camera would never have been given a new yaw. The skip does happen."""
    real = stage_mod.could_film_more
    skipped = []

    def never_skip(*args):
        skipped.append(not real(*args))
        return True

    monkeypatch.setattr(stage_mod, "could_film_more", never_skip)
    for stage, args, wins in busy_both_ways:
        again = _replanned(stage, args, "flown")
        for a, b in zip(wins["flown"].flights, again.flights, strict=True):
            assert a.source == b.source
            np.testing.assert_array_equal(a.spline.coeffs, b.spline.coeffs)
    assert sum(skipped) >= 5, skipped


# A 7 x 3 open field: drone 0 flies east along the middle row, through the cell where
# drone 1 hovers and cannot get a new flight.
FIELD = Grid.from_rows([".......", ".......", "......."])


def _stage(g: Grid, world: ObstacleWorld | None = None, refine: str = "repair") -> FlightStage:
    """A stage for drones of radius 0.25 m, 2 m/s, 3 m/s^2, steps of 0.5 s."""
    return FlightStage(
        grid=g,
        world=world,
        radius=0.25,
        max_speed=2.0,
        max_accel=3.0,
        altitude=(2.0, 6.0),
        max_yaw_rate=3.0,
        dt=0.5,
        refine=refine,
    )


def _field_stage() -> FlightStage:
    return _stage(FIELD, ObstacleWorld.from_grid(FIELD), refine="off")


def _field_args(steps: int = 8):
    g = FIELD
    row = [g.vertex(i, 1) for i in range(7)]
    routes = [(row[:7] + [row[6]] * steps)[: steps + 1], [row[3]] * (steps + 1)]
    states = np.zeros((2, 3, 4))
    states[0, 0] = [0.5, 1.5, 3.0, 0.0]
    states[1, 0] = [3.5, 1.5, 3.0, 0.0]
    previous = [
        Flight(spline=hover(0.0, steps * 0.5, states[d, 0]), source="start") for d in range(2)
    ]
    far = np.array([[6.5, 0.5]])

    def actors_at(t):
        return np.broadcast_to(far[:, None], (1,) + np.shape(t) + (2,)).copy()

    return dict(
        t0=0.0,
        steps=steps,
        routes=routes,
        states=states,
        previous=previous,
        aims=Aims(np.array([3.0, 3.0]), np.array([-1, -1]), np.array([math.nan, math.nan])),
        actors_at=actors_at,
        actor_radii=np.array([0.3]),
    )


def test_held_drones_are_fixed_first(monkeypatch):
    stage = _field_stage()
    planned = []
    original = FlightStage._plan_one

    def plan_one(self, h, drone, *rest, **kw):
        planned.append(drone.index)
        if drone.index == 1:
            return None, []  # drone 1 cannot get a new flight: it holds its hover
        return original(self, h, drone, *rest, **kw)

    monkeypatch.setattr(FlightStage, "_plan_one", plan_one)
    args = _field_args()
    win = stage.window(**args)
    f0, f1 = win.flights
    assert f1.source == "held" and f1.certified
    # Drone 0 was planned first (ignoring drone 1, so through its cell), then again
    # around the held drone 1, or it holds as well.
    assert planned == [0, 1, 0]
    t = np.linspace(0.0, 4.0, 401)
    gap = np.linalg.norm(f0.spline(t)[:, :2] - f1.spline(t)[:, :2], axis=1)
    assert gap.min() >= 2 * stage.radius
    assert f0.certified


def test_without_the_hold_drone_zero_flies_through(monkeypatch):
    # The control case: planned alone, drone 0's flight does pass drone 1's cell, so the
    # test above does exercise the re-plan.
    stage = _field_stage()
    args = _field_args()
    for key in ("routes", "states", "previous"):
        args[key] = args[key][:1]
    aims = args["aims"]
    args["aims"] = Aims(aims.z_target[:1], aims.look_at[:1], aims.film_distance[:1])
    win = stage.window(**args)
    (f0,) = win.flights
    assert f0.source != "held"
    t = np.linspace(0.0, 4.0, 401)
    gap = np.linalg.norm(f0.spline(t)[:, :2] - [3.5, 1.5], axis=1)
    assert gap.min() < 2 * stage.radius


# --------------------------------------------------------------------- corridors
def _reference(
    stage: FlightStage,
    route: list[int],
    steps: int,
    start=None,
    *,
    speed: float = REF_SPEED,
    accel: float = REF_ACCEL,
    deviation: float = CORNER_DEVIATION,
):
    """The retimed reference and its moves, as ``_plan_one`` makes them (shares of the
    bounds as in the stage unless given)."""
    g, dt = stage.grid, stage.dt
    pts = np.array([g.center(v) for v in route], dtype=float)
    if start is not None:
        pts[0] = start
    step_t = dt * np.arange(steps + 1)
    ts = dt * (np.arange(steps)[:, None] + sample_points(SAMPLES)[None, :])
    ref, move = retime(
        pts,
        step_t,
        ts,
        speed=speed * stage.max_speed,
        accel=accel * stage.max_accel,
        corner_deviation=deviation,
        shortcut=stage._shortcut(stage._cells(pts)),
    )
    return pts, ref, move


def _cells_touched(grid: Grid, lo, hi) -> tuple[slice, slice]:
    s = grid.cell_size
    i0, j0 = math.floor(lo[0] / s + 1e-9), math.floor(lo[1] / s + 1e-9)
    i1, j1 = math.ceil(hi[0] / s - 1e-9) - 1, math.ceil(hi[1] / s - 1e-9) - 1
    return i0, j0, i1, j1


def _free(grid: Grid, lo, hi) -> bool:
    i0, j0, i1, j1 = _cells_touched(grid, lo, hi)
    inside = i0 >= 0 and j0 >= 0 and i1 < grid.width and j1 < grid.height
    return inside and not grid.blocked[j0 : j1 + 1, i0 : i1 + 1].any()


def _random_routes(n: int, seed: int = 0):
    from filmplan.errors import InfeasibleError
    from filmplan.generate import shortest_route

    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        g = Grid.random(8, 8, 0.2, rng)
        a, b = rng.choice(g.free_vertices(), 2, replace=False)
        try:
            route = shortest_route(g, int(a), int(b))
        except InfeasibleError:
            continue
        out.append((g, (route + [route[-1]] * 8)[:9]))
    return out


def test_sample_boxes_are_free_and_every_chord_has_one_box():
    for g, route in _random_routes(60):
        stage = _stage(g)
        pts, ref, move = _reference(stage, route, 8)
        lo, hi = stage.sample_boxes(pts, move, pts[0], np.zeros(2))
        assert lo.shape == hi.shape == ref.shape
        flo, fhi = lo.reshape(-1, 2), hi.reshape(-1, 2)
        r = stage.radius
        for k in range(len(flo)):
            assert np.all(flo[k] <= fhi[k]), "empty box"
            assert _free(g, flo[k] - r, fhi[k] + r), (g.to_rows(), route, k)
            if k + 1 < len(flo):
                # Consecutive samples share one free box: the hull of their two boxes.
                hull_lo, hull_hi = np.minimum(flo[k], flo[k + 1]), np.maximum(fhi[k], fhi[k + 1])
                assert _free(g, hull_lo - r, hull_hi + r), (g.to_rows(), route, k)
        # A sample whose next sample is on the same segment lies in its box.
        fref, fmove = ref.reshape(-1, 2), move.reshape(-1, 2)
        same = np.append(np.all(fmove[1:] == fmove[:-1], axis=1), True)
        inside = np.all((fref >= flo - 1e-9) & (fref <= fhi + 1e-9), axis=1)
        assert inside[same].all(), (g.to_rows(), route)


def test_sample_boxes_hold_an_off_centre_moving_start():
    g = Grid.from_rows(["....", "....", "...."])
    stage = _stage(g)
    route = [g.vertex(i, 1) for i in (1, 2, 3, 3, 3)]
    start = np.array([1.1, 1.5])  # near the west border of cell (1, 1)
    pts, ref, move = _reference(stage, route, 4, start=start)
    lo, hi = stage.sample_boxes(pts, move, start, np.array([1.0, 0.0]))
    assert np.all(lo[0, 0] <= start) and np.all(start <= hi[0, 0])
    for a, b in zip(lo.reshape(-1, 2), hi.reshape(-1, 2), strict=True):
        assert _free(g, a - stage.radius, b + stage.radius)


def test_sample_boxes_probe_the_start_cells_and_raise_for_a_segment_without_a_box():
    g = Grid.from_rows(["...", ".@.", "..."])  # cell (1, 1) blocked
    stage = _stage(g)
    move = np.zeros((1, SAMPLES, 2), dtype=int)
    move[..., 1] = 1
    # A drone in cell (0, 0) heading north-east, its stopping point near the north
    # border: the box of its segment, its cell and the north neighbour would hold the
    # blocked cell, so the first box falls back to the segment's (and its own) cells.
    start = np.array([0.5, 0.7])
    pts = np.array([start, [1.5, 0.5]])
    lo, hi = stage.sample_boxes(pts, move, start, np.array([1.0, 0.8]))
    assert np.all(lo <= start) and np.all(start <= hi)
    for a, b in zip(lo.reshape(-1, 2), hi.reshape(-1, 2), strict=True):
        assert _free(g, a - stage.radius, b + stage.radius)
    assert hi[..., 1].max() < 1.0 - stage.radius  # the north neighbour was left out
    # A segment whose own two cells have no free box is a defect of the reference: it
    # is raised, not skipped.
    pts = np.array([[0.5, 0.5], [2.5, 1.5]])
    with pytest.raises(NoFreeBox):
        stage.sample_boxes(pts, move, pts[0], np.zeros(2))


@pytest.mark.xfail(
    strict=True,
    reason="sample_boxes: at a sample whose next sample is on another segment the box is "
    "the intersection of the two segments' boxes, which can exclude the sample's own "
    "reference point (here by 0.1 m), so the QP cannot follow its reference there",
)
def test_sample_boxes_hold_the_reference_where_the_segment_changes():
    rows = [
        "...@....",
        ".@.@..@.",
        "...@@...",
        "......@.",
        ".......@",
        "......@@",
        "..@@....",
        ".@......",
    ]
    g = Grid.from_rows(rows)
    cells = [(2, 3), (3, 3), (4, 3), (5, 3), (5, 4), (5, 5), (5, 6), (6, 6), (6, 7)]
    stage = _stage(g)
    # The reference as the stage made it with REF_SPEED, REF_ACCEL = 0.92, 0.8 and
    # CORNER_DEVIATION = 0.15 (pinned here: the example depends on the timing).
    route = [g.vertex(*c) for c in cells]
    pts, ref, move = _reference(stage, route, 8, speed=0.92, accel=0.8, deviation=0.15)
    lo, hi = stage.sample_boxes(pts, move, pts[0], np.zeros(2))
    # Sample 17 at (5.5, 6.17) is on the segment (5.5, 5.5) -> (5.5, 6.5); sample 18 is on
    # the next one, whose box starts at y = 6.27.
    outside = np.any((ref < lo - 1e-9) | (ref > hi + 1e-9), axis=-1)
    assert not outside.any(), np.argwhere(outside)


# --------------------------------------------------------------------- small pieces
def test_hover_is_at_rest():
    state = np.array([1.0, 2.0, 3.0, -0.5])
    h = hover(2.0, 5.0, state)
    assert (h.t0, h.t1, h.pieces, h.dims, h.degree) == (2.0, 5.0, 1, 4, 5)
    t = np.linspace(0.0, 6.0, 13)
    np.testing.assert_array_equal(h(t), np.broadcast_to(state, (13, 4)))
    assert not np.any(h.derivative(1)(t)) and not np.any(h.derivative(2)(t))


def _ramp(v: float = 0.0, a: float = 0.0, z: float = 3.0, t1: float = 1.0):
    """x = v t + a t^2 / 2 on [0, t1] at altitude z, one quintic piece."""
    c = np.zeros((1, 4, 6))
    c[0, 0, 1], c[0, 0, 2], c[0, 2, 0] = v, 0.5 * a, z
    return PiecewisePolynomial(breaks=[0.0, t1], coeffs=c)


@pytest.mark.parametrize(
    ("spline", "ok"),
    [
        (_ramp(v=2.0), True),  # on the speed bound
        (_ramp(v=2.001), False),
        (_ramp(a=3.0, t1=0.5), True),  # on the acceleration bound (speed 1.5 at the end)
        (_ramp(a=3.001, t1=0.5), False),
        (_ramp(a=-3.0, v=1.5, t1=0.5), True),  # braking
        (_ramp(z=2.0), True),  # on the altitude band's edges
        (_ramp(z=6.0), True),
        (_ramp(z=1.99), False),
        (_ramp(z=6.01), False),
    ],
)
def test_dynamics_ok_known_answers(spline, ok):
    assert dynamics_ok(spline, 2.0, 3.0, (2.0, 6.0)) is ok


def test_dynamics_ok_checks_the_3d_norm_and_ignores_yaw():
    c = np.zeros((1, 4, 6))
    c[0, 0, 1], c[0, 1, 1], c[0, 2, 0], c[0, 2, 1] = 1.2, 1.2, 3.0, 1.2  # |v| = 2.08
    assert not dynamics_ok(PiecewisePolynomial(breaks=[0.0, 0.5], coeffs=c), 2.0, 3.0, (2.0, 6.0))
    c[0, 2, 1] = 0.0  # |v| = 1.70; the yaw spins at 50 rad/s, which is not a speed
    c[0, 3, 1] = 50.0
    assert dynamics_ok(PiecewisePolynomial(breaks=[0.0, 0.5], coeffs=c), 2.0, 3.0, (2.0, 6.0))


def test_flight_is_frozen_and_certified_by_default():
    f = Flight(spline=hover(0.0, 1.0, np.zeros(4)), source="qp")
    assert f.certified is True
    with pytest.raises(FrozenInstanceError):
        f.source = "held"  # type: ignore[misc]


def test_a_drone_trapped_by_an_actor_is_rerouted_instead_of_run_over(monkeypatch):
    # Table 1's 10/10/15 % configuration, seed 19 (found by results/table1): drone d5
    # rests in a dead-end cell an actor walks over at t = 3 s. The CBS route dodges at
    # the last moment with a reversal no flight from rest can follow, so every attempt
    # fails; without the evasive route it dashes out of the way, and without that too
    # it is held on its start and run over. The plan is stop 29's (``approach: direct``,
    # ``view_cost: window``): with the walks that film on their way, or with the
    # intercept cost, every flight here is the QP's.
    from dataclasses import replace

    import filmplan.simulate as simulate
    from filmplan.generate import random_scene
    from filmplan.pipeline import plan
    from filmplan.scene import PlannerSettings, TimeSettings

    scene = random_scene(
        10, 10, 0.15, size=32, seed=19, actor_speed=1.0, max_speed=2.0,
        time=TimeSettings(duration=20.0),
        planner=PlannerSettings(approach="direct", view_cost="window"),
    )  # fmt: skip
    scene = replace(scene, time=replace(scene.time, duration=4.0))
    m = plan(scene).metrics
    assert m["trajectory_sources"].get("rerouted", 0) >= 1
    assert m["collisions"] == 0 and m["certificate"]["ok"]
    assert m["trajectory_sources"]["uncertified"] == 0
    monkeypatch.setattr(simulate, "evasive_route", lambda *a, **k: None)
    m = plan(scene).metrics
    assert "rerouted" not in m["trajectory_sources"]
    assert m["trajectory_sources"]["dash"] >= 1
    assert m["collisions"] == 0 and m["certificate"]["ok"]
    monkeypatch.setattr(FlightStage, "_dash", lambda self, *a: (None, []))
    m = plan(scene).metrics
    assert m["collisions"] > 0 and not m["certificate"]["ok"]


# --------------------------------------------------------------------------- filming and order
def test_late_schedule_makes_up_the_delay_at_the_first_wait():
    # 0.6 m from the first cell's centre: reached 0.6 of a step late; the next move
    # keeps the delay, the wait absorbs it, the last move is on the route's time again.
    pts = np.array([[0.9, 0.5], [1.5, 0.5], [2.5, 0.5], [2.5, 0.5], [3.5, 0.5]])
    times = stage_mod.late_schedule(pts, 0.0, 0.5, 1.0)
    assert times.tolist() == pytest.approx([0.0, 0.3, 0.8, 1.0, 1.5])


def test_a_drone_an_actor_is_about_to_reach_is_planned_first_or_gets_away(monkeypatch):
    from dataclasses import replace

    from filmplan.generate import random_scene
    from filmplan.pipeline import plan
    from filmplan.scene import PlannerSettings

    # Drone 3 rests at (6.5, 3.5); an actor walking at 2.5 m/s crosses its cell at 0.8 s
    # (the viewpoints costed by distance and the routes direct, as when the scene was
    # found).
    planner = PlannerSettings(view_cost="distance", approach="direct")
    scene = random_scene(4, 3, 0.1, size=12, seed=1, actor_speed=2.5, planner=planner)
    scene = replace(scene, time=replace(scene.time, duration=8.0))
    m = plan(scene).metrics
    assert m["collisions"] == 0 and m["certificate"]["ok"]
    assert "escape" not in m["trajectory_sources"]  # planned first, it needs no escape
    # Planned last, the drones before it leave it no flight; holding it at its start
    # is unsafe, so it dashes out of the way and the others are planned around it.
    monkeypatch.setattr(
        FlightStage, "_by_threat", lambda self, states, *a: list(range(len(states)))
    )
    m = plan(scene).metrics
    assert m["collisions"] == 0 and m["certificate"]["ok"]
    assert m["trajectory_sources"]["dash"] >= 1
    # Without the dash it flies its clearest failed attempt instead.
    dash = FlightStage._dash
    monkeypatch.setattr(FlightStage, "_dash", lambda self, *a: (None, []))
    m = plan(scene).metrics
    assert m["collisions"] == 0 and m["certificate"]["ok"]
    assert m["trajectory_sources"]["escape"] >= 1
    # Without either, it is held at its start and run over.
    original = FlightStage._plan_one
    monkeypatch.setattr(FlightStage, "_plan_one", lambda *a, **kw: (original(*a, **kw)[0], []))
    m = plan(scene).metrics
    assert m["collisions"] > 0 and not m["certificate"]["ok"]
    # The dash alone gets it out.
    monkeypatch.setattr(FlightStage, "_dash", dash)
    m = plan(scene).metrics
    assert m["collisions"] == 0 and m["trajectory_sources"]["dash"] >= 1


def run_at_scene(max_accel: float) -> dict:
    """A drone at rest 2 m ahead of an actor running at it along -x at 3.7 m/s (faster
    than the drone's 2.6 m/s), in the open."""
    return {
        "format": "filmplan.scene/1",
        "name": "run-at",
        "seed": 0,
        "map": {"cell_size": 1.0, "rows": ["............"] * 7},
        "drones": {"starts": [[5.5, 3.5]], "max_speed": 2.6, "max_accel": max_accel},
        "actors": [{"id": "a1", "waypoints": [[0, 7.5, 3.5], [7.0 / 3.7, 0.5, 3.5]]}],
        "time": {"duration": 4.0},
    }


def test_a_drone_an_actor_runs_at_dashes_out_of_its_way(monkeypatch):
    import plancheck

    from filmplan.pipeline import plan
    from filmplan.planfile import plan_to_dict

    scene = parse_scene(run_at_scene(5.7), source="run-at")
    doc = plan_to_dict(plan(scene))
    m = doc["metrics"]
    # Its route's dodge is not flyable from rest and holding it is unsafe: it dashes.
    assert m["trajectory_sources"]["dash"] == 1
    assert m["collisions"] == 0 and m["certificate"]["ok"]
    assert plancheck.actor_contacts(doc) == []
    fd = plancheck.dynamics(doc)
    assert (fd["speed_violations"], fd["accel_violations"]) == (0, 0)
    # Without the dash it flies the safest failed attempt and is run over, though a
    # flight within its bounds could have got clear (plancheck: not unavoidable).
    monkeypatch.setattr(FlightStage, "_dash", lambda self, *a: (None, []))
    doc = plan_to_dict(plan(scene))
    contacts = plancheck.actor_contacts(doc)
    assert contacts and not any(c["unavoidable"] for c in contacts)


def test_a_drone_no_flight_can_save_is_run_over_and_told_so():
    import plancheck

    from filmplan.pipeline import plan
    from filmplan.planfile import plan_to_dict

    # At 3 m/s^2 it is at most 0.375 m away when the actor is on its start (0.5 s).
    doc = plan_to_dict(plan(parse_scene(run_at_scene(3.0), source="run-at")))
    assert not doc["metrics"]["certificate"]["ok"]
    assert doc["metrics"]["trajectory_sources"]["uncertified"] == 1
    (contact,) = plancheck.actor_contacts(doc)
    assert contact["unavoidable"] and contact["doomed_at"] == pytest.approx(0.5)


def test_an_urgent_drone_asks_for_the_evasive_route_first(monkeypatch):
    g = FIELD
    evasive = [g.vertex(i, 2) for i in range(7)] + [g.vertex(6, 2)] * 2  # the top row
    asked = []
    original = FlightStage._plan_one

    def plan_one(self, h, drone, route, *rest, **kw):
        asked.append((drone.index, "evasive" if list(route) == evasive else "route"))
        return original(self, h, drone, route, *rest, **kw)

    monkeypatch.setattr(FlightStage, "_plan_one", plan_one)
    args = _field_args()

    def reroute(d, occupied):
        return evasive if d == 0 else None

    win = _field_stage().window(**args, reroute=reroute, urgent=[True, False])
    # Drone 0 flies its evasive route, found first; drone 1 its CBS route, as always.
    assert asked == [(0, "evasive"), (1, "route")]
    assert win.flights[0].source == "rerouted" and tuple(win.routes[0]) == tuple(evasive)
    asked.clear()
    win = _field_stage().window(**args, reroute=reroute)
    # Not urgent: its CBS route first, and as it passes, never the evasive one.
    assert asked[:2] == [(0, "route"), (1, "route")] and (0, "evasive") not in asked
    assert win.flights[0].source != "rerouted"


def test_an_urgent_drone_tries_a_reference_at_the_full_bounds_before_slower_ones(monkeypatch):
    paces = []
    original = stage_mod.retime

    def retime(*args, speed, accel, **kwargs):
        paces.append((round(speed / 2.0, 6), round(accel / 3.0, 6)))
        return original(*args, speed=speed, accel=accel, **kwargs)

    monkeypatch.setattr(stage_mod, "retime", retime)
    # No QP solves: every attempt of both drones is made, and both are held.
    monkeypatch.setattr(FlightStage, "_solve", lambda self, *a: None)
    win = _field_stage().window(**_field_args(), urgent=[True, False])
    assert [f.source for f in win.flights] == ["held", "held"]
    usual = (stage_mod.REF_SPEED, stage_mod.REF_ACCEL)
    slower = [(round(f * stage_mod.REF_SPEED, 6), stage_mod.REF_ACCEL) for f in stage_mod.STRETCH]
    fast = tuple(round(x, 6) for x in stage_mod.FAST)
    assert fast[0] < 1.0 and fast[1] > stage_mod.REF_ACCEL
    assert paces == [usual, fast, *slower, usual, *slower]


def _crossing_in_a_dense_map():
    """A group crossing a map at 20 % obstacles (6 drones, 6 actors, seed 1) where, at the
    re-plan at 16 s, three drones have no certified attempt and an unsafe held flight."""
    from functools import cache

    from filmplan.generate import random_scene
    from filmplan.pipeline import plan
    from filmplan.scene import TimeSettings

    @cache
    def metrics() -> dict:
        scene = random_scene(
            6, 6, 0.2, size=32, seed=1, group="crossing", time=TimeSettings(duration=20.0)
        )
        return plan(scene).metrics

    return metrics


_CROSSING = _crossing_in_a_dense_map()


def test_a_crossing_group_in_a_dense_map_is_flown_without_collisions():
    # Found by benchmarks/coverage_families.py: at 16 s three drones' held flights are
    # unsafe; drone 1's escape was ranked against the held drones only, so it took the
    # flight that ignores drone 2, drone 2 was planned again with nothing left and its
    # escape and drone 4's came within 0.32 m of each other at 16.6-17.0 s.
    m = _CROSSING()
    assert m["collisions"] == 0 and m["certificate"]["ok"]


def _escape_between(monkeypatch, flights, actors_at, committed):
    """Drone 0 rests in its cell, accepted; drone 1 gets no new flight, its held one is
    unsafe, no dash passes, and ``flights`` are its flyable attempts. Returns the window
    (4 s, the next re-plan after ``committed`` steps of 0.5 s) and the order the drones
    were planned in."""
    stage = _field_stage()
    args = _field_args()
    args["routes"][0] = [args["routes"][0][0]] * len(args["routes"][0])
    planned = []
    original = FlightStage._plan_one

    def plan_one(self, h, drone, *rest, **kw):
        planned.append(drone.index)
        if drone.index == 1:
            return None, list(flights)
        return original(self, h, drone, *rest, **kw)

    monkeypatch.setattr(FlightStage, "_plan_one", plan_one)
    monkeypatch.setattr(FlightStage, "_dash", lambda self, *a: (None, []))
    win = stage.window(**{**args, "actors_at": actors_at}, committed=committed)
    return win, planned


def _walking_in(t_start, stop):
    """An actor walking along y = 1.5 from x = 6.5 at 3 m/s from ``t_start``, to ``stop``."""

    def actors_at(t):
        t = np.asarray(t, dtype=float)
        x = np.maximum(np.where(t < t_start, 6.5, 6.5 - 3.0 * (t - t_start)), stop)
        return np.stack([x, np.full_like(x, 1.5)], axis=-1)[None]

    return actors_at


def _line(*points, times):
    return PiecewisePolynomial.linear(times, [[x, y, 3.0, 0.0] for x, y in points])


#: Drone 1 flies from its cell into drone 0's (at 0.5, 1.5) in 1.5 s; it meets it at 1.25 s.
_RAM = _line((3.5, 1.5), (0.5, 1.5), (0.5, 1.5), times=[0.0, 1.5, 4.0])


def test_an_escape_that_fails_after_the_next_replan_beats_one_into_an_accepted_drone(
    monkeypatch,
):
    # The actor walks into drone 1's hover spot at 3.8 s, after the next re-plan (2 s).
    # One attempt rams drone 0 at 1.25 s and clears the actor; the other clears drone 0
    # and touches the actor at 4.0 s. The second is flown and drone 0 keeps its flight.
    # Ranked against the held drones only (none), the first would be, and drone 0 be
    # planned again around it (issue 16's crossing scene at 20 %, seed 1).
    late = _line((3.5, 1.5), (3.0, 1.5), times=[0.0, 4.0])
    win, planned = _escape_between(monkeypatch, [_RAM, late], _walking_in(3.0, -10.0), 4)
    f0, f1 = win.flights
    assert f1.source == "escape" and f1.spline is late and not f1.certified
    assert planned == [0, 1] and f0.certified and f0.source != "held"


def test_an_escape_into_an_accepted_drone_beats_one_an_actor_runs_over_before_the_replan(
    monkeypatch,
):
    # Now the next re-plan is at 3 s, and the actor reaches drone 1's spot at 2.3 s (too
    # late to put drone 1 first) and stops at x = 2.5. The attempt that sidesteps it
    # slowly is caught at about 2.4 s, before the re-plan; the one into drone 0 clears
    # the actor, and drone 0, which can make way, is planned again.
    slow = _line((3.5, 1.5), (3.5, 1.0), times=[0.0, 4.0])
    win, planned = _escape_between(monkeypatch, [slow, _RAM], _walking_in(1.5, 2.5), 6)
    f0, f1 = win.flights
    assert f1.source == "escape" and f1.spline is _RAM and f1.certified
    assert planned == [0, 1, 0]
