"""Blocked waits: an actor that sweeps over a cell within one step forbids waiting there."""

from filmplan.grid import Grid
from filmplan.mapf import GridEnvironment, solve_cbs, validate_paths


def test_agent_steps_aside_when_its_wait_is_blocked():
    g = Grid.from_rows(["..."])
    be = [frozenset(), frozenset({(1, 1)}), frozenset()]
    env = GridEnvironment(g, [1], [[1]], blocked_edges=be)
    r = solve_cbs(env, node_limit=10)
    assert r.status == "optimal"
    assert r.soc == 2 and r.paths[0][:3] in ((1, 0, 1), (1, 2, 1))
    assert validate_paths(g, [1], [[1]], r.paths, blocked_edges=be) == []


def test_validator_flags_a_blocked_wait():
    g = Grid.from_rows(["..."])
    be = [frozenset(), frozenset({(1, 1)}), frozenset()]
    errors = validate_paths(g, [1], [[1]], [(1, 1, 1)], blocked_edges=be)
    assert len(errors) == 1 and "blocked edge at step 1" in errors[0]


def test_blocked_wait_on_the_final_goal_delays_joining():
    g = Grid.from_rows(["...."])
    # Agent walks 0 -> 3; its goal cell has a blocked wait at step 4, so it cannot have
    # arrived (and stayed) before step 5.
    be = [frozenset()] * 4 + [frozenset({(3, 3)}), frozenset()]
    env = GridEnvironment(g, [0], [[3]], blocked_edges=be)
    r = solve_cbs(env, node_limit=10)
    assert r.status == "optimal" and r.soc == 5
    assert validate_paths(g, [0], [[3]], r.paths, blocked_edges=be) == []
