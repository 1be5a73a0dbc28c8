import math

import numpy as np
import pytest
import yaml

from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.scene import load_scene, parse_scene, scene_to_dict


def test_defaults_follow_the_spec(scene_dict):
    s = parse_scene(scene_dict, source="s.yaml")
    assert s.drones.ids == ("d1", "d2")
    assert (s.drones.radius, s.drones.max_speed, s.drones.max_accel) == (0.25, 2.0, 3.0)
    assert s.drones.altitude == (2.0, 6.0)
    assert s.lattice.size == 576
    assert (s.camera.fov_deg, s.camera.min_range, s.camera.max_range) == (90.0, 1.0, 8.0)
    assert (s.time.dt, s.time.horizon, s.time.replan_every) == (0.5, 10.0, 2.0)
    assert s.time.horizon_steps == 20 and s.time.replan_steps == 4 and s.time.total_steps == 12
    assert s.actors[0].radius == 0.3
    np.testing.assert_allclose(s.actors[0].position(3.0), [5.0, 3.5])
    np.testing.assert_allclose(s.actors[0].position(99.0), [6.5, 3.5])


def test_round_trip(scene_dict):
    s = parse_scene(scene_dict)
    s2 = parse_scene(scene_to_dict(s))
    assert s2.grid.to_rows() == s.grid.to_rows()
    assert s2.drones.ids == s.drones.ids
    np.testing.assert_array_equal(s2.actors[0].waypoints, s.actors[0].waypoints)
    assert s2.planner == s.planner and s2.time == s.time


def test_three_map_sources(tmp_path, scene_dict):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "m.map").write_text(
        "type octile\nheight 4\nwidth 8\nmap\n" + "\n".join(scene_dict["map"]["rows"]) + "\n"
    )
    scene_dict["map"] = {"file": "maps/m.map"}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scene_dict))
    assert load_scene(path).grid.blocked.sum() == 2
    scene_dict["map"] = {"random": {"width": 10, "height": 10, "obstacle_density": 0.0}}
    scene_dict["seed"] = 3
    assert parse_scene(scene_dict).grid.blocked.sum() == 0
    scene_dict["map"]["random"]["obstacle_density"] = 0.2
    expected = Grid.random(10, 10, 0.2, np.random.default_rng(3))
    free = expected.free_vertices()
    scene_dict["drones"]["starts"] = [list(expected.center(int(v))) for v in free[:2]]
    a, b = parse_scene(scene_dict).grid, parse_scene(scene_dict).grid
    assert a.blocked.sum() == 20 and (a.blocked == b.blocked).all()
    assert (a.blocked == expected.blocked).all()


