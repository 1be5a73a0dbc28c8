"""Where each camera looks, sample by sample: at the actor that most needs it.

A drone is assigned one actor, but at a given moment its camera may film another one
better: while it flies to its viewpoint, when its own actor is out of sight, or when
another drone films its actor already. :func:`choose_targets` picks, at each sample of a
drone's reference, among the actors it could film from there (in range, clear sight
line; the yaw is what is being chosen), by *need*:

1. its own actor, when no drone planned so far films it then;
2. an actor no drone is assigned to and no drone planned so far films then;
3. another drone's actor that no drone planned so far films then;
4. its own actor;
5. any other.

With nothing to film it looks at its own actor (ready for when it comes into sight), or
with no actor of its own at the nearest actor. A look away from the own actor shorter
than ``min_run`` samples is dropped: turning there and back would cost more of the shot
than it films (the yaw rate is bounded). ``planner.yaw: assigned`` keeps the camera on
the assigned actor throughout (the paper's behaviour).

:func:`clear_frame` then turns the camera, by at most ``FRAME_SHIFT`` from the bearing
to the actor it films, so that as few other drones as it can manage are in the shot
(``planner.frame: clear``; Bucker et al.'s mutual visibility): the actor stays in the
frame, off its centre. With ``planner.frame: group`` the turn, by at most
``GROUP_SHIFT``, first holds in the frame as many as it can of the other actors the
camera could film there and no drone planned so far films (the paper's fewer-drones
case: one camera on a group), and only then keeps the drones out.

:func:`start_yaws` is where the cameras look before take-off, where the yaw is free
(the drones rest at their starts): the frames that together film the most of what the
starts allow, rather than each camera's own actor (:func:`own_actor`, faced by
:func:`camera_yaw`), which is often out of range then.
"""

from __future__ import annotations

import math

import numpy as np

from filmplan.grid import Grid, wrap_angle
from filmplan.scene import FOV_TOLERANCE, Camera

__all__ = [
    "FRAME_SHIFT",
    "GROUP_SHIFT",
    "GROUP_TRIES",
    "camera_yaw",
    "choose_targets",
    "clear_frame",
    "filmed",
    "filmable",
    "own_actor",
    "start_yaws",
]

#: Largest turn [rad] of a camera away from the bearing to its actor to keep other
#: drones out of the shot: 20 deg of a 45 deg half field of view leaves the actor
#: 25 deg inside the frame's edge for the yaw's tracking error.
FRAME_SHIFT = math.radians(20.0)
#: Turns tried, evenly spread over ``[-FRAME_SHIFT, FRAME_SHIFT]``.
FRAME_TRIES = 9
#: Largest turn [rad] with ``frame="group"``: 35 deg of a 45 deg half field of view
#: leaves the filmed actor 10 deg inside the frame's edge, so a frame holds more of a
#: group, at the price of less room for the yaw's tracking error (coverage against the
#: 20 deg clear frame: docs/filming.md, "Measured").
GROUP_SHIFT = math.radians(35.0)
#: Turns tried with ``frame="group"``, evenly spread over ``[-GROUP_SHIFT, GROUP_SHIFT]``.
GROUP_TRIES = 15


def _smallest_first(shift: float, tries: int) -> np.ndarray:
    """``tries`` turns evenly spread over ``[-shift, shift]``, smallest first (the
    counter-clockwise one of two equal turns first)."""
    spread = np.linspace(-shift, shift, tries)
    return spread[np.argsort(np.abs(spread) - 1e-9 * spread, kind="stable")]


_TURNS = _smallest_first(FRAME_SHIFT, FRAME_TRIES)
_GROUP_TURNS = _smallest_first(GROUP_SHIFT, GROUP_TRIES)


