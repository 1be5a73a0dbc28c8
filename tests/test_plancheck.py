"""The plan validator's own hand-made cases, each with a known answer.

``plancheck`` is the oracle for the planner's metrics, so it is checked here against
answers worked out by hand from spec/scene.md, including the half-open cell convention.
"""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import plancheck
import pytest

DT = 0.1
N = 11  # samples: t = 0.0 .. 1.0 s


def times(n: int = N, dt: float = DT) -> np.ndarray:
    return np.round(np.arange(n) * dt, 9)


def drone(did: str, x, y, yaw=0.0, *, radius: float = 0.25, n: int = N) -> dict:
    """A drone whose x, y, yaw are constants or arrays over the ``n`` sample times."""
    t = times(n)
    cols = np.broadcast_arrays(t, x, y, 3.0, yaw)
    return {
        "id": did,
        "radius": radius,
        "max_speed": 2.0,
        "max_accel": 3.0,
        "samples": np.column_stack(cols).tolist(),
    }


def actor(aid: str, x, y, *, radius: float = 0.3, n: int = N) -> dict:
    t = times(n)
    return {
        "id": aid,
        "radius": radius,
        "samples": np.column_stack(np.broadcast_arrays(t, x, y)).tolist(),
    }


def make_plan(
    rows, drones, actors, *, fov=90.0, min_range=1.0, max_range=8.0, cell_size=1.0, metrics=None
) -> dict:
    assignments = [
        {
            "t": 0.0,
            "drone": d["id"],
            "actor": actors[0]["id"] if actors else None,
            "viewpoint": [0.0, 0.0, 3.0],
        }
        for d in drones
    ]
    plan = {
        "format": "filmplan.plan/1",
        "scene": "hand-made",
        "seed": 0,
        "map": {"cell_size": cell_size, "rows": list(rows)},
        "camera": {"fov_deg": fov, "min_range": min_range, "max_range": max_range},
        "drones": drones,
        "actors": actors,
        "assignments": assignments,
        "metrics": {
            "coverage": 0.0,
            "agents_total_cost": 0.0,
            "actors_total_cost": 0.0,
            "nodes_expanded": 0,
            "min_separation": None,
            "collisions": 0,
            "planning_time_s": 0.0,
        },
    }
    if metrics is not None:
        plan["metrics"].update(metrics)
    return plan


OPEN = ["..........", "..........", ".........."]  # 10 x 3, all free


def staring(yaw=0.0, rows=OPEN, **camera) -> dict:
    """Drone at (1.5, 1.5) and actor 4 m east at (5.5, 1.5)."""
    return make_plan(rows, [drone("d1", 1.5, 1.5, yaw)], [actor("a1", 5.5, 1.5)], **camera)


# --------------------------------------------------------------------------- coverage
def test_staring_at_actor_in_range_covers_every_sample():
    assert plancheck.recompute(staring())["coverage"] == 1.0


def test_yawed_away_covers_nothing():
    assert plancheck.recompute(staring(yaw=math.pi))["coverage"] == 0.0


@pytest.mark.parametrize(("yaw", "expected"), [(0.7, 1.0), (-0.7, 1.0), (0.9, 0.0), (-0.9, 0.0)])
def test_field_of_view_is_half_the_fov_either_side(yaw, expected):
    assert plancheck.recompute(staring(yaw=yaw))["coverage"] == expected  # fov/2 = 0.785


@pytest.mark.parametrize("yaw", [math.pi - 0.1, -math.pi + 0.1, 3 * math.pi - 0.1, 5 * math.pi])
def test_bearing_is_wrapped_around_pi(yaw):
    # Actor due west: bearing pi; every yaw here is within 0.1 rad of it once wrapped.
    plan = make_plan(OPEN, [drone("d1", 6.5, 1.5, yaw)], [actor("a1", 2.5, 1.5)])
    assert plancheck.recompute(plan)["coverage"] == 1.0


def test_obstacle_between_blocks_line_of_sight():
    rows = ["..........", "...@......", ".........."]
    assert plancheck.recompute(staring(rows=rows))["coverage"] == 0.0


