"""The one fallback policy: CBS, then LaCAM, then prioritized planning."""

from test_mapf_cbs import tunnel_env

from filmplan.grid import Grid
from filmplan.mapf.cbs import solve_cbs
from filmplan.mapf.env import GridEnvironment, SearchStats
from filmplan.mapf.fallback import LACAM_NODE_LIMIT, solve_with_fallback
from filmplan.mapf.lacam import solve_lacam
from filmplan.mapf.prioritized import solve_prioritized
from filmplan.mapf.validate import validate_paths


def _swap_env():
    g = Grid.from_rows([".....", "@@.@@"])
    return g, GridEnvironment(g, [0, 4], [[4], [0]])


def _counts(stats: SearchStats) -> tuple[int, int, int, int]:
    return (
        stats.nodes_expanded,
        stats.nodes_generated,
        stats.low_level_calls,
        stats.low_level_expansions,
    )


def test_cbs_within_its_budget_is_the_answer():
    g, env = _swap_env()
    r = solve_with_fallback(env, node_limit=1000, time_limit=None)
    assert r.status == "optimal" and r.solver == "cbs" and r.fallback_from is None
    assert r.paths == solve_cbs(env, node_limit=1000).paths


def test_past_cbs_budget_lacam_routes_and_every_search_is_counted():
    g, env = _swap_env()
    r = solve_with_fallback(env, node_limit=1, time_limit=None)
    assert r.status == "fallback_lacam" and r.solver == "lacam"
    assert r.fallback_from == "node_limit"
    assert validate_paths(g, env.starts, env.goals, r.paths) == []
    parts = [
        solve_cbs(env, node_limit=1, time_limit=None).stats,
        solve_lacam(env, node_limit=LACAM_NODE_LIMIT, time_limit=None).stats,
    ]
    assert _counts(r.stats) == _counts(SearchStats.total(parts))


def test_past_both_budgets_prioritized_planning_gives_collision_free_paths():
    grid, env = tunnel_env()
    r = solve_with_fallback(env, node_limit=30, time_limit=None, lacam_node_limit=0)
    assert r.status == "fallback_prioritized" and r.solver == "prioritized"
    assert r.fallback_from == "node_limit"
    errors = validate_paths(grid, env.starts, env.goals, r.paths)
    assert all("not on its goal" in e for e in errors)  # collision-free, maybe not at goal
    assert {int(e.split()[1].rstrip(":")) for e in errors} <= set(r.failed_agents)
    assert r.paths == solve_prioritized(env, safe=True).paths
    again = solve_with_fallback(env, node_limit=30, time_limit=None, lacam_node_limit=0)
    assert again.paths == r.paths and _counts(again.stats) == _counts(r.stats)


def test_a_time_limit_already_passed_falls_back_to_prioritized_planning():
    grid, env = tunnel_env()
    r = solve_with_fallback(env, node_limit=None, time_limit=0.0)
    assert r.status == "fallback_prioritized" and r.fallback_from == "time_limit"
    assert len(r.paths) == 4 and r.unsafe_agents == ()