def filmable(grid: Grid, camera: Camera, xy: np.ndarray, actors: np.ndarray) -> np.ndarray:
    """``(n, ...)`` bool: whether a camera at ``xy`` (``(..., 2)`` [m]) yawed at actor
    ``a`` films it, ``actors`` ``(n, ..., 2)`` at the same times (range and sight line
    of the coverage rule)."""
    rel = actors - xy[None]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    ok = (dist >= camera.min_range) & (dist <= camera.max_range)
    idx = np.nonzero(ok)
    if len(idx[0]):
        ok[idx] = grid.lines_of_sight(np.broadcast_to(xy, actors.shape)[idx], actors[idx])
    return ok


def filmed(grid: Grid, camera: Camera, pose: np.ndarray, actors: np.ndarray) -> np.ndarray:
    """``(n, ...)`` bool: which actors a camera at ``pose`` (``(..., 3)``: x, y [m], yaw
    [rad]) films by the coverage rule, ``actors`` ``(n, ..., 2)``."""
    rel = actors - pose[None, ..., :2]
    off = np.abs(wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - pose[None, ..., 2]))
    return filmable(grid, camera, pose[..., :2], actors) & (off <= camera.half_fov + FOV_TOLERANCE)


def own_actor(xy: np.ndarray, targets: np.ndarray, actors: np.ndarray) -> np.ndarray:
    """``(T,)``: the actor a camera at each of ``(T, 2)`` positions films, ``targets``
    (``(T,)``), or where that is -1 (none), the nearest of the actors at ``(n, T, 2)``."""
    rel = actors - xy[None]
    nearest = np.argmin(np.hypot(rel[..., 0], rel[..., 1]), axis=0)
    return np.where(targets >= 0, targets, nearest)


def camera_yaw(xy: np.ndarray, targets: np.ndarray, actors: np.ndarray) -> np.ndarray:
    """The camera facing the filmed actor: ``(T,)`` yaw [rad] from ``(T, 2)`` positions
    to the actor each films (:func:`own_actor`), with the actors at ``(n, T, 2)``
    positions; the straight-line model's camera, and every drone's before take-off."""
    look = (actors - xy[None])[own_actor(xy, targets, actors), np.arange(xy.shape[0])]
    return np.arctan2(look[:, 1], look[:, 0])


def start_yaws(
    grid: Grid, camera: Camera, starts: np.ndarray, actors: np.ndarray, assigned: np.ndarray
) -> np.ndarray:
    """``(m,)`` [rad]: the yaw each camera holds before take-off, so that the shot's first
    samples film what the starts allow.

    Greedily, the (drone, frame) that films the most actors no frame chosen before films
    is fixed first, on the drones' ``starts`` (``(m, 2)``) with the actors at ``actors``
    (``(n, 2)``); its own actor (``assigned``, -1: none) breaks ties. The frames tried
    turn by at most :data:`GROUP_SHIFT` off an actor the drone can film (range, sight
    line), so each stays 10 deg inside the edge. A drone that adds nothing faces its
    own actor (or the nearest), as before take-off without this; so do all of them in
    the rare case where that films more actors than the greedy choice.

    Two actors on one side film more than the drone's own alone on the other:

    >>> g = Grid.from_rows(["." * 12] * 3)
    >>> starts = np.array([[6.0, 1.5]])
    >>> actors = np.array([[3.0, 1.5], [9.0, 1.5], [9.5, 2.5]])
    >>> round(math.degrees(float(start_yaws(g, Camera(), starts, actors, np.array([0]))[0])))
    0
    """
    m, n = len(starts), len(actors)
    if not n:
        return np.zeros(m)
    rel = actors[None] - starts[:, None]  # (m, n, 2)
    bearing = np.arctan2(rel[..., 1], rel[..., 0])
    at_starts = np.broadcast_to(actors[:, None], (n, m, 2))
    who = own_actor(starts, assigned, at_starts)
    facing = bearing[np.arange(m), who]  # camera_yaw's, from the bearings at hand
    out = facing.copy()
    can = filmable(grid, camera, starts, at_starts).T
    if not can.any():
        return facing
    half = camera.half_fov + FOV_TOLERANCE
    turns = np.linspace(-GROUP_SHIFT, GROUP_SHIFT, GROUP_TRIES)
    # Per drone, its frames' yaws, the actors each films and its turn off its actor.
    frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for d in range(m):
        yaws = (bearing[d, can[d]][:, None] + turns[None]).ravel()
        holds = can[d][None] & (np.abs(wrap_angle(bearing[d][None] - yaws[:, None])) <= half)
        frames.append((yaws, holds, np.tile(np.abs(turns), int(can[d].sum()))))
    filmed_now = np.zeros(n, dtype=bool)
    free = np.ones(m, dtype=bool)
    while free.any():
        best: tuple[int, int, int, int] = (0, 0, -1, -1)  # (new actors, own, drone, frame)
        for d in np.flatnonzero(free).tolist():
            yaws, holds, turn = frames[d]
            if not len(yaws):
                continue
            new = (holds & ~filmed_now[None]).sum(axis=1)
            own = holds[:, who[d]].astype(int)
            f = int(np.lexsort((turn, -own, -new))[0])
            if (int(new[f]), int(own[f])) > best[:2]:
                best = (int(new[f]), int(own[f]), d, f)
        if best[0] == 0:
            break
        d, f = best[2], best[3]
        out[d] = frames[d][0][f]
        filmed_now |= frames[d][1][f]
        free[d] = False
    # Greedy may (rarely) film fewer than every camera facing its own actor.
    faced = (can & (np.abs(wrap_angle(bearing - facing[:, None])) <= half)).any(axis=0)
    return facing if faced.sum() > filmed_now.sum() else out