@pytest.mark.parametrize(
    ("min_range", "max_range", "expected"),
    [(1.0, 8.0, 1.0), (4.0, 8.0, 1.0), (1.0, 4.0, 1.0), (4.5, 8.0, 0.0), (1.0, 3.5, 0.0)],
)
def test_range_bounds_are_inclusive(min_range, max_range, expected):
    plan = staring(min_range=min_range, max_range=max_range)  # distance exactly 4 m
    assert plancheck.recompute(plan)["coverage"] == expected


def test_coverage_counts_actor_time_pairs():
    # Two actors, only one in view: half the pairs are covered.
    plan = make_plan(
        OPEN, [drone("d1", 1.5, 1.5, 0.0)], [actor("a1", 5.5, 1.5), actor("a2", 1.5, 0.5)]
    )
    assert plancheck.recompute(plan)["coverage"] == 0.5
    # An actor that walks out of range half way: covered for t <= 0.5 s (6 of 11 samples).
    x = np.where(times() <= 0.5, 5.5, 9.9)
    plan = make_plan(OPEN, [drone("d1", 1.5, 1.5, 0.0)], [actor("a1", x, 1.5)], max_range=8.0)
    assert plancheck.recompute(plan)["coverage"] == pytest.approx(6 / 11)


def test_any_drone_covers():
    plan = make_plan(
        OPEN,
        [drone("d1", 1.5, 1.5, math.pi), drone("d2", 8.5, 1.5, math.pi)],
        [actor("a1", 5.5, 1.5)],
    )
    assert plancheck.recompute(plan)["coverage"] == 1.0


# --------------------------------------------------------------------------- line of sight
def los(rows, p, q, cell_size=1.0):
    return plancheck.line_of_sight(plancheck.blocked_from_rows(rows), cell_size, p, q)


def test_line_of_sight_half_open_edges():
    # Row 0 blocked, row 1 free: the line y = 1 belongs to row 1, so it sees.
    assert los(["@@@@", "....", "...."], (0.5, 1.0), (3.5, 1.0))
    # Row 1 blocked: the same line touches it.
    assert not los(["....", "@@@@", "...."], (0.5, 1.0), (3.5, 1.0))
    # Column edges likewise: x = 1 belongs to column 1.
    assert los(["@...", "@...", "@..."], (1.0, 0.5), (1.0, 2.5))
    assert not los([".@..", ".@..", ".@.."], (1.0, 0.5), (1.0, 2.5))


def test_line_of_sight_through_a_corner_touches_the_corner_cell():
    # (0.5, 1.5) -> (1.5, 0.5) passes the point (1, 1), which lies in cell (1, 1).
    assert not los(["..", ".@"], (0.5, 1.5), (1.5, 0.5))
    # (0.5, 0.5) -> (1.5, 1.5) passes (1, 1) too; cell (0, 1) only shares that corner
    # with its closed hull, not with the half-open cell.
    assert los(["..", "@."], (0.5, 0.5), (1.5, 1.5))
    assert los(["..", "@."], (1.5, 1.5), (0.5, 0.5))


def test_line_of_sight_leaving_the_map_is_blocked():
    assert not los(["...."], (0.5, 0.5), (4.5, 0.5))
    assert not los(["...."], (0.5, 0.5), (4.0, 0.5))  # x = 4 is column 4: outside
    assert los(["...."], (0.5, 0.5), (3.99, 0.5))


def test_line_of_sight_with_small_cells():
    rows = ["....", ".@..", "...."]
    assert not los(rows, (0.05, 0.05), (0.35, 0.25), cell_size=0.1)
    assert los(rows, (0.05, 0.05), (0.35, 0.05), cell_size=0.1)


def test_line_of_sight_agrees_with_dense_sampling():
    """Random segments: a dense sample in a blocked cell implies no line of sight, and
    the answer does not depend on the direction."""
    rng = np.random.default_rng(7)
    disagreements = 0
    for _ in range(400):
        blocked = rng.random((6, 7)) < 0.2
        p, q = rng.uniform(0, [7, 6], size=(2, 2)) * 0.5
        exact = plancheck.line_of_sight(blocked, 0.5, p, q)
        assert exact == plancheck.line_of_sight(blocked, 0.5, q, p)
        ts = np.linspace(0, 1, 2000)[:, None]
        pts = p + ts * (q - p)
        ij = np.floor(pts / 0.5).astype(int)
        dense = not blocked[ij[:, 1], ij[:, 0]].any()
        if not dense:
            assert not exact
        disagreements += dense != exact
    assert disagreements <= 4  # only cells clipped by less than the sample step


