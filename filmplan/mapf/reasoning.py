"""Symmetry reasoning for CBS: target conflicts and corridor conflicts (CBSH2-RTC's
"T" and "C").

Target conflicts
----------------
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

Corridor conflicts
------------------
A *corridor* is a chain ``c_0, c_1, ..., c_L`` (``L >= 2``) whose inner vertices
``c_1 .. c_(L-1)`` each have exactly two usable neighbours, their chain neighbours
(:func:`find_corridor`), with ``c_0 != c_L``. A *corridor conflict* is a vertex or swap
conflict inside one between an agent ``a1`` crossing it from ``c_0`` to ``c_L`` and an
agent ``a2`` crossing it the other way: one must wait for the other, and plain CBS
branches on every step of the wait. With ``t1`` the earliest step ``a1`` can be on
``c_L`` under its constraints in the node, ``t1'`` the same with the move
``c_(L-1) -> c_L`` forbidden at every step (the bypass), and ``t2``, ``t2'`` those of
``a2`` for ``c_0`` (move ``c_1 -> c_0`` forbidden), the corridor split is

- child 1: :class:`~filmplan.mapf.env.RangeConstraint` — ``a1`` is not on ``c_L`` at
  any step in ``[0, T1]``, ``T1 = min(t1' - 1, t2 + L)``;
- child 2: ``a2`` is not on ``c_0`` at any step in ``[0, T2]``, ``T2 = min(t2' - 1,
  t1 + L)``

(Li, Harabor, Stuckey, Koenig 2021; their ``t1'`` is the earliest step "without
traversing the corridor", which CBSH2-RTC's code computes with one corridor edge barred
both ways. Barring only the last move into ``c_L`` is what the proof below needs; it
bars less, so ``t1'`` is never later and the ranges never longer).

*Why every solution lies in a child.* Take a solution that breaks both: ``a1`` is
first on ``c_L`` at a step ``y <= T1`` and ``a2`` first on ``c_0`` at ``x <= T2``.
Since ``y < t1'``, the last move of ``a1`` before ``y`` is ``c_(L-1) -> c_L`` (else its
path up to ``y`` never makes that move and keeps every constraint up to ``y``, so
``y >= t1'``). Going back from ``y - 1``, ``a1`` stays on inner vertices (their only
neighbours are in the chain, ``c_L`` is not visited before ``y``, and ``a1`` does not
start on an inner vertex) until a last step ``s1`` on ``c_0``; so ``y - s1 >= L``.
Likewise ``a2`` is on ``c_L`` at ``s2``, on inner vertices in between and on ``c_0`` at
``x``, ``x - s2 >= L``. On a chain the two cannot cross without meeting or swapping:
if ``s2 <= y`` and ``s1 <= x``, their positions along the chain are ordered one way at
``max(s1, s2)`` and the other way at ``min(y, x)``, and each moves by at most one
vertex a step, so they share a vertex or swap in between. Hence ``y < s2`` or ``x <
s1``. In the first case ``x >= s2 + L >= y + 1 + L >= t1 + L + 1 > T2``, in the second
``y >= x + 1 + L >= t2 + L + 1 > T1``: both contradict. The argument uses only the
vertex and swap rules, that ``t1``, ``t1'``, ``t2``, ``t2'`` are at most the true
earliest steps (they are exact searches under the node's constraints, which every
solution in the node keeps, moving obstacles and first moves included), that ``a1``
does not start on ``c_1 .. c_L`` and ``a2`` not on ``c_0 .. c_(L-1)``, and that the
graph is undirected; goals, extra rules and the time after ``y`` and ``x`` play no part.

*When it is applied.* :func:`corridor_split` checks what the proof needs (the corridor,
the starts); what makes the split useful (a vertex or swap conflict, not one of the
conflict relation; the two agents crossing the corridor in opposite directions on
their current paths; both current paths breaking their child's constraint, so that
both children change them); and, as a margin, the setting the paper proves it for:
both agents' goals static (track of length 1), neither agent committed to a first
move, no moving obstacle on or across a corridor vertex at any step, and no pair of the
conflict relation on one. Anywhere else the conflict gets the normal split.

References
----------
Li, Gange, Harabor, Stuckey, Ma, Koenig, "New techniques for pairwise symmetry breaking
in multi-agent path finding", ICAPS 2020; Li, Harabor, Stuckey, Koenig, "Pairwise
symmetry reasoning for multi-agent path finding search", Artificial Intelligence 301
(2021).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from filmplan.mapf.env import (
    Conflict,
    Environment,
    HoldOffConstraint,
    LengthConstraint,
    RangeConstraint,
)

__all__ = ["target_split", "find_corridor", "corridor_split", "Arrival"]

#: ``arrival(agent, target, barred, bound)``: the earliest step [steps] ``agent`` can be
#: on ``target`` under its constraints in the node, with the move ``barred`` (if not
#: None) forbidden at every step; None if not by ``bound`` (None: ever).
Arrival = Callable[[int, int, tuple[int, int] | None, int | None], int | None]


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


def _chain_ends(moves: Sequence[Sequence[int]], v: int) -> tuple[int, int] | None:
    """The two usable neighbours of ``v`` if it has exactly two, else None."""
    nbrs = set(moves[v][1:]) if moves[v] else set()
    nbrs.discard(v)
    if len(nbrs) != 2:
        return None
    x, y = sorted(nbrs)
    return x, y


def _walk(moves: Sequence[Sequence[int]], root: int, first: int) -> list[int] | None:
    """From ``root`` through its neighbour ``first`` along vertices of degree 2, up to
    and including the first vertex of another degree; None if the walk comes back to
    ``root`` (a cycle of degree-2 vertices)."""
    out = [first]
    prev, cur = root, first
    while (ends := _chain_ends(moves, cur)) is not None:
        nxt = ends[1] if ends[0] == prev else ends[0]
        if nxt == root:
            return None
        out.append(nxt)
        prev, cur = cur, nxt
    return out


def find_corridor(moves: Sequence[Sequence[int]], v: int) -> tuple[int, ...] | None:
    """The corridor through ``v``: the chain ``c_0 .. c_L`` of degree-2 vertices over the
    usable ``moves`` (``moves[u]``: ``u`` itself, then its usable neighbours) that holds
    ``v`` as an inner vertex, with its two end vertices (of another degree). None if
    ``v`` has not exactly two usable neighbours, or the chain closes (a cycle, or both
    ends on one vertex).

    Examples
    --------
    A path 0 - 1 - 2 - 3 with a pocket 4 at vertex 1:

    >>> moves = [(0, 1), (1, 0, 2, 4), (2, 1, 3), (3, 2), (4, 1)]
    >>> find_corridor(moves, 2)
    (1, 2, 3)
    >>> find_corridor(moves, 1) is None
    True
    """
    ends = _chain_ends(moves, v)
    if ends is None:
        return None
    left = _walk(moves, v, ends[0])
    right = _walk(moves, v, ends[1])
    if left is None or right is None or left[-1] == right[-1]:
        return None
    return (*reversed(left), v, *right)


def _crossing(path: Sequence[int], inner: set[int], k: int) -> tuple[int, int] | None:
    """The corridor ends ``path`` is on last before and first after step ``k``, where it
    is on an inner vertex (``inner``); None if it starts or stays (its path ends) inside."""
    last = len(path) - 1
    t = k
    while path[min(t, last)] in inner:
        if t == 0:
            return None
        t -= 1
    came = path[min(t, last)]
    t = k
    while path[min(t, last)] in inner:
        if t >= last:
            return None
        t += 1
    return came, path[t]


def _quiet(env: Environment, corridor: Sequence[int], agents: Sequence[int]) -> bool:
    """The margin of the module docstring: static goals, no first moves, no moving
    obstacle and no pair of the conflict relation on the corridor's vertices."""
    if any(len(env.goals[a]) != 1 or env.first_moves[a] is not None for a in agents):
        return False
    cells = set(corridor)
    if any(not cells.isdisjoint(vs) for vs in env.blocked_vertices):
        return False
    if any(u in cells or w in cells for es in env.blocked_edges for u, w in es):
        return False
    near = env.vertex_conflicts
    if near is not None and any(near[v] for v in cells):
        return False
    sweeps = env.edge_conflicts
    return sweeps is None or not any(u in cells or w in cells for u, w in sweeps)