def choose_targets(
    own: int,
    can: np.ndarray,
    taken: np.ndarray,
    assigned: np.ndarray,
    xy: np.ndarray,
    actors: np.ndarray,
    *,
    min_run: int,
) -> np.ndarray:
    """The actor to look at per sample (module notes).

    Parameters
    ----------
    own : int
        The drone's assigned actor (-1: none).
    can : numpy.ndarray
        ``(n, K)`` bool: :func:`filmable` from the drone's reference, ``K`` samples in
        time order.
    taken : numpy.ndarray
        ``(n, K)`` bool: filmed then by a drone planned already.
    assigned : numpy.ndarray
        ``(n,)`` bool: some drone is assigned the actor.
    xy : numpy.ndarray
        ``(K, 2)`` the drone's reference [m].
    actors : numpy.ndarray
        ``(n, K, 2)`` [m].
    min_run : int
        Shortest look away from ``own``, in samples.

    Returns
    -------
    numpy.ndarray
        ``(K,)`` actor indices.

    Examples
    --------
    >>> can = np.array([[True, False, False, True], [False, True, True, True]])
    >>> taken = np.zeros((2, 4), bool)
    >>> xy, actors = np.zeros((4, 2)), np.ones((2, 4, 2))
    >>> choose_targets(0, can, taken, np.array([True, False]), xy, actors, min_run=2).tolist()
    [0, 1, 1, 0]
    >>> choose_targets(0, can, taken, np.array([True, False]), xy, actors, min_run=3).tolist()
    [0, 0, 0, 0]
    """
    n, k = can.shape
    dist = np.hypot(*np.moveaxis(actors - xy[None], -1, 0))  # (n, K)
    mine = np.arange(n)[:, None] == own
    rank = np.select(
        [mine & ~taken, ~assigned[:, None] & ~taken, ~taken, mine],
        [4.0, 3.0, 2.0, 1.0],
        0.0,
    )
    # Within a rank, nearer first (a distance is below 1e6 m).
    score = np.where(can, rank * 1e6 - dist, -np.inf)
    best = np.argmax(score, axis=0)
    fallback = own if own >= 0 else np.argmin(dist, axis=0)
    out = np.where(np.isfinite(score[best, np.arange(k)]), best, fallback)
    if own < 0:
        return out.astype(np.int64)
    # Drop looks away from the own actor shorter than min_run samples.
    away = out != own
    edges = np.flatnonzero(np.diff(np.concatenate([[0], away.astype(np.int8), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start < min_run:
            out[start:stop] = own
    return out.astype(np.int64)


def clear_frame(
    xy: np.ndarray,
    look: np.ndarray,
    others: np.ndarray,
    camera: Camera,
    *,
    actors: np.ndarray | None = None,
    want: np.ndarray | None = None,
) -> np.ndarray:
    """Per sample, the turn [rad] from the bearing ``look`` (to the filmed actor) that
    leaves the fewest ``others`` in the shot (in range, inside the field of view; sight
    lines are not tested, so a hidden drone counts), the smallest turn among equals (the
    counter-clockwise one on a tie): 0 where no other drone is in the shot anyway.

    With ``actors`` and ``want`` (``frame="group"``) the turn, one of ``GROUP_TRIES``
    up to ``GROUP_SHIFT``, first holds the most ``want``-ed actors inside the field of
    view, then the fewest others, then is the smallest.

    Parameters
    ----------
    xy : numpy.ndarray
        ``(..., 2)`` the camera [m].
    look : numpy.ndarray
        ``(...)`` the bearing [rad] from the camera to the actor it films.
    others : numpy.ndarray
        ``(k, ..., 2)`` the other drones at the same samples [m].
    camera : Camera
    actors : numpy.ndarray, optional
        ``(n, ..., 2)`` the actors at the same samples [m].
    want : numpy.ndarray, optional
        ``(n, ...)`` bool: the actors worth holding in the frame (the camera could film
        them from ``xy`` and no one else films them).

    >>> cam = Camera()
    >>> xy, look = np.zeros((1, 2)), np.zeros(1)  # the actor straight ahead, along +x
    >>> other = np.array([[[5.0, 4.5]]])  # 42 deg left of the actor: in the shot, until
    >>> round(math.degrees(float(clear_frame(xy, look, other, cam)[0])))  # a 5 deg turn
    -5
    >>> group = np.array([[[5.0, 0.0]], [[4.0, 5.0]]])  # a second actor 51 deg left
    >>> want = np.array([[False], [True]])
    >>> none = np.zeros((0, 1, 2))
    >>> round(math.degrees(float(clear_frame(xy, look, none, cam, actors=group, want=want)[0])))
    10
    """
    shape = np.shape(xy)[:-1]
    group = actors is not None and want is not None and bool(np.any(want))
    if not len(others) and not group:
        return np.zeros(shape)
    turns = _GROUP_TURNS if group else _TURNS
    score = np.zeros((len(turns),) + shape)
    if len(others):
        rel = others - xy[None]
        score += _in_view(rel, look, _in_range(rel, camera), turns, camera)  # drones in the shot
    if group:
        assert actors is not None and want is not None
        held = _in_view(actors - xy[None], look, np.asarray(want, dtype=bool), turns, camera)
        score -= (len(others) + 1) * held  # an actor held outweighs every drone
    return turns[np.argmin(score, axis=0)]


def _in_range(rel: np.ndarray, camera: Camera) -> np.ndarray:
    """``(k, ...)`` bool: the points at ``rel`` (``(k, ..., 2)``, from the camera [m])
    within the camera's range."""
    dist = np.hypot(rel[..., 0], rel[..., 1])
    return (dist >= camera.min_range) & (dist <= camera.max_range)


def _in_view(
    rel: np.ndarray,
    look: np.ndarray,
    mask: np.ndarray,
    turns: np.ndarray,
    camera: Camera,
) -> np.ndarray:
    """``(tries, ...)``: how many of the points at ``rel`` (``(k, ..., 2)``, from the
    camera [m], counted where ``mask``) are inside the field of view of the camera yawed
    ``look`` plus each turn."""
    bearing = np.arctan2(rel[..., 1], rel[..., 0])
    pad = (1,) * np.ndim(look)
    off = wrap_angle(bearing[None] - look[None, None] - turns.reshape((-1, 1) + pad))
    inside = mask[None] & (np.abs(off) <= camera.half_fov + FOV_TOLERANCE)
    return inside.sum(axis=1)