# --------------------------------------------------------------------------- costs
def test_path_lengths_are_horizontal_and_summed():
    # Drone: (0.5, 0.5) -> (3.5, 4.5) in 10 steps, a 3-4-5 line, while climbing and
    # turning (z and yaw must not count); actor walks 2 m; second drone waits.
    f = np.linspace(0, 1, N)
    d1 = drone("d1", 0.5 + 3 * f, 0.5 + 4 * f, yaw=np.linspace(0, 3, N))
    d1["samples"] = [s[:3] + [3.0 + 2 * k] + s[4:] for k, s in enumerate(d1["samples"])]
    d2 = drone("d2", 5.5, 0.5)
    a1 = actor("a1", 5.5, 1.5 + 2 * f)
    rows = ["......"] * 6
    r = plancheck.recompute(make_plan(rows, [d1, d2], [a1]))
    assert r["agents_total_cost"] == pytest.approx(5.0)
    assert r["actors_total_cost"] == pytest.approx(2.0)


def test_path_length_of_a_detour():
    f = np.linspace(0, 1, N)
    x = np.where(f <= 0.5, 0.5 + 6 * f, 3.5)  # 3 m east, then 3 m north
    y = np.where(f <= 0.5, 0.5, 0.5 + 6 * (f - 0.5))
    r = plancheck.recompute(make_plan(["....."] * 5, [drone("d1", x, y)], [actor("a1", 4.5, 4.5)]))
    assert r["agents_total_cost"] == pytest.approx(6.0)


# --------------------------------------------------------------------------- collisions
def test_overlapping_drones_collide_at_each_overlapping_sample():
    # d2 flies west towards d1; radii 0.25 + 0.25: they overlap when closer than 0.5 m.
    x2 = 3.5 - 2.5 * np.linspace(0, 1, N)  # 3.5 .. 1.0, in 0.25 m steps
    plan = make_plan(OPEN, [drone("d1", 0.75, 1.5), drone("d2", x2, 1.5)], [actor("a1", 8.5, 0.5)])
    r = plancheck.recompute(plan)
    gaps = np.abs(x2 - 0.75)
    assert r["collisions"] == int((gaps < 0.5 - 1e-9).sum()) == 1  # only the last, 0.25 m
    assert r["min_separation"] == pytest.approx(0.25)


def test_min_separation_is_the_raw_centre_distance():
    plan = make_plan(OPEN, [drone("d1", 1.5, 1.5), drone("d2", 3.5, 1.5)], [actor("a1", 8.5, 0.5)])
    r = plancheck.recompute(plan)
    assert r["min_separation"] == pytest.approx(2.0)
    assert r["collisions"] == 0


def test_single_drone_has_infinite_separation():
    assert math.isinf(plancheck.recompute(staring())["min_separation"])


def test_drone_overlapping_a_blocked_cell_collides():
    rows = ["..........", "...@......", ".........."]
    # Cell (3, 1) spans x in [3, 4); a drone at x = 2.8 with radius 0.25 reaches 3.05.
    plan = make_plan(rows, [drone("d1", 2.8, 1.5)], [actor("a1", 8.5, 1.5)])
    assert plancheck.recompute(plan)["collisions"] == N
    # Diagonal: the cell's corner (4, 2) is 0.21 m from (4.15, 2.15), 0.28 m from (4.2, 2.2).
    plan = make_plan(rows, [drone("d1", 4.15, 2.15)], [actor("a1", 8.5, 1.5)])
    assert plancheck.recompute(plan)["collisions"] == N
    plan = make_plan(rows, [drone("d1", 4.2, 2.2)], [actor("a1", 8.5, 1.5)])
    assert plancheck.recompute(plan)["collisions"] == 0


def test_drone_exactly_touching_a_blocked_cell_does_not_collide():
    rows = ["..........", "...@......", ".........."]
    plan = make_plan(rows, [drone("d1", 2.5, 1.5, radius=0.5)], [actor("a1", 8.5, 1.5)])
    assert plancheck.recompute(plan)["collisions"] == 0


def test_drone_reaching_outside_the_map_collides():
    plan = make_plan(OPEN, [drone("d1", 0.2, 1.5)], [actor("a1", 8.5, 1.5)])
    assert plancheck.recompute(plan)["collisions"] == N


