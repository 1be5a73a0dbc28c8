"""A flyable reference along a grid route: the route's geometry with a new time law.

A CBS route moves one cell per step or waits, so it starts, stops and turns corners at
full speed in zero time; no drone with an acceleration bound can follow it. The
reference keeps the route's polyline (cell centres, so it stays in the route's cells) and
gives it a time law that a bounded-acceleration point can follow:

* the polyline is cut into *legs* where the route waits ``MIN_STOP`` steps or more: the
  reference stops there, as the route does, and leaves no earlier than the route
  leaves; shorter waits (a route that keeps pace with a slow actor moves and waits in
  turn) are flown through;
* within a leg, staircases are pulled straight: from each kept point the leg jumps to the
  farthest later point up to which the route is monotone in x and in y and that
  ``shortcut`` allows (the stage allows it when the bounding
  box of the two cells is free, so the straight segment has a free corridor box). A
  4-connected grid route towards a diagonal goal turns at every cell; the pulled one
  turns rarely, and only a turn costs speed;
* within a leg, the speed profile is the classic time-optimal one on the path (a
  backward pass from the stop, a forward pass from the start, each with the acceleration
  bound), under the speed bound and a lower speed at each turn, the one at which a
  circular arc with the bounded lateral acceleration stays within ``corner_deviation``
  of the corner (0 for a reversal);
* the reference stays behind an *envelope* of the route's progress: the progress joined
  linearly through the middle of each short wait, and through the arrival and the
  departure of each stop (so it waits there as the route does). Through short waits
  it keeps the route's average pace, at most half a wait ahead of or behind it.

Both passes are closed forms with running minima (``v_b^2(s) = min_{s' >= s}
(v_lim^2(s') + 2 a (s' - s))``), so the whole reference is a few numpy calls.

The tracking QP (:mod:`filmplan.smooth.track`) then smooths this reference within its
corridors; the lag behind the schedule is why drones get separation constraints there
and are certified against each other afterwards.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["retime"]

_STEP = 0.05  # arc-length resolution of the speed profile [m]
#: Waits of at least this many steps are stops; shorter ones are flown through.
MIN_STOP = 2


def _corner_speed(u_in: np.ndarray, u_out: np.ndarray, accel: float, deviation: float) -> float:
    cos = float(np.clip(u_in @ u_out, -1.0, 1.0))
    if cos > 0.999:
        return math.inf
    half = 0.5 * math.acos(cos)  # half the turn angle
    excess = 1.0 / max(math.cos(half), 1e-9) - 1.0
    return math.sqrt(accel * deviation / excess)


def _leg_profile(
    pts: np.ndarray, v_start: float, speed: float, accel: float, deviation: float
) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths and times along one leg (polyline ``pts``), from ``v_start`` to rest."""
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    total = float(cum[-1])
    if total <= 1e-12:
        return np.array([0.0]), np.array([0.0])
    n = max(2, math.ceil(total / _STEP) + 1)
    s = np.unique(np.concatenate([np.linspace(0.0, total, n), cum]))
    vlim2 = np.full(s.size, speed * speed)
    units = seg / np.maximum(lengths, 1e-12)[:, None]
    for k in range(1, len(pts) - 1):
        vc = _corner_speed(units[k - 1], units[k], accel, deviation)
        if math.isfinite(vc):
            vlim2[np.searchsorted(s, cum[k])] = min(vc * vc, speed * speed)
    vlim2[-1] = 0.0
    two_a = 2.0 * accel
    back = np.minimum.accumulate((vlim2 + two_a * s)[::-1])[::-1] - two_a * s
    start = min(v_start * v_start, float(back[0]))
    fwd = np.minimum.accumulate(np.minimum(back - two_a * s, start - 0.0 * s)) + two_a * s
    fwd[0] = start
    v = np.sqrt(np.maximum(np.minimum(back, fwd), 0.0))
    dt = 2.0 * np.diff(s) / np.maximum(v[:-1] + v[1:], 1e-9)
    return s, np.concatenate([[0.0], np.cumsum(dt)])


def _monotone_reach(pts: np.ndarray, idx: list[int], n: int) -> int:
    """The last position ``m`` in ``idx`` such that the route from ``pts[idx[n]]`` to
    ``pts[idx[m]]`` never reverses in x nor in y (``idx`` lists one point per move)."""
    signs = [0.0, 0.0]
    m = n
    while m + 1 < len(idx):
        step = pts[idx[m + 1]] - pts[idx[m]]
        for c in (0, 1):
            if abs(step[c]) > 1e-12:
                if signs[c] and np.sign(step[c]) != signs[c]:
                    return m
                signs[c] = float(np.sign(step[c]))
        m += 1
    return m