def _first_visit(path: Sequence[int], v: int) -> int | None:
    """First step ``path`` is on ``v`` (held on its last vertex afterwards), or None."""
    for t, u in enumerate(path):
        if u == v:
            return t
    return None


def corridor_split(
    env: Environment,
    conflict: Conflict,
    paths: Sequence[Sequence[int]],
    arrival: Arrival,
) -> tuple[RangeConstraint, RangeConstraint] | None:
    """The corridor split of ``conflict`` (module docstring), or None if it is no
    corridor conflict, the margin fails, or a child would keep its agent's path.

    Parameters
    ----------
    env : Environment
        The world (its usable moves, starts, goal tracks, obstacles and relation).
    conflict : Conflict
        A conflict of the node.
    paths : sequence of sequence of int
        The node's path of each agent.
    arrival : Arrival
        Earliest arrival under the node's constraints (see :data:`Arrival`).

    Returns
    -------
    tuple of RangeConstraint or None
        The constraint of ``conflict.a``'s child first, then ``conflict.b``'s.
    """
    c = conflict
    if c.is_relation:
        return None
    moves = env.moves
    at: dict[int, int] = {c.a: c.k, c.b: c.k}
    corridor = find_corridor(moves, c.v if not c.is_edge else c.u)
    if c.is_edge:
        if corridor is not None:  # a on u at k, b on u at k + 1
            at[c.b] = c.k + 1
        else:
            corridor = find_corridor(moves, c.v)
            at[c.a] = c.k + 1
    if corridor is None:
        return None
    inner = set(corridor[1:-1])
    ways = {x: _crossing(paths[x], inner, at[x]) for x in (c.a, c.b)}
    way_a, way_b = ways[c.a], ways[c.b]
    if way_a is None or way_b is None or way_a[0] == way_a[1] or way_b != way_a[::-1]:
        return None
    a1, a2 = c.a, c.b
    if way_a[0] != corridor[0]:
        corridor = corridor[::-1]
    head, tail, length = corridor[0], corridor[-1], len(corridor) - 1
    starts = env.starts
    if starts[a1] in corridor[1:] or starts[a2] in corridor[:-1]:
        return None
    if not _quiet(env, corridor, (a1, a2)):
        return None
    return _ranges(paths, (a1, a2), (head, tail, corridor[1], corridor[-2], length), arrival)


