"""Tests of task creation: the lattice, the filters, the quality score, the tracks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.scene import Actor, Camera, Drones, Lattice, Scene
from filmplan.viewpoints import (
    REJECT_REASONS,
    SIGHT_MARGIN,
    Viewpoint,
    ViewpointSet,
    future_positions,
    lattice,
    make_viewpoints,
    ring_viewpoints,
    shot_preference,
    viewpoint_track,
    viewpoint_tracks,
)

DEFAULT_LATTICE, DEFAULT_CAMERA = Lattice(), Camera()


def _scene(rows, actors, lat=DEFAULT_LATTICE, camera=DEFAULT_CAMERA, altitude=(2.0, 6.0)):
    grid = Grid.from_rows(rows)
    acts = tuple(Actor(id=f"a{k}", waypoints=[[0.0, x, y]]) for k, (x, y) in enumerate(actors))
    drones = Drones(ids=("d1",), starts=[[0.5, 0.5]], altitude=altitude)
    return Scene(name="t", grid=grid, drones=drones, actors=acts, camera=camera, lattice=lat)


def _open(w, h):
    return ["." * w] * h


def _with_blocked(w, h, cells):
    rows = [list("." * w) for _ in range(h)]
    for i, j in cells:
        rows[j][i] = "@"
    return ["".join(r) for r in rows]


def _xy(scene):
    return np.array([a.position(0.0) for a in scene.actors])


def _passable(scene):
    return scene.grid.clear_of_obstacles(scene.drones.radius)


# Four points around the actor, 5 m away at 30 deg: horizontal 4.33 m, altitude 2.5 m.
CROSS = Lattice(yaw_bins=4, tilt_deg=(30.0,), distances=(5.0,))


def _validate(scene, vps, xy, passable):
    """Independent check of every survivor against the filters and the coverage rule."""
    grid, cam = scene.grid, scene.camera
    seen = set()
    counts = [0] * len(scene.actors)
    for v in vps.viewpoints:
        assert (v.actor, v.vertex) not in seen
        seen.add((v.actor, v.vertex))
        counts[v.actor] += 1
        cx, cy = grid.center(v.vertex)
        assert v.position[:2] == (cx, cy)
        assert v.position[2] == pytest.approx(v.distance * math.sin(v.tilt))
        assert scene.drones.altitude[0] <= v.position[2] <= scene.drones.altitude[1]
        assert passable[v.vertex]
        ax, ay = xy[v.actor]
        assert v.offset == pytest.approx((cx - ax, cy - ay))
        assert cam.min_range <= math.hypot(cx - ax, cy - ay) <= cam.max_range
        assert grid.line_of_sight((cx, cy), (ax, ay), SIGHT_MARGIN)
        assert 0.0 <= v.quality <= 1.0
        assert v.bearing == pytest.approx(math.atan2(cy - ay, cx - ax))
        assert v.actor in v.covers
        yaw = math.atan2(ay - cy, ax - cx)
        for b, (bx, by) in enumerate(xy):
            d = math.hypot(bx - cx, by - cy)
            off = abs(math.remainder(math.atan2(by - cy, bx - cx) - yaw, 2 * math.pi))
            films = (
                cam.min_range <= d <= cam.max_range
                and off <= cam.half_fov + 1e-12
                and grid.line_of_sight((cx, cy), (bx, by))
            )
            assert (b in v.covers) == films
        for b, a in enumerate(scene.actors):
            assert math.hypot(xy[b][0] - cx, xy[b][1] - cy) >= a.radius + scene.drones.radius
    assert tuple(counts) == vps.per_actor
    assert [r for r, _ in vps.rejected] == list(REJECT_REASONS)
    assert sum(n for _, n in vps.rejected) + len(vps.viewpoints) == vps.candidates
    assert [v.actor for v in vps.viewpoints] == sorted(v.actor for v in vps.viewpoints)


# --------------------------------------------------------------------------- lattice
def test_lattice_has_576_points_with_paper_coordinates():
    pts = lattice(Lattice())
    assert pts.shape == (576, 6)
    assert not pts.flags.writeable
    # k = (i_yaw * 6 + i_tilt) * 6 + i_dist
    yaw, tilt, d, dx, dy, dz = pts[0]
    assert (yaw, d) == (0.0, 1.5)
    assert tilt == pytest.approx(math.radians(10))
    assert (dx, dy, dz) == pytest.approx(
        (1.5 * math.cos(math.radians(10)), 0.0, 1.5 * math.sin(math.radians(10)))
    )
    yaw, tilt, d, dx, dy, dz = pts[(4 * 6 + 2) * 6 + 3]  # yaw 90 deg, tilt 40 deg, 6 m
    assert yaw == pytest.approx(math.pi / 2) and d == 6.0
    assert (dx, dy, dz) == pytest.approx(
        (0.0, 6 * math.cos(math.radians(40)), 6 * math.sin(math.radians(40))), abs=1e-12
    )
    yaw, tilt, d, dx, dy, dz = pts[-1]  # yaw 337.5 deg, tilt 85 deg, 9 m
    assert yaw == pytest.approx(math.radians(337.5))
    h = 9 * math.cos(math.radians(85))
    assert (dx, dy, dz) == pytest.approx(
        (h * math.cos(yaw), h * math.sin(yaw), 9 * math.sin(math.radians(85)))
    )
    assert np.allclose(np.hypot(np.hypot(pts[:, 3], pts[:, 4]), pts[:, 5]), pts[:, 2])


def test_lattice_follows_a_custom_lattice():
    pts = lattice(CROSS)
    assert pts.shape == (4, 6)
    assert pts[:, 0] == pytest.approx([0, math.pi / 2, math.pi, 3 * math.pi / 2])
    assert pts[1, 3:] == pytest.approx([0.0, 5 * math.cos(math.pi / 6), 2.5], abs=1e-12)


# --------------------------------------------------------------------------- filters
def test_open_map_keeps_all_four_cross_points():
    s = _scene(_open(13, 13), [(6.5, 6.5)], lat=CROSS)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert vps.per_actor == (4,)
    assert [v.vertex for v in vps.viewpoints] == [
        s.grid.vertex(10, 6),
        s.grid.vertex(6, 10),
        s.grid.vertex(2, 6),
        s.grid.vertex(6, 2),
    ]
    v = vps.viewpoints[0]
    assert v.position == pytest.approx((10.5, 6.5, 2.5))
    assert v.offset == (4.0, 0.0)
    assert v.bearing == 0.0
    assert (v.yaw, v.distance) == (0.0, 5.0)
    assert v.quality == pytest.approx(shot_preference(math.radians(30), 4.0, s))
    _validate(s, vps, _xy(s), _passable(s))


def test_viewpoint_behind_a_wall_is_rejected_as_occluded():
    # The east point lands on cell (10, 6); a block at (8, 6) hides the actor from it.
    s = _scene(_with_blocked(13, 13, [(8, 6)]), [(6.5, 6.5)], lat=CROSS)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert vps.rejected_for("occluded") == 1
    assert s.grid.vertex(10, 6) not in [v.vertex for v in vps.viewpoints]
    assert vps.per_actor == (3,)
    _validate(s, vps, _xy(s), _passable(s))


def test_viewpoint_in_a_blocked_cell_is_rejected_as_blocked():
    s = _scene(_with_blocked(13, 13, [(10, 6)]), [(6.5, 6.5)], lat=CROSS)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert vps.rejected_for("blocked") == 1 and vps.per_actor == (3,)
    # A cell the caller marks impassable (e.g. too near an obstacle) is blocked as well.
    s = _scene(_open(13, 13), [(6.5, 6.5)], lat=CROSS)
    passable = _passable(s).copy()
    passable[s.grid.vertex(6, 10)] = False
    vps = make_viewpoints(s, 0.0, _xy(s), passable)
    assert vps.rejected_for("blocked") == 1
    assert s.grid.vertex(6, 10) not in [v.vertex for v in vps.viewpoints]


def test_outside_altitude_range_and_actor_filters_count_in_order():
    # Actor near the west edge: the west point (x = 2.17 - 4.33 < 0) is outside.
    s = _scene(_open(13, 13), [(2.5, 6.5)], lat=CROSS)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert vps.rejected_for("outside") == 1 and vps.per_actor == (3,)
    # Altitude 2.5 m outside the band [3, 6]: all four rejected for altitude first.
    s = _scene(_open(13, 13), [(6.5, 6.5)], lat=CROSS, altitude=(3.0, 6.0))
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert vps.rejected_for("altitude") == 4 and vps.viewpoints == ()
    # Range measured from the cell centre: 4 m, outside [4.5, 8].
    s = _scene(_open(13, 13), [(6.5, 6.5)], lat=CROSS, camera=Camera(min_range=4.5))
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert vps.rejected_for("range") == 4
    # A second actor standing on the east point's cell.
    s = _scene(_open(13, 13), [(6.5, 6.5), (10.4, 6.6)], lat=CROSS)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert s.grid.vertex(10, 6) not in [v.vertex for v in vps.of_actor(0)]
    assert vps.rejected_for("actor") >= 1
    _validate(s, vps, _xy(s), _passable(s))


def test_duplicates_on_one_cell_keep_the_best_quality():
    # Tilts listed 50, 10, 30 deg: span [10, 50], so 30 deg is the preferred middle.
    # East: (50 deg, 6.5 m) -> x = 10.68 and (30 deg, 5 m) -> x = 10.83 share cell (10, 6).
    lat = Lattice(yaw_bins=1, tilt_deg=(50.0, 10.0, 30.0), distances=(5.0, 6.5))
    s = _scene(_open(15, 13), [(6.5, 6.5)], lat=lat)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    on_cell = [v for v in vps.viewpoints if v.vertex == s.grid.vertex(10, 6)]
    assert len(on_cell) == 1
    assert on_cell[0].tilt == pytest.approx(math.radians(30)) and on_cell[0].distance == 5.0
    assert vps.rejected_for("duplicate") == 1
    # Equal quality: the earlier lattice point is kept.
    lat = Lattice(yaw_bins=1, tilt_deg=(30.0,), distances=(5.0, 5.1))
    s = _scene(_open(15, 13), [(6.5, 6.5)], lat=lat)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert [v.distance for v in vps.viewpoints] == [5.0] and vps.rejected_for("duplicate") == 1


def test_covers_follows_the_field_of_view():
    # The east camera of actor 0 sits at (10.5, 6.5) looking west. Actor 1 at (8.5, 7.5) is
    # 26.6 deg off its axis (inside 45 deg); actor 2 at (12.5, 6.5) is behind it.
    s = _scene(_open(15, 13), [(6.5, 6.5), (8.5, 7.5), (12.5, 6.5)], lat=CROSS)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    east = [v for v in vps.of_actor(0) if v.vertex == s.grid.vertex(10, 6)][0]
    assert east.covers == (0, 1)
    _validate(s, vps, _xy(s), _passable(s))
    wide = _scene(
        _open(15, 13), [(6.5, 6.5), (8.5, 7.5), (12.5, 6.5)], lat=CROSS, camera=Camera(fov_deg=360)
    )
    vps = make_viewpoints(wide, 0.0, _xy(wide), _passable(wide))
    east = [v for v in vps.of_actor(0) if v.vertex == wide.grid.vertex(10, 6)][0]
    assert east.covers == (0, 1, 2)


# --------------------------------------------------------------------------- quality
def test_quality_drops_when_future_positions_are_occluded():
    # The east viewpoint keeps offset (4, 0). At the second future sample the actor is at
    # (6.5, 10.5) and the viewpoint at (10.5, 10.5), with a block at (8, 10) in between.
    s = _scene(_with_blocked(15, 15, [(8, 10)]), [(6.5, 6.5)], lat=CROSS)
    xy, ok = _xy(s), _passable(s)
    still = np.array([[[6.5, 6.5], [6.5, 6.5]]])
    moving = np.array([[[6.5, 6.5], [6.5, 10.5]]])
    east = s.grid.vertex(10, 6)
    q_now = {v.vertex: v.quality for v in make_viewpoints(s, 0.0, xy, ok).viewpoints}
    q_still = {v.vertex: v.quality for v in make_viewpoints(s, 0.0, xy, ok, still).viewpoints}
    q_moving = {v.vertex: v.quality for v in make_viewpoints(s, 0.0, xy, ok, moving).viewpoints}
    assert q_still == q_now
    assert q_moving[east] == pytest.approx(q_still[east] / 2)
    assert q_moving[east] < q_still[east]
    # Leaving the map counts as lost too.
    away = np.array([[[6.5, 6.5], [6.5, 14.9]]])
    q_away = {v.vertex: v.quality for v in make_viewpoints(s, 0.0, xy, ok, away).viewpoints}
    assert q_away[s.grid.vertex(6, 10)] == pytest.approx(q_still[s.grid.vertex(6, 10)] / 2)


def test_shot_preference_prefers_the_middle():
    s = _scene(_open(5, 5), [(2.5, 2.5)])
    mid = shot_preference(math.radians(47.5), 4.5, s)
    assert mid == pytest.approx(1.0)
    assert shot_preference(math.radians(10), 1.0, s) == pytest.approx(0.25)
    assert 0.25 <= shot_preference(math.radians(70), 7.0, s) < mid


@settings(max_examples=25)
@given(seed=st.integers(0, 10_000), n_actors=st.integers(1, 3), moving=st.booleans())
def test_random_maps_give_valid_viewpoints(seed, n_actors, moving):
    rng = np.random.default_rng(seed)
    grid = Grid.random(16, 16, 0.15, rng)
    free = grid.free_vertices()
    acts = []
    for k, v in enumerate(rng.choice(free, size=n_actors, replace=False)):
        x, y = grid.center(int(v))
        x2, y2 = grid.center(int(rng.choice(free)))
        acts.append(
            Actor(id=f"a{k}", waypoints=[[0, x, y], [10, x2, y2]] if moving else [[0, x, y]])
        )
    s = Scene(
        name="r", grid=grid, drones=Drones(ids=("d1",), starts=[[0.5, 0.5]]), actors=tuple(acts)
    )
    xy, ok = _xy(s), _passable(s)
    fut = future_positions(s, 0.0)
    vps = make_viewpoints(s, 0.0, xy, ok, fut)
    assert vps.candidates == 576 * n_actors
    _validate(s, vps, xy, ok)
    assert make_viewpoints(s, 0.0, xy, ok, fut) == vps  # deterministic
    ring = ring_viewpoints(s, 0.0, xy, ok)
    assert ring.candidates == 12 * n_actors
    _validate(s, ring, xy, ok)


def test_future_positions_samples_the_paper_horizon():
    s = _scene(_open(20, 5), [(1.5, 2.5)])
    s = Scene(
        name="t",
        grid=s.grid,
        drones=s.drones,
        actors=(Actor(id="a", waypoints=[[0, 1.5, 2.5], [10, 11.5, 2.5]]),),
    )
    fut = future_positions(s, 0.0)
    assert fut.shape == (1, 5, 2)
    assert fut[0, :, 0] == pytest.approx([3.5, 5.5, 7.5, 9.5, 11.5])


# --------------------------------------------------------------------------- ring
def test_ring_viewpoints_are_the_papers_twelve_points():
    s = _scene(_open(20, 20), [(10.5, 10.5)])
    vps = ring_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert vps.candidates == 12 and vps.per_actor == (12,)
    assert all(v.position[2] == 4.0 for v in vps.viewpoints)  # middle of [2, 6]
    assert [v.yaw for v in vps.viewpoints] == pytest.approx([k * math.pi / 6 for k in range(12)])
    for v in vps.viewpoints:
        assert math.hypot(v.distance * math.cos(v.tilt), 0) == pytest.approx(4.5)  # mid range
        assert math.hypot(*v.offset) == pytest.approx(4.5, abs=0.75)
    with pytest.raises(SceneError, match="n_ring must be a positive integer, got 0"):
        ring_viewpoints(s, 0.0, _xy(s), _passable(s), n_ring=0)
    with pytest.raises(SceneError, match="radius must be positive, got -1"):
        ring_viewpoints(s, 0.0, _xy(s), _passable(s), radius=-1)


def test_bad_inputs_are_rejected_with_a_message():
    s = _scene(_open(13, 13), [(6.5, 6.5)], lat=CROSS)
    with pytest.raises(
        SceneError, match=r"actor_xy must have shape \(1, 2\) for 1 actors, got \(2,\)"
    ):
        make_viewpoints(s, 0.0, np.array([6.5, 6.5]), _passable(s))
    with pytest.raises(SceneError, match="passable must be a flat bool mask of 169 vertices"):
        make_viewpoints(s, 0.0, _xy(s), np.ones(10, dtype=bool))
    with pytest.raises(SceneError, match=r"future_xy must have shape \(1, S, 2\), got \(5, 2\)"):
        make_viewpoints(s, 0.0, _xy(s), _passable(s), np.zeros((5, 2)))


def test_viewpoint_sets_are_frozen():
    s = _scene(_open(13, 13), [(6.5, 6.5)], lat=CROSS)
    vps = make_viewpoints(s, 0.0, _xy(s), _passable(s))
    assert isinstance(vps, ViewpointSet) and isinstance(vps.viewpoints[0], Viewpoint)
    with pytest.raises(AttributeError):
        vps.viewpoints[0].vertex = 3  # type: ignore[misc]
    assert vps.viewpoints[0].target((1.0, 2.0)) == (5.0, 2.0)


# --------------------------------------------------------------------------- tracks
def _vp(grid, vertex, offset):
    x, y = grid.center(vertex)
    return Viewpoint(
        actor=0,
        yaw=0.0,
        tilt=0.5,
        distance=5.0,
        vertex=vertex,
        position=(x, y, 3.0),
        offset=offset,
        bearing=0.0,
        quality=1.0,
        covers=(0,),
    )


def _steps_ok(grid, track):
    return all(b == a or b in grid.neighbours(a) for a, b in zip(track, track[1:], strict=False))


def test_track_equals_the_ideal_track_when_followable():
    g = Grid.from_rows(_open(20, 8))
    ok = g.clear_of_obstacles(0.25)
    xs = 2.5 + 0.8 * np.arange(12)  # 0.8 cells a step, slower than the drone
    fut = np.column_stack([xs, np.full(12, 3.5)])
    vp = _vp(g, g.vertex_of(2.5 + 3.0, 3.5 + 1.0), (3.0, 1.0))
    track = viewpoint_track(g, vp, fut, ok)
    assert track == tuple(g.vertex_of(x + 3.0, 4.5) for x in xs)
    assert _steps_ok(g, track)


def test_track_chases_an_actor_faster_than_the_drones():
    g = Grid.from_rows(_open(40, 5))
    ok = g.clear_of_obstacles(0.25)
    xs = 2.5 + 2.5 * np.arange(10)  # 2.5 cells a step
    fut = np.column_stack([xs, np.full(10, 2.5)])
    vp = _vp(g, g.vertex_of(4.5, 2.5), (2.0, 0.0))
    track = viewpoint_track(g, vp, fut, ok)
    assert track[0] == vp.vertex and len(track) == 10
    assert _steps_ok(g, track)
    assert [g.cell(v) for v in track] == [(4 + k, 2) for k in range(10)]  # one cell a step


def test_track_avoids_actor_cells_and_impassable_cells():
    g = Grid.from_rows(_open(10, 3))
    ok = g.clear_of_obstacles(0.25)
    fut = np.array([[2.5, 1.5], [3.5, 1.5], [4.5, 1.5]])
    vp = _vp(g, g.vertex(4, 1), (2.0, 0.0))
    # The ideal step 1 is (5, 1); an actor holds it at step 1 (and, held, at step 2).
    track = viewpoint_track(g, vp, fut, ok, [frozenset(), frozenset({g.vertex(5, 1)})])
    assert g.vertex(5, 1) not in track[1:] and _steps_ok(g, track)
    ok2 = ok.copy()
    ok2[g.vertex(5, 1)] = False
    track2 = viewpoint_track(g, vp, fut, ok2)
    assert g.vertex(5, 1) not in track2 and _steps_ok(g, track2)
    # No swap: the actor moves (5, 1) -> (4, 1) while the drone would go (4, 1) -> (5, 1).
    fut3 = np.array([[2.5, 1.5], [3.5, 1.5]])
    vp3 = _vp(g, g.vertex(4, 1), (2.0, 0.0))
    blocked = [frozenset({g.vertex(5, 1)}), frozenset({g.vertex(4, 1)})]
    track3 = viewpoint_track(g, vp3, fut3, ok, blocked)
    assert track3[1] not in (g.vertex(5, 1), g.vertex(4, 1))
    with pytest.raises(SceneError, match="actor_future_xy must be a finite"):
        viewpoint_track(g, vp, np.zeros((0, 2)), ok)


def test_joint_tracks_stay_apart_where_independent_ones_meet():
    g = Grid.from_rows(_open(20, 9))
    ok = g.clear_of_obstacles(0.25)
    # Actor 0 walks east along y = 4.5, actor 1 west along y = 0.5; their viewpoints (2 m
    # behind actor 0, 4 m above actor 1) want the same cells when the actors pass.
    a0 = np.column_stack([2.5 + 0.5 * np.arange(21), np.full(21, 4.5)])
    a1 = np.column_stack([16.5 - 0.5 * np.arange(21), np.full(21, 0.5)])
    v0 = _vp(g, g.vertex_of(0.5, 4.5), (-2.0, 0.0))
    v1 = _vp(g, g.vertex_of(16.5, 4.5), (0.0, 4.0))
    alone = [viewpoint_track(g, v, f, ok) for v, f in ((v0, a0), (v1, a1))]
    assert any(p == q for p, q in zip(*alone, strict=True))  # they would meet
    joint = viewpoint_tracks(g, [v0, v1], [a0, a1], ok)
    assert joint[0] == alone[0]
    assert all(p != q for p, q in zip(*joint, strict=True))
    for k in range(20):  # and never swap
        assert not (joint[0][k] == joint[1][k + 1] and joint[1][k] == joint[0][k + 1])
    assert all(_steps_ok(g, t) for t in joint)
    with pytest.raises(SceneError, match="viewpoints must lie on distinct vertices"):
        viewpoint_tracks(g, [v0, v0], [a0, a0], ok)


def test_track_with_camera_side_steps_an_occluding_pillar():
    """Without the camera the track stares into the pillar at (3, 1)-(3, 2) for two steps;
    with it the drone waits where it still sees the actor, and loses it for one step only
    (at step 6 no cell within reach sees past the pillar)."""
    import math

    from filmplan.scene import Camera
    from filmplan.viewpoints import Viewpoint, viewpoint_track

    g = Grid.from_rows(["........", "...@....", "...@....", "........", "........"])
    cam = Camera(fov_deg=90, min_range=1.0, max_range=8.0)
    fut = np.column_stack([np.linspace(0.5, 6.5, 13), np.full(13, 0.5)])
    v = Viewpoint(
        actor=0,
        yaw=math.pi / 2,
        tilt=0.5,
        distance=3.0,
        vertex=g.vertex(0, 3),
        position=(0.5, 3.5, 2.0),
        offset=(0.0, 3.0),
        bearing=math.pi / 2,
        quality=1.0,
        covers=(0,),
    )
    free = ~g.blocked.ravel()

    def sees(track):
        return [
            1.0 <= math.dist(g.center(c), fut[k]) <= 8.0
            and g.line_of_sight(g.center(c), tuple(fut[k]))
            for k, c in enumerate(track)
        ]

    plain = viewpoint_track(g, v, fut, free)
    aware = viewpoint_track(g, v, fut, free, camera=cam)
    assert [k for k, ok in enumerate(sees(plain)) if not ok] == [5, 6]
    assert [k for k, ok in enumerate(sees(aware)) if not ok] == [6]
    assert all(
        abs(a % 8 - b % 8) + abs(a // 8 - b // 8) <= 1
        for a, b in zip(aware, aware[1:], strict=False)
    )


@pytest.mark.parametrize("seed", range(6))
def test_tracks_are_each_viewpoint_track_avoiding_the_tracks_before(seed):
    # viewpoint_tracks builds the tracks step by step together; by its definition, track
    # i is viewpoint_track with the base blocks and the cells of tracks 0..i-1 blocked.
    rng = np.random.default_rng(seed)
    g = Grid.random(14, 12, 0.2, rng)
    ok = g.clear_of_obstacles(0.25)
    cam = Camera(fov_deg=90, min_range=1.0, max_range=5.0)
    free = np.flatnonzero(ok)
    starts = rng.choice(free, size=5, replace=False)
    vps, futs = [], []
    for v in starts.tolist():
        cx, cy = g.center(v)
        ax, ay = cx + rng.uniform(-3, 3), cy + rng.uniform(-3, 3)
        vps.append(
            Viewpoint(
                actor=0,
                yaw=0.0,
                tilt=0.5,
                distance=3.0,
                vertex=v,
                position=(cx, cy, 2.0),
                offset=(cx - ax, cy - ay),
                bearing=0.0,
                quality=1.0,
                covers=(0,),
            )
        )
        walk = np.cumsum(rng.normal(0.0, 0.6, (15, 2)), axis=0)
        futs.append(np.array([ax, ay]) + walk - walk[0])
    base = [frozenset(rng.choice(free, size=6).tolist()) for _ in range(10)]
    joint = viewpoint_tracks(g, vps, futs, ok, base, cam)
    taken = [set() for _ in range(15)]
    for vp, fut, track in zip(vps, futs, joint, strict=True):
        blocked = [base[min(k, 9)] | taken[k] for k in range(15)]
        assert track == viewpoint_track(g, vp, fut, ok, blocked, cam)
        for k, v in enumerate(track):
            taken[k].add(v)
    assert len({t for track in joint for t in track}) > 5  # the tracks move
