"""The validator is the oracle: each rule it checks has a hand-made bad case here."""

import pytest

from filmplan.grid import Grid
from filmplan.mapf.validate import join_times, validate_paths

# 4 x 3 map; vertex v = j * 4 + i.
#   row 0: . . . .
#   row 1: . @ . .
#   row 2: . . . .
GRID = Grid.from_rows(["....", ".@..", "...."])


def check(starts, goals, paths, **kw):
    return validate_paths(GRID, starts, goals, paths, **kw)


def test_valid_paths_pass():
    assert check([0, 3], [[2], [11]], [[0, 1, 2], [3, 7, 11]]) == []


def test_wrong_start():
    errors = check([0], [[2]], [[1, 2]])
    assert errors == ["agent 0: starts on (1, 0), not on its start (0, 0)"]


def test_jump():
    errors = check([0], [[2]], [[0, 2]])
    assert errors == ["agent 0: jump from (0, 0) to (2, 0) at step 0"]


def test_diagonal_is_a_jump():
    assert check([0], [[5 - 1 + 2]], [[0, 6]]) == ["agent 0: jump from (0, 0) to (2, 1) at step 0"]


def test_blocked_cell():
    errors = check([4], [[6]], [[4, 5, 6]])
    assert errors == ["agent 0: on blocked or non-passable cell (1, 1) at step 1"]


def test_non_passable_cell():
    passable = [True] * 12
    passable[1] = False
    errors = check([0], [[2]], [[0, 1, 2]], passable=passable)
    assert errors == ["agent 0: on blocked or non-passable cell (1, 0) at step 1"]


def test_vertex_conflict():
    errors = check([0, 2], [[1], [3]], [[0, 1], [2, 1, 1, 3]])
    assert "agents 0 and 1: both on (1, 0) at step 1" in errors


def test_vertex_conflict_after_a_path_ends():
    # Agent 0 stays on vertex 1 after its path ends; agent 1 passes it at step 2.
    errors = check([0, 3], [[1], [0]], [[0, 1], [3, 2, 1, 0]])
    assert errors == ["agents 0 and 1: both on (1, 0) at step 2"]


def test_swap_conflict():
    errors = check([0, 1], [[1], [0]], [[0, 1], [1, 0]])
    assert errors == ["agents 0 and 1: swap (0, 0) <-> (1, 0) at step 0"]


def test_moving_obstacle_vertex():
    errors = check(
        [0], [[2]], [[0, 1, 2]], blocked_vertices=[frozenset(), frozenset({1}), frozenset()]
    )
    assert errors == ["agent 0: on moving obstacle at (1, 0) at step 1"]


def test_moving_obstacle_held_after_its_horizon():
    # The obstacle's last entry holds forever: it lands on the goal after the agent.
    errors = check(
        [0],
        [[2]],
        [[0, 1, 2]],
        blocked_vertices=[frozenset(), frozenset(), frozenset(), frozenset({2})],
    )
    assert errors == ["agent 0: on moving obstacle at (2, 0) at step 3"]


def test_moving_obstacle_edge_either_direction():
    edges = [frozenset({(1, 0)})]  # the actor moves 1 -> 0; the agent may not do 0 -> 1
    errors = check([0], [[1]], [[0, 1]], blocked_edges=edges + [frozenset()])
    assert errors == ["agent 0: moves (0, 0) -> (1, 0) along a blocked edge at step 0"]


def test_path_not_ending_on_goal():
    errors = check([0], [[3]], [[0, 1, 2]])
    assert errors == ["agent 0: ends on (2, 0), not on its goal (3, 0)"]


def test_path_must_end_on_last_track_vertex():
    errors = check([0], [[1, 2]], [[0, 1]])
    assert errors == ["agent 0: ends on (1, 0), not on its goal (2, 0)"]


def test_counts_and_empty_paths():
    assert check([0, 1], [[1]], [[0]]) == ["2 starts, 1 goal tracks and 1 paths differ in number"]
    assert check([0], [[1]], [[]]) == ["agent 0: empty path"]
    assert check([0], [[1]], [[0, 99]]) == ["agent 0: vertex outside the map"]


@pytest.mark.parametrize(
    ("goals", "paths", "expected"),
    [
        ([[2]], [[0, 1, 2]], [2]),
        ([[2]], [[0, 1, 2, 2, 2]], [2]),
        ([[2]], [[2, 1, 2]], [2]),  # left its goal and came back
        ([[2]], [[2]], [0]),
        ([[3]], [[0, 1, 2]], [None]),
        ([[3, 2, 1]], [[3, 2, 1]], [0]),  # followed the moving goal from the start
        ([[3, 2, 1]], [[0, 1]], [2]),  # waits on the track's end vertex
        ([[3, 3, 2]], [[0, 1, 2]], [2]),  # catches the track at step 2
        ([[2, 2, 3]], [[0, 1, 2, 3]], [3]),
        ([[8, 3]], [[0, 1, 2, 3]], [3]),  # the track jumps: join only on its last vertex
    ],
)
def test_join_times(goals, paths, expected):
    assert join_times(goals, paths) == expected
