"""Symmetry reasoning for CBS: target conflicts (CBSH2-RTC's "T").

A *target conflict* is a vertex conflict at step ``k`` on the goal of an agent ``a``
that is already done there (its join time is at most ``k``): another agent ``b``
runs over ``a``'s parked goal. Splitting it the usual way (``a`` or ``b`` not on the
goal at ``k``) only shifts it by a step and can take many nodes; the target split
branches on the whole symmetry instead:

- child for ``a``: :class:`~filmplan.mapf.env.LengthConstraint` — ``a`` is not done by
  step ``k`` (join time > ``k``);
- child for ``b``: :class:`~filmplan.mapf.env.HoldOffConstraint` — ``b`` is never on
  ``a``'s goal from step ``k`` on.

Every solution lies in one child: if ``a`` joins by ``k`` it holds its goal from ``k`` on
forever, so ``b`` cannot be there. This argument needs the goal to be *one vertex*:
it is used only for agents whose goal track has length 1 (static goals); a moving goal
(track longer than 1) never gets a target split.

References
----------
Li, Gange, Harabor, Stuckey, Ma, Koenig, "New techniques for pairwise symmetry breaking
in multi-agent path finding", ICAPS 2020; Li, Harabor, Stuckey, Koenig, "Pairwise
symmetry reasoning for multi-agent path finding search", Artificial Intelligence 301
(2021).
"""

from __future__ import annotations

from collections.abc import Sequence

from filmplan.mapf.env import Conflict, HoldOffConstraint, LengthConstraint

__all__ = ["target_split"]


def target_split(
    conflict: Conflict,
    costs: Sequence[int],
    tracks: Sequence[Sequence[int]],
) -> tuple[LengthConstraint, HoldOffConstraint] | None:
    """The target split of ``conflict``, or None if it is not a target conflict.

    Parameters
    ----------
    conflict : Conflict
        A conflict of the node.
    costs : sequence of int
        Join time [steps] of each agent's current path.
    tracks : sequence of sequence of int
        Goal track of each agent; only tracks of length 1 qualify.

    Examples
    --------
    >>> c = Conflict(a=0, b=1, k=5, v=7)
    >>> target_split(c, costs=[3, 9], tracks=[(7,), (2,)])[0]
    LengthConstraint(agent=0, k=5)
    """
    c = conflict
    if c.is_edge or c.is_relation:  # a relation conflict is not on the goal vertex
        return None
    for a, b in ((c.a, c.b), (c.b, c.a)):
        track = tracks[a]
        if len(track) == 1 and track[0] == c.v and costs[a] <= c.k:
            return LengthConstraint(agent=a, k=c.k), HoldOffConstraint(agent=b, k=c.k, v=c.v)
    return None