def _expect(scene_dict, message, **where):
    with pytest.raises(SceneError, match=message):
        parse_scene(scene_dict, source="scene.yaml")


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda d: d.update(format="filmplan.scene/2"),
            r"^scene.yaml: format must be 'filmplan.scene/1'",
        ),
        (lambda d: d.update(name="Bad Name"), r"^scene.yaml: name must match \[a-z0-9._-\]\+"),
        (lambda d: d.update(colour="red"), r"^scene.yaml: colour is not a known key"),
        (lambda d: d.pop("drones"), r"^scene.yaml: drones is required"),
        (lambda d: d["drones"].update(speed=3), r"^scene.yaml: drones.speed is not a known key"),
        (
            lambda d: d["map"].update(random={"width": 4, "height": 4}),
            r"^scene.yaml: map must have exactly one of rows, file, random \(got 2\)",
        ),
        (
            lambda d: d["map"].update(rows=["....", "..."]),
            r"^scene.yaml: map.rows\[1\] has length 3, not 4 like map.rows\[0\]",
        ),
        (
            lambda d: d["map"].update(rows=["..x."]),
            r"^scene.yaml: map.rows\[0\] uses unknown symbol 'x'",
        ),
        (
            lambda d: d["map"].update(cell_size=0),
            r"^scene.yaml: map.cell_size must be positive, got 0",
        ),
        (
            lambda d: d["drones"]["starts"].append([3.5, 1.5]),
            r"^scene.yaml: drones.starts\[2\] \(3.5, 1.5\) lies in a blocked cell",
        ),
        (
            lambda d: d["drones"]["starts"].append([0.9, 0.1]),
            r"^scene.yaml: drones.starts\[2\] \(0.9, 0.1\) is in the same cell as drones.starts\[0\]",
        ),
        (
            lambda d: d["drones"]["starts"].append([8.5, 0.5]),
            r"^scene.yaml: drones.starts\[2\] \(8.5, 0.5\) lies outside the map \[0, 8\) x \[0, 4\)",
        ),
        (
            lambda d: d["drones"].update(starts=[]),
            r"^scene.yaml: drones.starts must have at least 1 entry",
        ),
        (
            lambda d: d["drones"].update(radius=-1),
            r"^scene.yaml: drones.radius must be positive, got -1",
        ),
        (
            lambda d: d["drones"].update(radius=0.4),
            r"^scene.yaml: drones.radius 0.4 is above 0.3536 x map.cell_size",
        ),
        (
            lambda d: d["drones"].update(altitude=[5, 2]),
            r"^scene.yaml: drones.altitude must be \[low, high\] with 0 <= low < high, got \[5, 2\]",
        ),
        (
            lambda d: d["drones"].update(max_speed=1.0),
            r"^scene.yaml: time.dt too short: .* \(rule: map.cell_size / time.dt <= drones.max_speed\)",
        ),
        (
            lambda d: d["actors"].append({"id": "a1", "waypoints": [[0, 1.5, 2.5]]}),
            r"^scene.yaml: actors\[1\].id 'a1' is not unique",
        ),
        (
            lambda d: d["actors"][0].update(waypoints=[[0, 1.5, 2.5], [0, 2.5, 2.5]]),
            r"^scene.yaml: actors\[0\].waypoints\[1\] time 0 is not after the previous waypoint's 0",
        ),
        (
            lambda d: d["actors"][0].update(waypoints=[[0, 1.5, 9.5]]),
            r"^scene.yaml: actors\[0\].waypoints\[0\] \(1.5, 9.5\) lies outside the map",
        ),
        (
            lambda d: d["actors"][0].update(waypoints=[[0, 1.5]]),
            r"^scene.yaml: actors\[0\].waypoints\[0\] must have 3 entries, got 2",
        ),
        (lambda d: d.update(actors=[]), r"^scene.yaml: actors must have at least 1 entry"),
        (
            lambda d: d.update(camera={"fov_deg": 400}),
            r"^scene.yaml: camera.fov_deg must be at most 360, got 400",
        ),
        (
            lambda d: d.update(camera={"min_range": 9}),
            r"^scene.yaml: camera.min_range 9 must be below camera.max_range 8",
        ),
        (
            lambda d: d.update(viewpoints={"distances": [1, -2]}),
            r"^scene.yaml: viewpoints.distances\[1\] must be positive, got -2",
        ),
        (
            lambda d: d.update(time={"dt": 0.5, "replan_every": 1.2}),
            r"^scene.yaml: time.replan_every 1.2 must be a whole number of time.dt steps",
        ),
        (
            lambda d: d.update(time={"horizon": 2, "replan_every": 4}),
            r"^scene.yaml: time.replan_every 4 must not exceed time.horizon 2",
        ),
        (lambda d: d.update(seed=-1), r"^scene.yaml: seed must be at least 0, got -1"),
        (lambda d: d.update(seed=True), r"^scene.yaml: seed must be an integer, got True"),
        (
            lambda d: d["drones"].update(max_speed=float("nan")),
            r"^scene.yaml: drones.max_speed must be a finite number, got nan",
        ),
        (
            lambda d: d.update(planner={"assignment": "magic"}),
            r"^scene.yaml: planner.assignment must be 'ilp' or 'ring-greedy', got 'magic'",
        ),
        (
            lambda d: d.update(planner={"share_lag": -1}),
            r"^scene.yaml: planner.share_lag must be at least 0, got -1",
        ),
        (
            lambda d: d.update(planner={"share_lag": 2.5}),
            r"^scene.yaml: planner.share_lag must be an integer, got 2.5",
        ),
        (
            lambda d: d.update(planner={"share_value": 1.5}),
            r"^scene.yaml: planner.share_value must be at most 1, got 1.5",
        ),
        (
            lambda d: d.update(planner={"share_value": "high"}),
            r"^scene.yaml: planner.share_value must be a finite number, got 'high'",
        ),
    ],
)
def test_rules_are_checked_with_one_line_messages(scene_dict, edit, message):
    edit(scene_dict)
    with pytest.raises(SceneError, match=message) as info:
        parse_scene(scene_dict, source="scene.yaml")
    assert "\n" not in str(info.value)