def _ranges(
    paths: Sequence[Sequence[int]],
    agents: tuple[int, int],
    ends: tuple[int, int, int, int, int],
    arrival: Arrival,
) -> tuple[RangeConstraint, RangeConstraint] | None:
    """The two range constraints of a corridor conflict of ``agents`` (``a1`` crossing
    from ``head`` to ``tail``), or None if one would not break its agent's path."""
    a1, a2 = agents
    head, tail, after_head, before_tail, length = ends
    now1, now2 = _first_visit(paths[a1], tail), _first_visit(paths[a2], head)
    if now1 is None or now2 is None:
        return None
    t1 = arrival(a1, tail, None, None)
    t2 = arrival(a2, head, None, None)
    if t1 is None or t2 is None or now1 > t2 + length or now2 > t1 + length:
        return None
    # The bypasses: not entering the end from inside the corridor.
    by1 = arrival(a1, tail, (before_tail, tail), t2 + length)
    hi1 = t2 + length if by1 is None else min(by1 - 1, t2 + length)
    if now1 > hi1:
        return None
    by2 = arrival(a2, head, (after_head, head), t1 + length)
    hi2 = t1 + length if by2 is None else min(by2 - 1, t1 + length)
    if now2 > hi2:
        return None
    r1 = RangeConstraint(agent=a1, v=tail, lo=0, hi=hi1)
    r2 = RangeConstraint(agent=a2, v=head, lo=0, hi=hi2)
    return (r1, r2) if a1 < a2 else (r2, r1)