def test_drone_overlapping_an_actor_collides_only_while_it_does():
    x = np.where(times() < 0.45, 5.0, 3.0)  # 0.5 m from the actor (< 0.25 + 0.3) for 5 samples
    plan = make_plan(OPEN, [drone("d1", x, 1.5)], [actor("a1", 5.5, 1.5)])
    assert plancheck.recompute(plan)["collisions"] == 5


def test_collisions_count_sample_times_not_pairs():
    # Two drones on top of each other and of the actor: still one collision per time.
    plan = make_plan(OPEN, [drone("d1", 5.5, 1.5), drone("d2", 5.5, 1.5)], [actor("a1", 5.5, 1.5)])
    assert plancheck.recompute(plan)["collisions"] == N


# --------------------------------------------------------------------------- structure
def good_plan() -> dict:
    plan = make_plan(OPEN, [drone("d1", 1.5, 1.5), drone("d2", 1.5, 0.5)], [actor("a1", 5.5, 1.5)])
    plan["metrics"].update(plancheck.recompute(plan))
    return plan


def test_a_good_plan_has_no_problems():
    plan = good_plan()
    assert plancheck.check_structure(plan) == []
    assert plancheck.compare(plan) == []


def _edit(path, value):
    def apply(plan):
        obj = plan
        for k in path[:-1]:
            obj = obj[k]
        if value is KeyError:
            del obj[path[-1]]
        else:
            obj[path[-1]] = value

    return apply


def _retime(kind, n, fn):
    def apply(plan):
        for s in plan[kind][n]["samples"]:
            s[0] = fn(s[0])

    return apply


def _add_assignment(entry):
    return lambda plan: plan["assignments"].append(entry)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_edit(("map",), KeyError), r"missing key 'map'"),
        (_edit(("metrics",), KeyError), r"missing key 'metrics'"),
        (_edit(("metrics", "coverage"), KeyError), r"metrics: missing key 'coverage'"),
        (_edit(("format",), "filmplan.plan/0"), r"format: expected"),
        (
            _edit(("drones", 0, "id"), "d2"),
            r"drones\[0\]\.id: duplicate|drones\[1\]\.id: duplicate",
        ),
        (_edit(("drones", 0, "radius"), -1), r"drones\[0\]\.radius"),
        (_edit(("drones", 1, "samples", 3), [0.3, 1.0, 1.0]), r"drones\[1\]\.samples\[3\]"),
        (_edit(("map", "rows"), ["....", "..."]), r"map\.rows: rows must be .* equal length"),
        (_edit(("map", "rows"), ["..x."]), r"unknown symbols \['x'\]"),
        (_edit(("camera", "min_range"), 9.0), r"min_range < max_range"),
        (
            _retime("drones", 0, lambda t: t + 0.5),
            r"drones\[0\]\.samples: time grid must start at 0",
        ),
        (_retime("drones", 0, lambda t: 2 * t), r"coarser than 10 Hz"),
        (_retime("drones", 0, lambda t: t**2), r"not regular"),
        (_retime("actors", 0, lambda t: 0.05 + 0.95 * t), r"actors\[0\]\.samples: times differ"),
        (_retime("drones", 1, lambda t: -t), r"drones\[1\]\.samples: times differ"),
        (
            _edit(("actors", 0, "samples"), [[0.0, 1.0, 1.0], [0.1, 1.0, 1.0]]),
            r"actors\[0\]\.samples: 2 sample times, drones\[0\] has 11",
        ),
        (
            _add_assignment({"t": 0.0, "drone": "d9", "actor": "a1", "viewpoint": [0, 0, 3]}),
            r"assignments\[2\]\.drone: unknown drone 'd9'",
        ),
        (
            _add_assignment({"t": 0.5, "drone": "d1", "actor": "zz", "viewpoint": [0, 0, 3]}),
            r"assignments\[2\]\.actor: unknown actor 'zz'",
        ),
        (
            _add_assignment({"t": 0.5, "drone": "d1", "actor": "a1", "viewpoint": None}),
            r"assignments\[2\]\.viewpoint",
        ),
        (
            _add_assignment({"t": 0.5, "drone": "d1", "actor": None, "viewpoint": None}),
            r"assignments at t=0.5: need one entry per drone",
        ),
    ],
)
def test_check_structure_reports_malformed_plans(edit, message):
    plan = good_plan()
    edit(plan)
    problems = plancheck.check_structure(plan)
    assert any(re.search(message, p) for p in problems), problems