def test_file_errors(tmp_path):
    with pytest.raises(SceneError, match=r"missing.yaml: cannot read scene file"):
        load_scene(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: [unclosed\n")
    with pytest.raises(SceneError, match=r"bad.yaml: line \d+"):
        load_scene(bad)
    notmap = tmp_path / "list.yaml"
    notmap.write_text("- 1\n- 2\n")
    with pytest.raises(SceneError, match=r"list.yaml: scene must be a mapping, got list"):
        load_scene(notmap)


def test_map_file_missing(tmp_path, scene_dict):
    scene_dict["map"] = {"file": "nothere.map"}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scene_dict))
    with pytest.raises(SceneError, match=r"s.yaml: map.file 'nothere.map' not found"):
        load_scene(path)


def test_actor_speed():
    from filmplan.scene import Actor

    a = Actor(id="a", waypoints=[[0, 0, 0], [2, 3, 4], [3, 3, 4]])
    assert math.isclose(a.max_speed, 2.5)


# ----------------------------------------------------------------- planner: trajectories
def test_trajectory_keys_default(scene_dict):
    p = parse_scene(scene_dict).planner
    assert (p.trajectory, p.refine, p.max_yaw_rate) == ("smooth", "off", 3.0)


@pytest.mark.parametrize(
    "planner",
    [
        {"trajectory": "linear"},
        {"trajectory": "smooth", "refine": "always", "max_yaw_rate": 1.25},
        {"refine": "off", "max_yaw_rate": 2},
    ],
)
def test_trajectory_keys_parse_and_round_trip(tmp_path, scene_dict, planner):
    scene_dict["planner"] = planner
    s = parse_scene(scene_dict)
    for key, value in planner.items():
        assert getattr(s.planner, key) == value
    assert isinstance(s.planner.max_yaw_rate, float)
    doc = scene_to_dict(s)
    assert {k: doc["planner"][k] for k in planner} == planner
    assert parse_scene(doc).planner == s.planner
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert load_scene(path).planner == s.planner


@pytest.mark.parametrize(
    ("planner", "message"),
    [
        (
            {"trajectory": "cubic"},
            r"^scene.yaml: planner.trajectory must be 'smooth' or 'linear', got 'cubic'$",
        ),
        (
            {"trajectory": "Smooth"},
            r"^scene.yaml: planner.trajectory must be 'smooth' or 'linear', got 'Smooth'$",
        ),
        (
            {"trajectory": ["smooth"]},
            r"^scene.yaml: planner.trajectory must be 'smooth' or 'linear', got \['smooth'\]$",
        ),
        (
            {"refine": "never"},
            r"^scene.yaml: planner.refine must be 'repair' or 'always' or 'off', got 'never'$",
        ),
        (
            {"refine": None},
            r"^scene.yaml: planner.refine must be 'repair' or 'always' or 'off', got None$",
        ),
        ({"max_yaw_rate": 0}, r"^scene.yaml: planner.max_yaw_rate must be positive, got 0$"),
        ({"max_yaw_rate": -1.5}, r"^scene.yaml: planner.max_yaw_rate must be positive, got -1.5$"),
        (
            {"max_yaw_rate": "fast"},
            r"^scene.yaml: planner.max_yaw_rate must be a finite number, got 'fast'$",
        ),
        (
            {"max_yaw_rate": float("inf")},
            r"^scene.yaml: planner.max_yaw_rate must be a finite number, got inf$",
        ),
        (
            {"max_yaw_rate": True},
            r"^scene.yaml: planner.max_yaw_rate must be a finite number, got True$",
        ),
        ({"yaw_rate": 1.0}, r"^scene.yaml: planner.yaw_rate is not a known key"),
        (
            {"view_cost": "time"},
            r"^scene.yaml: planner.view_cost must be 'window' or 'intercept' or 'distance', "
            r"got 'time'$",
        ),
    ],
)
def test_trajectory_keys_pinned_messages(scene_dict, planner, message):
    scene_dict["planner"] = planner
    with pytest.raises(SceneError, match=message) as info:
        parse_scene(scene_dict, source="scene.yaml")
    assert "\n" not in str(info.value)
