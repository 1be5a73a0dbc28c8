import math
from dataclasses import replace

import numpy as np
import pytest

from filmplan.collision import (
    FCL_TOLERANCE,
    ObstacleWorld,
    Violation,
    _segment_to_vertical,
    certify,
    merge_blocked_cells,
)
from filmplan.errors import SceneError
from filmplan.grid import Grid


def _traj(points, t=None, z=1.0):
    """(1, T, 4) samples [t, x, y, z] through 2D or 3D points, 1 s apart by default."""
    p = np.asarray(points, dtype=float)
    if p.shape[1] == 2:
        p = np.column_stack([p, np.full(len(p), z)])
    t = np.arange(len(p), dtype=float) if t is None else np.asarray(t, dtype=float)
    return np.column_stack([t, p])[None]


def _cells_of(rects, shape):
    count = np.zeros(shape, dtype=int)
    for i0, j0, i1, j1 in rects:
        count[j0:j1, i0:i1] += 1
    return count


# ----------------------------------------------------------------- box merging
def test_merge_l_shape_and_block_known_counts():
    l_shape = Grid.from_rows(["@...", "@...", "@@@."])
    assert merge_blocked_cells(l_shape.blocked) == ((0, 0, 1, 2), (0, 2, 3, 3))
    block = Grid.from_rows([".....", ".@@@.", ".@@@.", "....."])  # 3 wide, 2 tall
    assert merge_blocked_cells(block.blocked) == ((1, 1, 4, 3),)
    both = Grid.from_rows(["@.....", "@..@@@", "@@@@@@", "...@@@"])
    rects = merge_blocked_cells(both.blocked)
    # column 0 rows 0-1, run (3,6) row 1, full row 2, run (3,6) row 3
    assert len(rects) == 4
    assert np.array_equal(_cells_of(rects, both.blocked.shape), both.blocked.astype(int))


@pytest.mark.parametrize("seed", range(5))
def test_merge_covers_exactly_the_blocked_cells(seed):
    g = Grid.random(32, 32, 0.3, np.random.default_rng(seed))
    rects = merge_blocked_cells(g.blocked)
    # Disjoint (no cell counted twice) and exact (blocked cells only).
    assert np.array_equal(_cells_of(rects, g.blocked.shape), g.blocked.astype(int))
    assert len(rects) < g.blocked.sum()


def test_world_boxes_in_metres_and_walls():
    g = Grid.from_rows(["@@.", "@@.", "..."], cell_size=2.0)
    w = ObstacleWorld.from_grid(g, height=7.0)
    assert w.n_boxes == 1 and w.extent == (6.0, 6.0)
    assert np.allclose(w.boxes[0], [0, 0, 0, 4, 4, 7])
    assert len(w.boxes) == 1 + 4 + 1  # box, four walls, ground
    assert len(ObstacleWorld.from_grid(g, ground=False).boxes) == 5
    assert w.boxes.flags.writeable is False
    with pytest.raises(SceneError, match="height must be a positive"):
        ObstacleWorld.from_grid(g, height=0.0)


# ----------------------------------------------------------------- obstacles
CROSS = Grid.from_rows(["...", ".@.", "..."])  # cell (1, 1) covers [1, 2] x [1, 2]


def test_corner_graze_between_samples_is_caught():
    w = ObstacleWorld.from_grid(CROSS)
    r = 0.2
    # Interval 1 runs from (0.5, 1.7) to (1.7, 0.5): it cuts the corner (1, 1), while
    # every sample is 0.5 m from the box.
    tr = _traj([(0.5, 2.5), (0.5, 1.7), (1.7, 0.5)])
    sample_clear = w.point_distances(tr[0, :, 1:]).min(axis=1) - r
    assert np.all(sample_clear > 0.25)  # a sample-only check passes
    c = certify(w, tr, r)
    assert not c.ok
    assert [(v.kind, v.drone, v.other, v.k) for v in c.violations] == [("obstacle", 0, -1, 1)]
    # First contact: the sphere reaches x = 1 - r at x = 0.8, i.e. s = 0.25 of interval 1.
    assert c.violations[0].t == pytest.approx(1.25, abs=1e-6)
    # fcl penetration of the capsule: the axis passes 0.2/sqrt(2) inside the corner.
    assert c.violations[0].clearance == pytest.approx(-(0.2 + 0.2 / np.sqrt(2)), abs=1e-3)
    assert c.min_obstacle_clearance == pytest.approx(c.violations[0].clearance)