def test_check_structure_accepts_a_shorter_last_step_and_null_actor():
    plan = make_plan(OPEN, [drone("d1", 1.5, 1.5, n=12)], [actor("a1", 5.5, 1.5, n=12)])
    for tr in plan["drones"] + plan["actors"]:
        tr["samples"][-1][0] = 1.05  # duration 1.05 s on a 0.1 s grid
    plan["duration"] = 1.05
    plan["assignments"] = [{"t": 0.0, "drone": "d1", "actor": None, "viewpoint": None}]
    assert plancheck.check_structure(plan) == []


def test_check_structure_rejects_a_non_object():
    assert plancheck.check_structure([]) == ["plan: must be a JSON object, got list"]


def test_recompute_refuses_unaligned_samples():
    plan = good_plan()
    plan["actors"][0]["samples"] = plan["actors"][0]["samples"][:5]
    with pytest.raises(ValueError, match=r"actors\[0\] is not on drones\[0\]'s times"):
        plancheck.recompute(plan)


# --------------------------------------------------------------------------- compare
@pytest.mark.parametrize(
    ("key", "value", "ok"),
    [
        ("coverage", 1.0, True),
        ("coverage", 0.985, True),
        ("coverage", 0.97, False),
        ("agents_total_cost", 0.0, True),
        ("collisions", 1, False),
        ("min_separation", 1.0 * 1.009, True),
        ("min_separation", 1.0 * 1.02, False),
        ("min_separation", None, False),
    ],
)
def test_compare_tolerances(key, value, ok):
    plan = good_plan()  # coverage 1, costs 0, separation 1 m
    plan["metrics"][key] = value
    problems = plancheck.compare(plan)
    assert (problems == []) is ok, problems
    if not ok:
        assert problems[0].startswith(f"metrics.{key} = ")


def test_compare_costs_within_two_percent():
    f = np.linspace(0, 1, N)
    plan = make_plan(OPEN, [drone("d1", 0.5 + 5 * f, 1.5)], [actor("a1", 9.5, 0.5 + 2 * f)])
    plan["metrics"].update(plancheck.recompute(plan))
    assert plancheck.compare(plan) == []
    ok, bad = copy.deepcopy(plan), copy.deepcopy(plan)
    ok["metrics"]["agents_total_cost"] = 5.0 * 1.019
    bad["metrics"]["actors_total_cost"] = 2.0 * 0.97
    assert plancheck.compare(ok) == []
    assert [p.split(" =")[0] for p in plancheck.compare(bad)] == ["metrics.actors_total_cost"]


def test_compare_accepts_null_separation_for_one_drone():
    plan = staring()
    plan["metrics"].update(coverage=1.0, min_separation=None)
    assert plancheck.compare(plan) == []


# --------------------------------------------------------------------------- dynamics
def moving(did: str, x, y=1.5, z=3.0, *, n: int = N, max_speed=2.0, max_accel=3.0) -> dict:
    """A drone whose x, y, z are constants or arrays over the ``n`` samples, 6 decimals."""
    t = times(n)
    cols = np.broadcast_arrays(t, x, y, z, 0.0)
    return {
        "id": did,
        "radius": 0.25,
        "max_speed": max_speed,
        "max_accel": max_accel,
        "samples": np.round(np.column_stack(cols), 6).tolist(),
    }


def _dyn(*drones) -> dict:
    return plancheck.dynamics(make_plan(OPEN, list(drones), [actor("a1", 9.5, 0.5)]))


def test_dynamics_constant_speed():
    t = times()
    d = _dyn(moving("d1", 0.5 + 1.0 * t))
    assert d["max_speed"] == pytest.approx(1.0, abs=1e-6)
    assert d["max_accel"] == pytest.approx(0.0, abs=1e-3)
    assert (d["speed_violations"], d["accel_violations"]) == (0, 0)
    assert set(d["per_drone"]) == {"d1"}


