"""Tests of the flyable reference (filmplan.smooth.retime): known answers and properties.

What is asserted about the time law, and why (the envelope makes some naive claims false):

* the reference is ``s_ref(t) = min(profile(t), envelope(t))`` along the kept polyline. The
  profile's slope is below ``speed``; the envelope's slope is the route's own pace, at
  most one cell per step. So the finite-difference (FD) speed is bounded by
  ``max(speed, cell / step)``, not by ``speed`` alone (see the xfail test below);
* the profile's tangential acceleration is bounded by ``accel``, but the envelope and
  the switches between it and the profile are kinks (an instant change of speed). So the
  acceleration bound is asserted only on routes where the envelope never binds: every
  wait is a stop (``>= MIN_STOP`` steps), no shortcuts, and ``speed <= cell / step``;
  and it is the *tangential* acceleration (along the arc), since the reference turns
  corners of the polyline instantly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from filmplan.smooth.retime import MIN_STOP, retime

DT = 0.5  # step [s]
CELL = 1.0  # cell side [m]
PACE = CELL / DT  # the route's speed when it moves every step [m/s]
MOVES = {"E": (1, 0), "W": (-1, 0), "N": (0, 1), "S": (0, -1), ".": (0, 0)}


def _route(
    start: tuple[int, int], actions: str, size: int = 6, *, off_grid: str = "wait"
) -> np.ndarray:
    """Cell centres of a 4-connected route on a ``size`` x ``size`` grid; '.' waits, and a
    move off the grid waits too (``off_grid="wait"``) or is dropped (``"drop"``)."""
    i, j = start
    out = [(i, j)]
    for a in actions:
        di, dj = MOVES[a]
        if 0 <= i + di < size and 0 <= j + dj < size:
            i, j = i + di, j + dj
        elif off_grid == "drop":
            continue
        out.append((i, j))
    return (np.array(out, dtype=float) + 0.5) * CELL


def _steps(pts: np.ndarray, t0: float = 0.0) -> np.ndarray:
    return t0 + DT * np.arange(len(pts))


def _kept(pts, step_t, **kw) -> list[int]:
    """The kept points, read from the move pairs on a dense query grid."""
    q = np.linspace(step_t[0], step_t[-1] + 60.0, 40_001)
    _, move = retime(pts, step_t, q, **kw)
    # Point 0 is always kept; a zero-length first segment never shows in the moves.
    return sorted({0} | set(np.unique(move).tolist()))


def _arc(pts: np.ndarray, kept: list[int], pos: np.ndarray, move: np.ndarray) -> np.ndarray:
    """Arc length along the kept polyline of every position (on its move's segment)."""
    kp = pts[kept]
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(kp, axis=0), axis=1))])
    start = cum[np.searchsorted(kept, move[:, 0])]
    return start + np.linalg.norm(pos - pts[move[:, 0]], axis=1)


