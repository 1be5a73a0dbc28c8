"""Multi-agent path finding: conflict-based search, prioritized planning, validation.

Stage ``mapf`` of the pipeline. The solvers see the world only through the
:class:`~filmplan.mapf.env.Environment` protocol; :class:`GridEnvironment` is the
4-connected grid with waits, goal tracks (moving goals) and moving obstacles.

In the receding-horizon filming loop, build one environment per re-planning step:
each drone's goal is its *track* of goal cells, one per step from now (a static goal is
a track of one cell); actors are ``blocked_vertices[k]`` (cells they cover at step
``k``) and ``blocked_edges[k]`` (their moves from ``k`` to ``k + 1``), the last entry
held forever (append ``frozenset()`` to let them vanish after the horizon). Solve with
``solve_with_fallback(env, node_limit=N, time_limit=None)``: the node budgets make the
plan identical on every run, and the fallback (LaCAM, then prioritized planning) always
gives collision-free paths (agents that cannot reach their goals hold, and are listed in
``failed_agents``).

Examples
--------
>>> from filmplan.grid import Grid
>>> from filmplan.mapf import GridEnvironment, solve_cbs, validate_paths
>>> grid = Grid.from_rows(["@.@", "..."])
>>> env = GridEnvironment(grid, starts=[3, 5], goals=[[5], [3]])
>>> result = solve_cbs(env, node_limit=100)
>>> result.status, result.soc
('optimal', 7)
>>> validate_paths(grid, env.starts, env.goals, result.paths)
[]
"""

from filmplan.mapf.astar import AgentPlan, space_time_astar
from filmplan.mapf.cbs import CBSOptions, choose_conflict, solve_cbs
from filmplan.mapf.ecbs import solve_ecbs, solve_eecbs
from filmplan.mapf.env import (
    Capability,
    Conflict,
    Constraint,
    Environment,
    GraphEnvironment,
    GridEnvironment,
    MAPFResult,
    MoveTables,
    SearchStats,
    Status,
    UnsupportedError,
    path_conflicts,
)
from filmplan.mapf.fallback import solve_with_fallback
from filmplan.mapf.lacam import LaCAMOptions, solve_lacam
from filmplan.mapf.movingai import add_mapf_arguments, mapf_command, read_scenario, run_mapf
from filmplan.mapf.pibt import solve_pibt
from filmplan.mapf.prioritized import solve_prioritized
from filmplan.mapf.validate import join_times, validate_on, validate_paths

__all__ = [
    "AgentPlan",
    "CBSOptions",
    "LaCAMOptions",
    "Capability",
    "Conflict",
    "Constraint",
    "Environment",
    "GraphEnvironment",
    "GridEnvironment",
    "MAPFResult",
    "MoveTables",
    "SearchStats",
    "Status",
    "UnsupportedError",
    "add_mapf_arguments",
    "choose_conflict",
    "join_times",
    "mapf_command",
    "path_conflicts",
    "read_scenario",
    "run_mapf",
    "solve_cbs",
    "solve_ecbs",
    "solve_eecbs",
    "solve_lacam",
    "solve_pibt",
    "solve_prioritized",
    "solve_with_fallback",
    "space_time_astar",
    "validate_on",
    "validate_paths",
]