def test_dynamics_counts_a_too_hard_acceleration():
    # x = 2 t^2: a = 4 > 3 at all 9 interior samples; the mean speed over [t_k, t_k+1] is
    # 2 (t_k + t_k+1) > 2 from k = 5 on: 5 intervals.
    t = times()
    d = _dyn(moving("d1", 0.5 + 2.0 * t**2))
    assert d["max_accel"] == pytest.approx(4.0, abs=1e-3)
    assert d["max_speed"] == pytest.approx(2.0 * (0.9 + 1.0), abs=1e-4)
    assert (d["speed_violations"], d["accel_violations"]) == (5, 9)


def test_dynamics_on_the_bound_is_not_a_violation_despite_rounding():
    t = times()
    exact = _dyn(moving("d1", 0.5 + 1.5 * t**2, max_speed=3.0))  # a = 3, v up to 3
    assert exact["max_accel"] == pytest.approx(3.0, abs=1e-3)
    assert (exact["speed_violations"], exact["accel_violations"]) == (0, 0)
    over = _dyn(moving("d1", 0.5 + 1.505 * t**2, max_speed=3.0))  # 0.3 % too hard
    assert over["accel_violations"] == 9


def test_dynamics_sees_a_corner_of_linear_flight():
    # 2 m/s for 0.5 s, then stopped: -20 m/s^2 at the stop sample.
    x = 0.5 + 2.0 * np.minimum(times(), 0.5)
    d = _dyn(moving("d1", x))
    assert d["max_accel"] == pytest.approx(20.0, abs=1e-3)
    assert (d["speed_violations"], d["accel_violations"]) == (0, 1)


def test_dynamics_uses_the_3d_norm_per_drone():
    t = times()
    slow = moving("d1", 0.5 + 1.0 * t)
    climb = moving("d2", 0.5 + 1.2 * t, 0.5 + 1.2 * t, 3.0 + 1.2 * t)  # |v| = 2.08 > 2
    d = _dyn(slow, climb)
    assert d["per_drone"]["d1"]["speed_violations"] == 0
    assert d["per_drone"]["d2"]["speed_violations"] == N - 1
    assert d["speed_violations"] == N - 1
    assert d["max_speed"] == pytest.approx(1.2 * math.sqrt(3.0), abs=1e-5)


def test_dynamics_handles_a_short_last_step():
    # Samples at 0, 0.1, ..., 1.0 and 1.05: the divided difference is exact for x = t^2.
    t = np.append(times(), 1.05)
    plan = make_plan(OPEN, [moving("d1", 0.5 + 1.0 * t**2, n=t.size)], [actor("a1", 9.5, 0.5)])
    for row, tk in zip(plan["drones"][0]["samples"], t, strict=True):
        row[0], row[1] = round(float(tk), 6), round(0.5 + float(tk) ** 2, 6)
    d = plancheck.dynamics(plan)
    assert d["max_accel"] == pytest.approx(2.0, abs=1e-3)
    assert d["accel_violations"] == 0


# --------------------------------------------------------------------------- avoidability
def test_reach_from_rest_bounds_every_bounded_motion_and_a_straight_dash_attains_it():
    vmax, amax, h = 2.0, 3.0, 0.01
    t = np.arange(301) * h
    reach = plancheck.reach_from_rest(t, vmax, amax)
    assert reach[0] == 0.0
    # Full acceleration until 2 m/s (at 2/3 s, 2/3 m), then full speed.
    assert plancheck.reach_from_rest(np.array([2 / 3, 1.0]), vmax, amax) == pytest.approx(
        [2 / 3, 4 / 3]
    )

    def fly(accel, heading, wobble, rng) -> np.ndarray:
        """Distances from the start of a motion from rest: acceleration ``accel`` [m/s^2]
        about ``heading`` [rad], its direction wobbling by up to ``wobble``, coasting
        whenever the next step would pass ``vmax``."""
        p, v, far = np.zeros(2), np.zeros(2), [0.0]
        for _ in range(300):
            ang = heading + rng.uniform(-wobble, wobble)
            a = accel * np.array([math.cos(ang), math.sin(ang)])
            if np.linalg.norm(v + a * h) > vmax:
                a = (vmax / np.linalg.norm(v + a * h) * (v + a * h) - v) / h
            p = p + v * h + 0.5 * a * h * h
            v = v + a * h
            far.append(float(np.linalg.norm(p)))
        return np.array(far)

    rng = np.random.default_rng(0)
    for _ in range(100):
        far = fly(amax * rng.uniform(0.5, 1.0), rng.uniform(0, 2 * np.pi), rng.uniform(0, 2), rng)
        assert np.all(far <= reach + 1e-9)
    # The straight dash at full throttle reaches the bound (to the integration's error);
    # a tenth more acceleration passes it.
    np.testing.assert_allclose(fly(amax, 0.3, 0.0, rng), reach, atol=amax * h * h)
    assert np.any(fly(1.1 * amax, 0.3, 0.0, rng) > reach + 0.01)