def _dist_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    ll = np.einsum("nc,nc->n", ab, ab)
    s = np.clip(np.einsum("nc,nc->n", p - a, ab) / np.maximum(ll, 1e-300), 0.0, 1.0)
    s = np.where(ll > 0, s, 0.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def _wait_runs(pts: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs ``(k, w)``: ``pts[k] == ... == pts[w]``, ``w > k``."""
    moves = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12
    runs, k = [], 0
    while k < len(moves):
        if moves[k]:
            k += 1
            continue
        w = k
        while w < len(moves) and not moves[w]:
            w += 1
        runs.append((k, w))
        k = w
    return runs


# --------------------------------------------------------------------- known answers
def test_docstring_example_known_answer():
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [2.5, 0.5]])
    p, k = retime(
        pts, np.array([0.0, 0.5, 1.0, 1.5]), np.array([0.0, 0.5, 5.0]), speed=2.0, accel=3.0
    )
    # From rest at a = 3 m/s^2: 0.5 * 3 * 0.5^2 = 0.375 m after 0.5 s.
    np.testing.assert_allclose(p, [[0.5, 0.5], [0.875, 0.5], [2.5, 0.5]], atol=1e-3)
    assert k.tolist() == [[0, 1], [0, 1], [3, 3]]


def test_straight_line_is_the_trapezoidal_profile():
    # 8 cells east, no waits, speed 1 < the route's pace 2: the reference is the
    # time-optimal bang-coast-bang profile from rest to rest (a = 2: 0.5 s, 0.25 m each).
    pts = _route((0, 0), "EEEEEEEE", size=10)
    step_t = _steps(pts)
    t = np.array([0.25, 0.5, 4.0, 8.25, 8.5, 20.0])
    p, move = retime(pts, step_t, t, speed=1.0, accel=2.0)
    # Along the arc: 0.5 a t^2, then 0.25 + (t - 0.5), and the mirror image at the end.
    expect = [0.0625, 0.25, 3.75, 8.0 - 0.0625, 8.0, 8.0]
    np.testing.assert_allclose(p[:, 0] - 0.5, expect, atol=5e-3)  # 0.05 m arc grid
    np.testing.assert_allclose(p[:, 1], 0.5)
    assert move[-1].tolist() == [8, 8]


def test_starts_at_the_first_point_and_holds_before_it():
    pts = _route((2, 2), "EEN..W")
    pts[0] += [0.2, -0.1]  # the drone's position is off the centre
    step_t = _steps(pts, t0=3.0)
    p, move = retime(pts, step_t, np.array([0.0, 3.0]), speed=1.5, accel=3.0)
    np.testing.assert_array_equal(p, [pts[0], pts[0]])
    assert move.tolist() == [[0, 1], [0, 1]]


def test_start_speed_gives_a_head_start():
    pts = _route((0, 0), "EEEEE", size=8)
    step_t = _steps(pts)
    t = np.array([0.4])
    rest, _ = retime(pts, step_t, t, speed=1.8, accel=2.0)
    moving, _ = retime(pts, step_t, t, speed=1.8, accel=2.0, start_speed=1.5)
    # Tolerances: the profile is piecewise linear on a 0.05 m arc grid.
    assert rest[0, 0] - 0.5 == pytest.approx(0.5 * 2.0 * 0.4**2, abs=5e-3)
    # From 1.5 m/s: 0.15 s of a = 2 up to the speed 1.8 (0.2475 m), then 0.25 s at 1.8.
    assert moving[0, 0] - 0.5 == pytest.approx(0.2475 + 0.45, abs=5e-3)


def test_query_shape_is_kept():
    pts = _route((0, 0), "EN")
    p, move = retime(pts, _steps(pts), np.zeros((2, 3)), speed=1.0, accel=1.0)
    assert p.shape == (2, 3, 2) and move.shape == (2, 3, 2)


def test_stop_of_min_stop_steps_is_held_until_the_route_leaves():
    # Two cells east, wait MIN_STOP steps, two cells east.
    pts = _route((0, 0), "EE" + "." * MIN_STOP + "EE", size=8)
    step_t = _steps(pts)
    leave = step_t[2 + MIN_STOP]
    q = np.linspace(0.0, 12.0, 2401)
    p, _ = retime(pts, step_t, q, speed=2.0, accel=4.0)
    x = p[:, 0]
    at_stop = np.abs(x - 2.5) < 1e-12
    assert at_stop.any(), "never reaches the stop"
    assert np.all(x[q < leave] <= 2.5 + 1e-12), "leaves before the route does"
    arrive = q[np.argmax(at_stop)]
    assert arrive < leave
    assert np.all(at_stop[(q >= arrive) & (q <= leave)])  # at rest there until then
    np.testing.assert_allclose(p[-1], pts[-1])


def test_short_wait_is_flown_through():
    # One wait step (< MIN_STOP) in a straight run: no stop at the wait cell.
    assert MIN_STOP >= 2
    pts = _route((0, 0), "EE.EE", size=8)
    q = np.linspace(0.0, 6.0, 1201)
    p, _ = retime(pts, _steps(pts), q, speed=2.0, accel=4.0)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(q)
    near = np.abs(p[:-1, 0] - 2.5) < 0.05
    assert near.any() and speed[near].min() > 0.5


def test_reversal_is_not_shortcut_and_stops_at_the_turn():
    # Out and back on a line: not monotone, so no shortcut may skip the far end, and a
    # reversal has corner speed 0.
    pts = _route((0, 0), "EEEWWW", size=8)
    q = np.linspace(0.0, 10.0, 4001)
    p, _ = retime(pts, _steps(pts), q, speed=2.0, accel=3.0, shortcut=lambda i, j: True)
    far = np.argmax(p[:, 0])
    assert p[far, 0] == pytest.approx(3.5, abs=1e-3)  # instantly at rest there: between samples
    h = q[1] - q[0]
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / h
    # At rest at the turn, to the profile's resolution: its speed is piecewise constant on
    # a 0.05 m arc grid, so the last cell before a stop is flown at about
    # sqrt(2 a 0.05) / 2 = 0.27 m/s; a corner that is not a reversal would allow 2 m/s.
    assert min(v[far - 1], v[far]) < math.sqrt(2.0 * 3.0 * 0.05)
    np.testing.assert_allclose(p[-1], pts[-1])


def test_u_turn_keeps_the_far_side():
    # East 2, north 1, west 2: a shortcut may cut the first corner, never the far side.
    pts = _route((0, 0), "EENWW")
    q = np.linspace(0.0, 10.0, 2001)
    p, _ = retime(pts, _steps(pts), q, speed=2.0, accel=3.0, shortcut=lambda i, j: True)
    assert p[:, 0].max() == pytest.approx(2.5, abs=1e-3)
    np.testing.assert_allclose(p[-1], [0.5, 1.5])


def _turns(p: np.ndarray) -> int:
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9]
    u = d / np.linalg.norm(d, axis=1)[:, None]
    return int(np.sum(np.einsum("nc,nc->n", u[1:], u[:-1]) < 1 - 1e-6))


def test_staircase_is_pulled_straight():
    pts = _route((0, 0), "ENENENEN")  # (0.5, 0.5) to (4.5, 4.5), a turn at every cell
    step_t = _steps(pts)
    q = np.linspace(0.0, 12.0, 2401)
    kept, _ = retime(pts, step_t, q, speed=2.0, accel=3.0)
    pulled, move = retime(pts, step_t, q, speed=2.0, accel=3.0, shortcut=lambda i, j: True)
    length = lambda p: float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())  # noqa: E731
    # Sampled lengths (chords cut the corners by a little).
    assert length(kept) == pytest.approx(8.0, abs=0.02)
    assert length(pulled) == pytest.approx(4.0 * math.sqrt(2.0), abs=1e-6)  # the diagonal
    assert _turns(pulled) == 0 < _turns(kept)
    assert {tuple(m) for m in move.tolist()} == {(0, 8), (8, 8)}
    np.testing.assert_allclose(pulled[-1], kept[-1])


def test_shortcut_is_asked_and_respected():
    pts = _route((0, 0), "ENENENEN")
    asked = []

    def only_short(i: int, j: int) -> bool:
        asked.append((i, j))
        return j - i <= 2

    q = np.linspace(0.0, 12.0, 241)
    _, move = retime(pts, _steps(pts), q, speed=2.0, accel=3.0, shortcut=only_short)
    assert asked and all(i < j for i, j in asked)
    assert all(j - i <= 2 for i, j in move.tolist())


# --------------------------------------------------------------------- properties
@st.composite
def routes(draw, *, stops_only: bool = False):
    size = 6
    start = (draw(st.integers(0, size - 1)), draw(st.integers(0, size - 1)))
    if stops_only:
        # Moves, and waits of MIN_STOP..MIN_STOP+2 steps: the envelope never binds.
        parts = draw(
            st.lists(
                st.one_of(
                    st.text("NSEW", min_size=1, max_size=4),
                    st.integers(MIN_STOP, MIN_STOP + 2).map(lambda n: "." * n),
                ),
                min_size=1,
                max_size=6,
            )
        )
        return _route(start, "".join(parts), size, off_grid="drop")
    return _route(start, draw(st.text("NSEW.", min_size=1, max_size=16)), size)


@settings(max_examples=60)
@given(
    pts=routes(),
    speed=st.floats(0.5, 3.0),
    accel=st.floats(1.0, 6.0),
    shortcut=st.booleans(),
)
def test_reference_stays_on_its_moves_and_within_the_pace(pts, speed, accel, shortcut):
    step_t = _steps(pts, t0=1.0)
    kw = dict(speed=speed, accel=accel, shortcut=(lambda i, j: True) if shortcut else None)
    h = 0.02
    q = np.arange(0.0, step_t[-1] + 40.0, h)
    p, move = retime(pts, step_t, q, **kw)
    K = len(pts) - 1
    # Starts at points[0] (and holds it before step_t[0]).
    np.testing.assert_array_equal(
        p[q <= step_t[0]], np.broadcast_to(pts[0], p[q <= step_t[0]].shape)
    )
    # Every position on its move's segment, inside the bounding box of its two points.
    i, j = move[:, 0], move[:, 1]
    assert np.all((0 <= i) & (i <= j) & (j <= K))
    assert _dist_to_segment(p, pts[i], pts[j]).max() < 1e-9
    lo, hi = np.minimum(pts[i], pts[j]), np.maximum(pts[i], pts[j])
    assert np.all((p >= lo - 1e-9) & (p <= hi + 1e-9))
    # Progress along the kept polyline never goes back.
    kept = _kept(pts, step_t, **kw)
    assert kept[0] == 0 and kept[-1] == K
    s = _arc(pts, kept, p, move)
    assert np.all(np.diff(s) >= -1e-9)
    # FD speed: below the profile's speed or the route's own pace (module notes).
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / h
    assert v.max() <= max(speed, PACE) + 1e-6
    # Ends at rest on the last point; the move there is the wait (K, K).
    np.testing.assert_allclose(p[-1], pts[-1], atol=1e-12)
    assert move[-1].tolist() == [K, K]
    # Stops: never past a stop of MIN_STOP+ steps before the route leaves it, and there.
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[kept], axis=0), axis=1))])
    for k, w in _wait_runs(pts):
        if w - k < MIN_STOP or w == K:
            continue
        # It may arrive after the route left and go on at once (at rest for an instant
        # only): the nearest sample is within h of it, flown at most at the speed of the
        # profile's last 0.05 m arc cell.
        gap = np.linalg.norm(p - pts[k], axis=1).min()
        assert gap <= h * math.sqrt(2.0 * accel * 0.05) + 1e-9, f"never at the stop {pts[k]}"
        if k in kept:
            stop_s = cum[kept.index(k)]
            assert np.all(s[q < step_t[w] - 1e-9] <= stop_s + 1e-9)


@settings(max_examples=40)
@given(
    pts=routes(stops_only=True),
    speed=st.floats(0.5, PACE),
    accel=st.floats(1.0, 6.0),
)
def test_tangential_acceleration_is_bounded_where_the_envelope_does_not_bind(pts, speed, accel):
    step_t = _steps(pts)
    # The profile is piecewise linear in time on a 0.05 m arc grid; from rest its first
    # cells take up to 0.3 / sqrt(accel) s, so finer FD steps see its kinks (at h = 0.1 s
    # up to twice accel). At h = 0.3 s it is within 15 % of accel (measured: 11 %).
    h = 0.3
    q = np.arange(0.0, step_t[-1] + 40.0, h)
    p, move = retime(pts, step_t, q, speed=speed, accel=accel)
    kept = _kept(pts, step_t, speed=speed, accel=accel)
    s = _arc(pts, kept, p, move)
    v = np.diff(s) / h
    assert v.max() <= speed + 1e-6
    a = np.diff(s, 2) / h**2
    assert np.abs(a).max() <= 1.15 * accel


@pytest.mark.xfail(
    strict=True,
    reason="retime exceeds its `speed` where the envelope binds: after a short wait the "
    "reference follows the route's pace (cell/step), faster than `speed`",
)
def test_reference_speed_is_below_speed_after_a_short_wait():
    # Minimal case: move, wait one step, then a straight run; pace 2 m/s, speed 1.9.
    pts = _route((0, 0), "E." + "E" * 12, size=16)
    q = np.arange(0.0, 12.0, 0.01)
    p, _ = retime(pts, _steps(pts), q, speed=1.9, accel=3.0)
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / 0.01
    assert v.max() <= 1.9 + 1e-6  # measured: 2.0 around t = 2 s