def test_clear_trajectory_known_clearance_and_margin():
    w = ObstacleWorld.from_grid(CROSS)
    tr = _traj([(0.5, 0.5), (1.5, 0.5), (2.5, 0.5)], z=1.0)
    c = certify(w, tr, 0.2)
    assert c.ok and c.violations == ()
    # 0.5 m to the box and to the south wall, minus the radius.
    assert c.min_obstacle_clearance == pytest.approx(0.3, abs=1e-6)
    assert c.runtime_s > 0
    tight = certify(w, tr, 0.2, margin=0.35)
    assert not tight.ok and {v.k for v in tight.violations} == {0, 1}
    assert all(v.clearance == pytest.approx(0.3, abs=1e-6) for v in tight.violations)


def test_flying_above_the_boxes_is_clear():
    w = ObstacleWorld.from_grid(CROSS, height=3.0)
    tr = _traj([(0.5, 0.5, 4.0), (2.5, 2.5, 4.0)])
    c = certify(w, tr, 0.2)
    # Over the box top: 4 - 3 - 0.2 (the walls are sqrt(0.5^2 + 1) away).
    assert c.ok and c.min_obstacle_clearance == pytest.approx(0.8, abs=FCL_TOLERANCE)


def test_leaving_the_map_is_a_violation():
    w = ObstacleWorld.from_grid(CROSS)
    out = certify(w, _traj([(0.5, 0.5), (-1.5, 0.5)]), 0.2)
    assert not out.ok and out.violations[0][:4] == ("obstacle", 0, -1, 0)
    # Entirely beyond the walls: still caught by the map footprint.
    far = certify(w, _traj([(-500.0, 0.5), (-501.0, 0.5)]), 0.2)
    assert not far.ok and far.violations[0].kind == "obstacle"
    ground = certify(w, _traj([(0.5, 0.5, 1.0), (0.5, 2.5, 0.1)]), 0.2)
    assert not ground.ok


