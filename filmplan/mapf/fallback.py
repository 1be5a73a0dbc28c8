"""The one fallback policy: routes whatever CBS manages.

Optimal CBS within its budgets; past them LaCAM (complete, fast, not optimal); should
LaCAM fail too, prioritized planning's safe paths, which never collide (an agent that
cannot reach its goal holds and is listed in ``failed_agents``). The online loop routes
with it, and so can any caller that must have paths.
"""

from __future__ import annotations

import dataclasses
import logging

from filmplan.mapf.cbs import solve_cbs
from filmplan.mapf.env import Environment, MAPFResult, SearchStats, Status
from filmplan.mapf.lacam import solve_lacam
from filmplan.mapf.prioritized import solve_prioritized

__all__ = ["LACAM_NODE_LIMIT", "solve_with_fallback"]

logger = logging.getLogger(__name__)

#: LaCAM's budget in the fallback (configurations tried); counted, so deterministic.
LACAM_NODE_LIMIT = 200_000


def solve_with_fallback(
    env: Environment,
    *,
    node_limit: int | None,
    time_limit: float | None,
    lacam_node_limit: int | None = LACAM_NODE_LIMIT,
) -> MAPFResult:
    """Collision-free paths: CBS's optimum, else LaCAM's, else prioritized planning's.

    Parameters
    ----------
    env : Environment
    node_limit : int or None
        CBS's budget of high-level expansions.
    time_limit : float or None
        Wall-clock budget [s] of CBS, and again of LaCAM.
    lacam_node_limit : int or None
        LaCAM's budget of expansions.

    Returns
    -------
    MAPFResult
        CBS's result when it is ``optimal``; else LaCAM's paths with status
        ``fallback_lacam``, or prioritized planning's with ``fallback_prioritized``; then
        ``solver`` names the solver whose paths they are, ``fallback_from`` the CBS
        status, ``stats`` add up every search that ran (:meth:`SearchStats.total`).

    Examples
    --------
    >>> from filmplan.grid import Grid
    >>> from filmplan.mapf.env import GridEnvironment
    >>> env = GridEnvironment(Grid.from_rows(["@.@", "..."]), starts=[3, 5], goals=[[5], [3]])
    >>> r = solve_with_fallback(env, node_limit=0, time_limit=None)
    >>> r.status, r.solver, r.fallback_from
    ('fallback_lacam', 'lacam', 'node_limit')
    """
    best = solve_cbs(env, node_limit=node_limit, time_limit=time_limit)
    if best.status == Status.OPTIMAL:
        return best
    tried = [best]
    lacam = solve_lacam(env, node_limit=lacam_node_limit, time_limit=time_limit)
    tried.append(lacam)
    if lacam.status == Status.SOLVED:
        chosen = dataclasses.replace(lacam, status=Status.FALLBACK_LACAM)
    else:
        safe = solve_prioritized(env, safe=True)
        tried.append(safe)
        chosen = dataclasses.replace(safe, status=Status.FALLBACK_PRIORITIZED)
    logger.info("routes: CBS %s; %s", best.status, chosen.status)
    return dataclasses.replace(
        chosen,
        stats=SearchStats.total(r.stats for r in tried),
        fallback_from=best.status,
        message=f"cbs: {best.message}; {chosen.solver}: {chosen.message}",
    )