def _run_at(x0: float, speed: float, n: int) -> np.ndarray:
    """x of an actor walking in -x from ``x0`` at ``speed`` [m/s] over ``n`` samples."""
    return x0 - speed * times(n)


def test_an_actor_running_over_a_drone_before_it_can_move_is_unavoidable():
    # The actor (4 m/s) is on the drone's start at 0.5 s: the drone, at rest until 0,
    # can be at most 0.375 m away by then, inside the 0.55 m radius sum.
    n = 31
    plan = make_plan(
        OPEN, [drone("d1", 2.0, 1.5, n=n)], [actor("a1", _run_at(4.0, 4.0, n), 1.5, n=n)]
    )
    (contact,) = plancheck.actor_contacts(plan)
    assert (contact["drone"], contact["actor"]) == ("d1", "a1")
    assert (contact["t_start"], contact["t_end"]) == pytest.approx((0.4, 0.6))
    assert contact["depth"] == pytest.approx(0.55)
    assert contact["unavoidable"] and contact["doomed_at"] == pytest.approx(0.5)
    # Every straight full-throttle dash (the edge of the reachable disc) is hit at 0.5 s.
    reach = float(plancheck.reach_from_rest(np.array([0.5]), 2.0, 3.0)[0])
    ends = np.array([2.0, 1.5]) + reach * np.column_stack(
        [np.cos(np.linspace(0, 2 * np.pi, 72)), np.sin(np.linspace(0, 2 * np.pi, 72))]
    )
    assert np.all(np.hypot(*(ends - [2.0, 1.5]).T) < 0.55)


def test_a_slow_actor_walking_into_a_resting_drone_is_a_planner_failure():
    # 1 m/s from 4 m away: the contact starts at 3.5 s, when the drone could be 6 m away.
    n = 51
    plan = make_plan(
        OPEN, [drone("d1", 2.0, 1.5, n=n)], [actor("a1", _run_at(6.0, 1.0, n), 1.5, n=n)]
    )
    (contact,) = plancheck.actor_contacts(plan)
    assert contact["t_start"] == pytest.approx(3.5) and contact["t_end"] == pytest.approx(4.5)
    assert not contact["unavoidable"] and contact["doomed_at"] is None


def test_flying_into_a_doomed_spot_is_the_planners_doing():
    # The drone flies from 2 m to 6 m and stops where a 4 m/s actor arrives at 2.5 s:
    # from where it stopped no flight could get clear, from its start every one could.
    n = 31
    x = np.interp(times(n), [0.0, 2.0, 3.0], [2.0, 6.0, 6.0])
    plan = make_plan(
        OPEN, [drone("d1", x, 1.5, n=n)], [actor("a1", _run_at(16.0, 4.0, n), 1.5, n=n)]
    )
    (contact,) = plancheck.actor_contacts(plan)
    assert contact["t_start"] == pytest.approx(2.4) and not contact["unavoidable"]


def test_no_contact_no_record_and_contacts_split_by_gaps():
    n = 31
    plan = make_plan(OPEN, [drone("d1", 2.0, 1.5, n=n)], [actor("a1", 8.0, 1.5, n=n)])
    assert plancheck.actor_contacts(plan) == []
    # An actor passing over the start twice (there and back): two contacts.
    ax = np.interp(times(n), [0.0, 1.0, 2.0, 3.0], [4.0, 0.0, 0.0, 4.0])
    plan = make_plan(OPEN, [drone("d1", 2.0, 1.5, n=n)], [actor("a1", ax, 1.5, n=n)])
    first, second = plancheck.actor_contacts(plan)
    assert first["t_end"] < 1.0 < 2.0 < second["t_start"]
    assert first["unavoidable"] and not second["unavoidable"]
