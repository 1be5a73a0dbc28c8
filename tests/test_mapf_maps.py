"""The room, maze and warehouse map families, their files, and `filmplan generate --map-family`."""

from __future__ import annotations

import numpy as np
import pytest

from filmplan.cli import main
from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.mapf.maps import maze_map, movingai_map, random_scenario, room_map, warehouse_map
from filmplan.mapf.movingai import benchmark_file, read_scenario


def _components(g: Grid) -> int:
    return len(set(g.components()[g.free_vertices()].tolist()))


@pytest.mark.parametrize("seed", range(5))
def test_rooms_are_all_reachable_through_doors_in_their_walls(seed):
    g = room_map(seed=seed)
    assert (g.width, g.height) == (32, 32) and _components(g) == 1
    walls = [3, 7, 11, 15, 19, 23, 27]
    # Every cell off the wall lines is free; every wall crossing stays blocked.
    off = np.ones((32, 32), dtype=bool)
    off[:, walls] = False
    off[walls, :] = False
    assert not g.blocked[off].any()
    assert g.blocked[np.ix_(walls, walls)].all()
    # At least a spanning tree of doors between the 8 x 8 rooms, at most one per wall.
    doors = int((~g.blocked & ~off).sum())
    assert 63 <= doors <= 2 * 8 * 7
    assert room_map(seed=seed).to_rows() == g.to_rows()
    assert room_map(seed=seed + 1).to_rows() != g.to_rows()
    none_extra = room_map(seed=seed, extra_doors=0.0)
    assert int((~none_extra.blocked & ~off).sum()) == 63  # exactly a tree


@pytest.mark.parametrize("seed", range(5))
def test_the_maze_is_perfect_with_corridors_two_wide(seed):
    g = maze_map(seed=seed)
    assert (g.width, g.height) == (32, 32) and _components(g) == 1
    # 11 x 11 corridor cells of 2 x 2, and one opening of 2 cells per edge of a spanning
    # tree (a perfect maze: one way between any two cells).
    cells = 11 * 11
    assert int((~g.blocked).sum()) == 4 * cells + 2 * (cells - 1)
    assert maze_map(seed=seed).to_rows() == g.to_rows()


def test_the_warehouse_is_a_regular_field_of_shelves():
    g = warehouse_map()
    assert (g.width, g.height) == (162, 62) and _components(g) == 1
    assert int(g.blocked.sum()) == 20 * 10 * 10 * 1
    small = warehouse_map(shelf_length=3, rows=2, columns=2, shelf_depth=2, aisle=1, margin=1)
    assert small.to_rows() == (
        "...........",
        "..@@@.@@@..",
        "..@@@.@@@..",
        "...........",
        "..@@@.@@@..",
        "..@@@.@@@..",
        "...........",
    )


@pytest.mark.parametrize(
    ("make", "bad"),
    [(room_map, {"room": 1}), (maze_map, {"corridor": 0}), (warehouse_map, {"aisle": 0})],
)
def test_bad_parameters_are_refused(make, bad):
    with pytest.raises(SceneError, match=f"{next(iter(bad))} must be an integer"):
        make(**bad)


def test_files_round_trip_through_the_readers(tmp_path):
    g = room_map(seed=2)
    path = tmp_path / "r.map"
    path.write_text(movingai_map(g))
    assert Grid.from_movingai(path).to_rows() == g.to_rows()
    scen = tmp_path / "r.scen"
    scen.write_text(random_scenario(g, 30, "r.map", seed=4))
    agents = read_scenario(scen, 30)
    starts = {a.start for a in agents}
    goals = {a.goal for a in agents}
    assert len(starts) == len(goals) == 30
    for a in agents:
        assert g.is_free(*a.start) and g.is_free(*a.goal)
        dist = g.distance_map(g.vertex(*a.goal))
        assert a.optimal_length == dist[g.vertex(*a.start)]
    with pytest.raises(SceneError, match="fewer than 2000 agents"):
        random_scenario(g, 2000, "r.map")


def test_the_shipped_instances_are_what_the_command_writes(tmp_path):
    for family, name in (
        ("room", "room-32-32-4-s1"),
        ("maze", "maze-32-32-2-s1"),
        ("warehouse", "warehouse-10-20-10-2-1"),
    ):
        out, scen = tmp_path / f"{name}.map", tmp_path / f"{name}.scen"
        args = ["generate", "--map-family", family, "--seed", "1", "--out", str(out)]
        assert main([*args, "--scenario", str(scen)]) == 0
        assert out.read_text() == benchmark_file(f"{name}.map").read_text()
        assert scen.read_text() == benchmark_file(f"{name}.scen").read_text()


def test_generate_without_a_scene_size_is_a_clear_error(capsys):
    assert main(["generate", "--drones", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--drones and --actors are required" in err[0]
    assert main(["generate", "--map-family", "maze"]) == 2
    assert "--out must name the .map file" in capsys.readouterr().err