def test_prefilter_never_hides_a_collision():
    """Oracle: fcl on every segment, no pre-filter."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        g = Grid.random(12, 12, 0.15, rng)
        w = ObstacleWorld.from_grid(g, height=3.0)
        pts = rng.uniform([0.2, 0.2, 0.3], [11.8, 11.8, 3.5], size=(2, 3))
        t = np.linspace(0.0, 1.0, 30)
        path = pts[0] + t[:, None] * (pts[1] - pts[0])
        path += 0.3 * np.sin(6 * t)[:, None]
        path[:, :2] = np.clip(path[:, :2], 0.01, 11.99)
        tr = np.column_stack([t, path])[None]
        c = certify(w, tr, 0.25)
        clear = [w.segment_clearance(path[k], path[k + 1], 0.25) for k in range(len(t) - 1)]
        hit = {k for k in range(len(t) - 1) if w.segment_collides(path[k], path[k + 1], 0.25)}
        expect = {k for k in range(len(t) - 1) if clear[k] < FCL_TOLERANCE}
        assert hit <= expect
        assert {v.k for v in c.violations} == expect
        assert c.min_obstacle_clearance == pytest.approx(min(clear), abs=1e-6)
        # The capsules are oriented right: dense exact point distances agree with fcl.
        s = np.linspace(0.0, 1.0, 201)
        for k in range(len(t) - 1):
            pts = path[k] + s[:, None] * (path[k + 1] - path[k])
            dense = w.point_distances(pts).min() - 0.25
            if clear[k] > 0:
                step = np.linalg.norm(path[k + 1] - path[k]) / 200
                assert clear[k] - FCL_TOLERANCE <= dense <= clear[k] + step  # fcl GJK tolerance


@pytest.mark.parametrize("seed", range(3))
def test_near_boxes_give_the_certificate_of_all_boxes(seed, monkeypatch):
    # The point-box distances over the boxes near each drone's samples (and over all
    # of them when that could change a minimum) give the certificate of all boxes,
    # to the bit: flights through clutter, across open ground far from every box
    # (the fall-back), and several drones in one call.
    import filmplan.collision as collision

    rng = np.random.default_rng(seed)
    g = Grid.random(80, 30, 0.12, rng)
    g = Grid(blocked=g.blocked & (np.arange(80)[None, :] < 20))  # open ground on the right
    w = ObstacleWorld.from_grid(g, height=3.0)
    t = np.linspace(0.0, 4.0, 60)
    flights = []
    for lo, hi, z in (((0.3, 0.3), (19.7, 29.7), 1.0), ((45.0, 10.0), (60.0, 20.0), 5.0)) * 2:
        a, b = rng.uniform(lo, hi, size=(2, 2))
        path = a + t[:, None] / 4.0 * (b - a) + 0.4 * np.sin(3 * t)[:, None]
        flights.append(np.column_stack([t, path, np.full(len(t), z)]))  # z = 5: 5 m up
    drones = np.stack(flights)
    calls = []
    distances = collision.ObstacleWorld.point_distances

    def recorded(self, points, boxes=None):
        calls.append(boxes is None)
        return distances(self, points, boxes)

    monkeypatch.setattr(collision.ObstacleWorld, "point_distances", recorded)
    near = certify(w, drones, 0.25)
    assert True in calls and False in calls  # both ways were taken
    monkeypatch.setattr(collision, "NEAR_BOXES", math.inf)
    everything = certify(w, drones, 0.25)
    assert replace(near, runtime_s=0.0) == replace(everything, runtime_s=0.0)
    assert near.min_obstacle_clearance < 0.5  # some flight comes close to a box


def test_vertical_descent_onto_a_box_top():
    w = ObstacleWorld.from_grid(CROSS, height=3.0)
    down = certify(w, _traj([(1.5, 1.5, 5.0), (1.5, 1.5, 2.0)]), 0.2)
    assert [v[:4] for v in down.violations] == [("obstacle", 0, -1, 0)]
    assert down.violations[0].t == pytest.approx(0.6, abs=1e-6)  # z = 3.2 at s = 0.6
    up = certify(w, _traj([(1.5, 1.5, 5.0), (1.5, 1.5, 8.0)]), 0.2)
    assert up.ok and up.min_obstacle_clearance == pytest.approx(1.8, abs=FCL_TOLERANCE)


# ----------------------------------------------------------------- moving pairs
EMPTY = Grid.from_rows(["....", "....", "....", "...."])


def test_drones_crossing_between_samples_are_caught():
    w = ObstacleWorld.from_grid(EMPTY)
    a = _traj([(0.5, 2.0), (3.5, 2.0)])
    b = _traj([(2.0, 0.5), (2.0, 3.5)])
    drones = np.concatenate([a, b])
    # At the samples they are 2.12 m apart; at t = 0.5 s both are at (2, 2).
    assert np.linalg.norm(drones[0, :, 1:] - drones[1, :, 1:], axis=1).min() > 2.0
    c = certify(w, drones, 0.2)
    assert [v[:4] for v in c.violations] == [("drone", 0, 1, 0)]
    assert c.violations[0].t == pytest.approx(0.5)
    assert c.violations[0].clearance == pytest.approx(-0.4)
    assert c.min_drone_separation == pytest.approx(0.0)
    b[0, :, 3] = 2.0  # one metre higher: exact closest approach 1 m
    c = certify(w, np.concatenate([a, b]), 0.2)
    assert c.ok and c.min_drone_separation == pytest.approx(1.0)


def test_drone_through_actor_path_between_samples_is_caught():
    w = ObstacleWorld.from_grid(EMPTY)
    drone = _traj([(0.5, 2.0), (3.5, 2.0)], z=1.0)
    actor = np.array([[[0.0, 2.0, 0.5], [1.0, 2.0, 3.5]]])
    c = certify(w, drone, 0.2, actor, 0.3, actor_height=2.0)
    assert [v[:4] for v in c.violations] == [("actor", 0, 0, 0)]
    assert c.violations[0].t == pytest.approx(0.5)
    assert c.min_actor_clearance == pytest.approx(-0.5)
    # At z = 5 the drone passes over the head: axis top 2 - 0.3 = 1.7, gap 3.3 - 0.5.
    high = certify(w, _traj([(0.5, 2.0), (3.5, 2.0)], z=5.0), 0.2, actor, 0.3)
    assert high.ok and high.min_actor_clearance == pytest.approx(2.8)


def test_segment_to_vertical_matches_dense_sampling():
    rng = np.random.default_rng(3)
    p0 = rng.uniform(-2, 2, (300, 3))
    p1 = p0 + rng.uniform(-2, 2, (300, 3)) * (rng.random((300, 1)) > 0.1)  # some hover
    top = rng.uniform(0, 2, 300) * (rng.random(300) > 0.1)  # some zero-length axes
    dist, _ = _segment_to_vertical(p0, p1, top)
    s = np.linspace(0, 1, 2001)
    pts = p0[:, None] + s[None, :, None] * (p1 - p0)[:, None]
    z = np.clip(pts[..., 2], 0.0, top[:, None])
    brute = np.sqrt(pts[..., 0] ** 2 + pts[..., 1] ** 2 + (pts[..., 2] - z) ** 2).min(axis=1)
    assert np.all(dist <= brute + 1e-9)
    assert np.allclose(dist, brute, atol=2e-3)


# ----------------------------------------------------------------- input errors
def test_bad_input_messages():
    w = ObstacleWorld.from_grid(EMPTY)
    with pytest.raises(SceneError, match=r"drones must have shape \(m, T, 4\)"):
        certify(w, np.zeros((1, 5, 3)), 0.2)
    with pytest.raises(SceneError, match="strictly increasing"):
        certify(w, np.zeros((1, 3, 4)), 0.2)
    tr = _traj([(0.5, 0.5), (1.5, 0.5)])
    with pytest.raises(SceneError, match="same times"):
        certify(w, np.concatenate([tr, _traj([(0.5, 0.5), (1.5, 0.5)], t=[0, 2])]), 0.2)
    with pytest.raises(SceneError, match="actors must have shape"):
        certify(w, tr, 0.2, np.zeros((1, 3, 3)), 0.3)
    with pytest.raises(SceneError, match="drone_radius must be finite"):
        certify(w, tr, -0.1)
    assert isinstance(certify(w, tr, 0.2).violations, tuple)
    assert Violation("drone", 0, 1, 2, 0.5, -0.1) == ("drone", 0, 1, 2, 0.5, -0.1)


# ----------------------------------------------------------------- planar and focus
def _still(x, y, z, n=3):
    """(1, n, 4) samples of a drone hovering at (x, y, z), 1 s apart."""
    return _traj([(x, y, z)] * n)


def test_planar_flags_drones_stacked_at_different_altitudes():
    w = ObstacleWorld.from_grid(EMPTY)
    drones = np.concatenate([_still(1.5, 1.5, 2.0), _still(1.7, 1.5, 4.0)])
    spatial = certify(w, drones, 0.2)
    assert spatial.ok
    assert spatial.min_drone_separation == pytest.approx(np.hypot(0.2, 2.0))
    flat = certify(w, drones, 0.2, planar=True)
    assert not flat.ok
    assert [v[:4] for v in flat.violations] == [("drone", 0, 1, 0), ("drone", 0, 1, 1)]
    assert all(v.clearance == pytest.approx(0.2 - 0.4) for v in flat.violations)
    assert flat.min_drone_separation == pytest.approx(0.2)  # horizontal


def test_planar_flags_a_drone_above_an_actor():
    w = ObstacleWorld.from_grid(EMPTY)
    actor = np.array([[[0.0, 2.0, 2.0], [1.0, 2.0, 2.0], [2.0, 2.0, 2.0]]])
    above = _still(2.0, 2.3, 5.0)
    spatial = certify(w, above, 0.2, actor, 0.3)
    assert spatial.ok  # 3 m over the 2 m actor
    flat = certify(w, above, 0.2, actor, 0.3, planar=True)
    assert [v[:4] for v in flat.violations] == [("actor", 0, 0, 0), ("actor", 0, 0, 1)]
    assert flat.min_actor_clearance == pytest.approx(0.3 - 0.5)


def test_planar_does_not_change_obstacle_checks():
    w = ObstacleWorld.from_grid(CROSS, height=3.0)
    over = _traj([(0.5, 1.5, 4.0), (2.5, 1.5, 4.0)])  # over the box at (1, 1)
    assert certify(w, over, 0.2, planar=True).ok
    low = _traj([(0.5, 1.5, 1.0), (2.5, 1.5, 1.0)])
    assert not certify(w, low, 0.2, planar=True).ok


def _three_drones():
    # Drones 0 and 1 overlap; drone 2 is clear of both but grazes the pillar of CROSS
    # (cell (1, 1) = [1, 2] x [1, 2]) and an actor.
    d0 = _still(0.5, 0.5, 1.0)
    d1 = _still(0.7, 0.5, 1.0)
    d2 = _traj([(2.5, 2.5), (2.15, 1.5), (2.5, 0.5)])
    actor = np.array([[[0.0, 2.6, 2.5], [1.0, 2.6, 2.9], [2.0, 2.6, 2.9]]])
    return np.concatenate([d0, d1, d2]), actor


def test_focus_reports_only_pairs_with_the_focus_drone():
    w = ObstacleWorld.from_grid(CROSS)
    drones, actor = _three_drones()
    full = certify(w, drones, 0.2, actor, 0.3)
    kinds = {(v.kind, v.drone, v.other) for v in full.violations}
    assert kinds == {("drone", 0, 1), ("obstacle", 2, -1), ("actor", 2, 0)}
    # Drone 2 alone: its obstacle and actor violations, numbered as drone 2; the 0-1 pair
    # is taken as already certified.
    two = certify(w, drones, 0.2, actor, 0.3, focus=2)
    assert {(v.kind, v.drone, v.other) for v in two.violations} == {
        ("obstacle", 2, -1),
        ("actor", 2, 0),
    }
    assert [v for v in full.violations if v.drone == 2] == list(two.violations)
    # Drone 1: only its pair with drone 0, reported from drone 1's side.
    one = certify(w, drones, 0.2, actor, 0.3, focus=1)
    assert [v[:4] for v in one.violations] == [("drone", 1, 0, 0), ("drone", 1, 0, 1)]
    assert one.min_drone_separation == pytest.approx(0.2)
    # Drone 0 in focus sees the same pair; its obstacle clearance is its own.
    zero = certify(w, drones, 0.2, actor, 0.3, focus=0)
    assert {(v.kind, v.drone, v.other) for v in zero.violations} == {("drone", 0, 1)}
    assert zero.min_obstacle_clearance == pytest.approx(0.3, abs=1e-6)
    assert full.min_obstacle_clearance < 0


def test_focus_alone_on_a_clear_drone_is_ok():
    w = ObstacleWorld.from_grid(CROSS)
    drones, _ = _three_drones()
    drones = drones.copy()
    drones[2, :, 1:3] = [2.5, 0.5]  # drone 2 now hovers in a free corner
    c = certify(w, drones, 0.2, focus=2)
    assert c.ok and c.min_drone_separation == pytest.approx(1.8)


def test_focus_must_be_a_drone_index():
    w = ObstacleWorld.from_grid(EMPTY)
    drones = np.concatenate([_still(0.5, 0.5, 1.0), _still(2.5, 0.5, 1.0)])
    with pytest.raises(
        SceneError, match=r"^certify: focus must be a drone index in \[0, 2\), got 2$"
    ):
        certify(w, drones, 0.2, focus=2)
    with pytest.raises(SceneError, match=r"focus must be a drone index in \[0, 2\), got -1"):
        certify(w, drones, 0.2, focus=-1)