def retime(
    points: np.ndarray,
    step_t: np.ndarray,
    query_t: np.ndarray,
    *,
    speed: float,
    accel: float,
    start_speed: float = 0.0,
    corner_deviation: float = 0.2,
    shortcut: Callable[[int, int], bool] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the flyable reference at ``query_t``, and the move each lies on.

    Parameters
    ----------
    points : numpy.ndarray
        ``(K + 1, 2)`` the route's positions per step [m] (row 0 the drone's position,
        the others cell centres); equal consecutive rows are waits.
    step_t : numpy.ndarray
        ``(K + 1,)`` the step times [s].
    query_t : numpy.ndarray
        Times to evaluate [s] (any shape).
    speed, accel : float
        Speed [m/s] and acceleration [m/s^2] of the profile. Where the envelope binds
        the reference keeps the route's own pace instead (at most one cell per step).
    start_speed : float
        Speed along the first move at ``step_t[0]`` [m/s].
    corner_deviation : float
        How far a turn may cut the corner at the corner speed [m].
    shortcut : callable, optional
        ``shortcut(i, j)``: whether the reference may fly straight from ``points[i]`` to
        ``points[j]`` (``i < j`` in one leg); without it the polyline is kept.

    Returns
    -------
    positions : numpy.ndarray
        ``query_t.shape + (2,)`` positions [m]; held at the end.
    move : numpy.ndarray
        ``query_t.shape + (2,)``: indices ``(i, j)`` of the segment
        ``points[i] -> points[j]`` each position lies on (the next segment out of a
        waiting point; at the end a wait ``(K, K)``).

    Examples
    --------
    >>> pts = np.array([[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [2.5, 0.5]])
    >>> p, k = retime(pts, np.array([0.0, 0.5, 1.0, 1.5]), np.array([0.0, 0.5, 5.0]),
    ...               speed=2.0, accel=3.0)
    >>> p.round(3).tolist(), k.tolist()  # behind the schedule early on, at the end at rest
    ([[0.5, 0.5], [0.875, 0.5], [2.5, 0.5]], [[0, 1], [0, 1], [3, 3]])
    """
    pts = np.asarray(points, dtype=float)
    step_t = np.asarray(step_t, dtype=float)
    K = len(pts) - 1
    moves = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12  # (K,)
    # Legs end where the route stops for MIN_STOP steps or more (shorter waits, as when
    # a route walks with a slow actor, are flown through at the average speed).
    legs: list[tuple[int, int]] = []
    k = 0
    while k < K:
        if not moves[k]:
            k += 1
            continue
        j = k
        while j < K:
            if moves[j]:
                j += 1
                continue
            w = j
            while w < K and not moves[w]:
                w += 1
            if w - j >= MIN_STOP or w == K:
                break
            j = w
        legs.append((k, j))
        k = j
    # Kept points: leg ends, and within a leg its staircases pulled straight.
    keep = {0, K}
    for k, j in legs:
        idx = [k] + [i for i in range(k + 1, j + 1) if moves[i - 1]]
        keep.update((k, j))
        n = 0
        while n < len(idx) - 1:
            far = n + 1
            if shortcut is not None:
                # Only a staircase (monotone in x and in y) may be pulled straight: a
                # route that turns back must be flown as it is.
                for cand in range(_monotone_reach(pts, idx, n), n + 1, -1):
                    if shortcut(idx[n], idx[cand]):
                        far = cand
                        break
            keep.add(idx[far])
            n = far
    kept = np.array(sorted(keep))
    kp = pts[kept]
    seg = np.linalg.norm(np.diff(kp, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at each kept point
    # The route's progress per step along the kept polyline: between two kept points in
    # proportion to the moves made, so waits hold it.
    done = np.concatenate([[0], np.cumsum(moves)])
    progress = np.interp(done, done[kept], arc)
    # Envelope: the route's progress joined linearly through the middle of each short
    # wait (where it arrives at a point and where it leaves it, both, at stops of
    # MIN_STOP steps or more and at the end). Through a move-wait-move walk it is the
    # walk's average pace, at most half a short wait ahead of or behind the route.
    knot_t, knot_s = [], []
    k = 0
    while k <= K:
        w = k
        while w < K and progress[w + 1] <= progress[k] + 1e-12:
            w += 1
        if w - k >= MIN_STOP or w == K:
            knot_t += [step_t[k], step_t[w]]
            knot_s += [progress[k], progress[k]]
        else:
            knot_t.append(0.5 * (step_t[k] + step_t[w]))
            knot_s.append(progress[k])
        k = w + 1
    envelope_t, envelope_s = np.array(knot_t), np.array(knot_s)
    times, arcs = [float(step_t[0])], [0.0]
    for n, (k, j) in enumerate(legs):
        a, b = int(np.searchsorted(kept, k)), int(np.searchsorted(kept, j))
        s, t = _leg_profile(
            kp[a : b + 1], start_speed if n == 0 and k == 0 else 0.0, speed, accel, corner_deviation
        )
        begin = max(float(step_t[k]), times[-1])
        times.extend((begin + t).tolist())
        arcs.extend((arc[a] + s).tolist())
    tt, ss = np.array(times), np.array(arcs)
    order = np.argsort(tt, kind="stable")
    q = np.asarray(query_t, dtype=float)
    s_ref = np.minimum(np.interp(q, tt[order], ss[order]), np.interp(q, envelope_t, envelope_s))
    x = np.interp(s_ref, arc, kp[:, 0])
    y = np.interp(s_ref, arc, kp[:, 1])
    idx = np.clip(np.searchsorted(arc, s_ref + 1e-12, side="right") - 1, 0, len(kept) - 1)
    nxt = np.minimum(idx + 1, len(kept) - 1)
    move = np.stack([kept[idx], kept[nxt]], axis=-1)
    return np.stack([x, y], axis=-1), move
