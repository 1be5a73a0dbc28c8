"""Tests of the tracking QP (filmplan.smooth.track): the B-spline algebra against scipy,
QPs with analytic optima, the constraints it promises, and its warm-started workspace.

Tolerances: OSQP runs with ``eps_abs = eps_rel = 1e-3`` and polishing. A polished
solution is exact to ~1e-9; an unpolished one meets every row only to
``eps_abs + eps_rel * max|A x|`` (~1e-2 with positions of a few metres), and that
includes the start-state equalities (see ``test_start_state_end_at_rest_and_continuity``).
The known answers below ask 1e-3, bounds at samples 1e-2, comparisons of two solves 1e-2 m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import BSpline

from filmplan.smooth.track import (
    VERTICAL,
    FlightBounds,
    TrackingWorkspace,
    bspline_matrix,
    control_to_spline,
    jerk_matrix,
    sample_matrix,
    sample_points,
    track_reference,
)

P, S, DT, T0 = 6, 3, 0.5, 1.0
BOUNDS = dict(altitude=(1.0, 5.0), max_speed=2.0, max_accel=3.0, max_yaw_rate=3.0)


def _scipy(ctrl: np.ndarray, t0: float, dt: float, k: int) -> list[BSpline]:
    """scipy's uniform B-splines with the knots ``control_to_spline`` promises."""
    n = ctrl.shape[1]
    knots = t0 + dt * (np.arange(n + k + 1) - k)
    return [BSpline(knots, c, k) for c in ctrl]


def _sample_times(t0: float = T0, pieces: int = P, samples: int = S) -> np.ndarray:
    return t0 + DT * (np.arange(pieces)[:, None] + sample_points(samples)[None, :])


def _open_boxes(lo: float = -50.0, hi: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    return np.full((P, S, 2), lo), np.full((P, S, 2), hi)


def _at_rest(x, y, z, yaw=0.0) -> np.ndarray:
    start = np.zeros((3, 4))
    start[0] = [x, y, z, yaw]
    return start


def _solve(ref, lo, hi, start, **kw):
    """``track_reference`` with ``BOUNDS``, any of whose fields ``kw`` may replace."""
    fields = {k: kw.pop(k) for k in list(kw) if k in BOUNDS}
    bounds = FlightBounds(**{**BOUNDS, **fields})
    return track_reference(T0, DT, ref, lo, hi, start, bounds=bounds, **kw)


def _dense(spline, n: int = 1201) -> np.ndarray:
    return np.linspace(spline.t0, spline.t1, n)


# --------------------------------------------------------------------- B-spline algebra
@pytest.mark.parametrize("k", [3, 5, 7])
def test_bspline_matrix_partition_of_unity_and_scipy(k):
    M = bspline_matrix(k)
    assert M.shape == (k + 1, k + 1)
    s = np.linspace(0.0, 1.0, 41)
    values = (s[:, None] ** np.arange(k + 1)) @ M  # (s, control point)
    np.testing.assert_allclose(values.sum(axis=1), 1.0, atol=1e-12)
    assert values.min() >= -1e-12
    # Column j is the basis function of control point j on the piece [0, 1].
    for j in range(k + 1):
        element = BSpline.basis_element(np.arange(j - k, j + 2, dtype=float), extrapolate=False)
        np.testing.assert_allclose(values[:, j], np.nan_to_num(element(s)), atol=1e-12)


@pytest.mark.parametrize(("k", "t0", "dt"), [(5, 1.0, 0.5), (3, -2.0, 0.25), (7, 0.0, 1.5)])
def test_control_to_spline_equals_scipy(k, t0, dt):
    rng = np.random.default_rng(k)
    pieces = 5
    ctrl = rng.normal(size=(3, pieces + k))
    pp = control_to_spline(ctrl, t0, dt, k)
    assert (pp.pieces, pp.dims, pp.degree) == (pieces, 3, k)
    np.testing.assert_allclose(pp.breaks, t0 + dt * np.arange(pieces + 1), atol=1e-12)
    t = np.linspace(t0, t0 + pieces * dt, 257)
    for d, b in enumerate(_scipy(ctrl, t0, dt, k)):
        for m in range(k):
            scale = dt**-m
            got = pp.derivative(m)(t)[:, d]
            np.testing.assert_allclose(got, b.derivative(m)(t), atol=1e-9 * max(1.0, scale))
    # Uniform B-splines are C^(k-1).
    for order in range(k):
        assert pp.continuity_error(order) < 1e-8 * dt**-order


def test_jerk_matrix_is_the_exact_integral_of_squared_jerk():
    rng = np.random.default_rng(2)
    k, pieces, dt, t0 = 5, 7, 0.4, 3.0
    J = jerk_matrix(pieces, k, dt)
    assert J.shape == (pieces + k, pieces + k)
    np.testing.assert_allclose(J, J.T, atol=1e-12)
    assert np.linalg.eigvalsh(J).min() > -1e-6 * np.abs(J).max()  # PSD
    # Null space: constants, lines and parabolas have no jerk.
    n = np.arange(pieces + k, dtype=float)
    for poly in (np.ones_like(n), n, n**2):
        assert abs(poly @ J @ poly) < 1e-6 * np.abs(J).max() * poly @ poly
    # Gauss-Legendre per piece is exact for the degree-4 squared jerk; a dense trapezoid
    # agrees with it too.
    gx, gw = np.polynomial.legendre.leggauss(5)
    for _ in range(3):
        c = rng.normal(size=pieces + k)
        jerk = _scipy(c[None], t0, dt, k)[0].derivative(3)
        exact = sum(
            0.5 * dt * np.sum(gw * jerk(t0 + dt * (p + 0.5 * (gx + 1.0))) ** 2)
            for p in range(pieces)
        )
        assert c @ J @ c == pytest.approx(exact, rel=1e-10)
        t = np.linspace(t0, t0 + pieces * dt, 200_001)
        assert c @ J @ c == pytest.approx(np.trapezoid(jerk(t) ** 2, t), rel=1e-6)


@pytest.mark.parametrize("m", [0, 1, 2, 3])
def test_sample_matrix_evaluates_the_spline_at_the_samples(m):
    rng = np.random.default_rng(m)
    k, pieces, samples = 5, 4, 3
    ctrl = rng.normal(size=(1, pieces + k))
    A = sample_matrix(pieces, k, samples, DT, m)
    assert A.shape == (pieces * samples, pieces + k)
    ts = _sample_times(T0, pieces, samples).ravel()
    want = control_to_spline(ctrl, T0, DT, k).derivative(m)(ts)[:, 0]
    np.testing.assert_allclose(A @ ctrl[0], want, atol=1e-9 * DT**-m)
    np.testing.assert_allclose(A @ ctrl[0], _scipy(ctrl, T0, DT, k)[0].derivative(m)(ts))


def test_sample_points_are_the_piece_starts_and_fractions():
    np.testing.assert_array_equal(sample_points(3), [0.0, 1.0 / 3.0, 2.0 / 3.0])
    assert sample_points(1).tolist() == [0.0]


# --------------------------------------------------------------------- analytic optima
def test_half_plane_holds_the_flight_on_its_line():
    # Reference y = 0, half-plane y >= 1 at every sample, at rest on y = 1: y(t) = 1 is
    # feasible with no jerk and every sample as close as it may be, so it is the optimum.
    ref = np.zeros((P, S, 4))
    ref[..., 2] = 3.0
    hp = np.zeros((P, S, 2, 3))
    hp[..., 0, :] = [0.0, 1.0, 1.0]
    res = _solve(ref, *_open_boxes(), _at_rest(0.0, 1.0, 3.0), halfplanes=hp)
    assert res.status == "solved" and res.iterations > 0
    t = _dense(res.spline)
    xyzw = res.spline(t)
    np.testing.assert_allclose(xyzw[:, 1], 1.0, atol=1e-3)
    np.testing.assert_allclose(
        xyzw[:, [0, 2, 3]], np.broadcast_to([0.0, 3.0, 0.0], (t.size, 3)), atol=1e-3
    )
    assert (res.spline.t0, res.spline.t1) == (T0, pytest.approx(T0 + P * DT))


def test_reference_outside_the_box_stays_on_its_edge():
    ref = np.zeros((P, S, 4))
    ref[..., 0] = 5.0  # beyond the box x <= 2
    ref[..., 2] = 3.0
    lo, hi = _open_boxes()
    lo[..., 0], hi[..., 0] = 0.0, 2.0
    res = _solve(ref, lo, hi, _at_rest(2.0, 0.0, 3.0))
    assert res.status == "solved"
    x = res.spline(_dense(res.spline))[:, 0]
    np.testing.assert_allclose(x, 2.0, atol=1e-3)


def test_hover_reference_gives_a_constant_spline():
    state = np.array([1.5, 2.5, 3.0, 0.7])
    ref = np.broadcast_to(state, (P, S, 4)).copy()
    res = _solve(ref, *_open_boxes(), _at_rest(*state))
    assert res.status == "solved"
    sp = res.spline
    np.testing.assert_allclose(sp(_dense(sp)), np.broadcast_to(state, (1201, 4)), atol=1e-3)
    assert np.abs(sp.coeffs[..., 1:]).max() < 1e-3  # no motion in any piece


# --------------------------------------------------------------------- constraints
def _demanding():
    """A reference far away, above the altitude band and turning fast, from a moving
    start: the speed, acceleration, altitude and yaw-rate bounds all bind."""
    ref = np.zeros((P, S, 4))
    ref[..., 0], ref[..., 1], ref[..., 2], ref[..., 3] = 8.0, -3.0, 9.0, 4.0
    start = np.zeros((3, 4))
    start[0] = [0.0, 0.0, 3.0, 0.0]
    start[1] = [0.5, 0.5, 0.2, 0.3]
    start[2] = [0.3, 0.2, 0.1, 0.0]
    return ref, start


def test_start_state_end_at_rest_and_continuity():
    ref, start = _demanding()
    res = _solve(ref, *_open_boxes(), start, max_yaw_rate=1.0)
    assert res.status == "solved"
    sp = res.spline
    assert (sp.pieces, sp.dims, sp.degree) == (P, 4, 5)
    # Equalities hold only to OSQP's tolerance when polishing fails (measured here:
    # 1.8e-6 m/s); the stage tests show what that does to continuity across re-plans.
    for m in range(3):
        np.testing.assert_allclose(sp.derivative(m)(T0), start[m], atol=1e-4)
        if m:
            np.testing.assert_allclose(sp.derivative(m)(sp.t1), 0.0, atol=1e-4)
    for order in range(5):  # C2 promised; a uniform quintic B-spline is C4
        assert sp.continuity_error(order) < 1e-6 * DT**-order


def test_bounds_hold_at_samples_and_nearly_between():
    ref, start = _demanding()
    lo, hi = _open_boxes()
    lo[..., 0], hi[..., 0] = -1.0, 3.0  # the box binds too
    res = _solve(ref, lo, hi, start, max_yaw_rate=1.0, altitude=(1.0, 3.5))
    assert res.status == "solved"
    sp = res.spline
    ts = _sample_times().ravel()
    tol = 1e-2  # OSQP: eps_abs + eps_rel * max|A x| (module notes); measured 0.4 %
    p, v, a = (sp.derivative(m)(ts) for m in range(3))
    vmax, amax = BOUNDS["max_speed"], BOUNDS["max_accel"]
    assert np.linalg.norm(v[:, :3], axis=1).max() <= vmax * (1 + tol)
    assert np.linalg.norm(a[:, :3], axis=1).max() <= amax * (1 + tol)
    assert np.abs(v[:, 2]).max() <= VERTICAL * vmax * (1 + tol)
    assert np.abs(v[:, 3]).max() <= 1.0 * (1 + tol)  # yaw rate
    assert np.all((p[:, 2] >= 1.0 - tol) & (p[:, 2] <= 3.5 + tol))
    assert np.all((p[:, 0] >= -1.0 - tol) & (p[:, 0] <= 3.0 + tol))
    # The bounds bind: the problem is not trivially inside them.
    assert np.linalg.norm(v[:, :3], axis=1).max() > 0.95 * vmax
    assert np.linalg.norm(a[:, :3], axis=1).max() > 0.95 * amax
    assert np.abs(v[:, 3]).max() > 0.99 and p[:, 0].max() > 3.0 - tol and p[:, 2].max() > 3.5 - tol
    # Between samples only approximately (module notes: no convex-hull bounds); the
    # stage leaves a margin and checks densely. Measured here: 2 % speed, 7 % accel.
    t = _dense(sp, 4001)
    assert np.linalg.norm(sp.derivative(1)(t)[:, :3], axis=1).max() <= 1.05 * vmax
    assert np.linalg.norm(sp.derivative(2)(t)[:, :3], axis=1).max() <= 1.12 * amax
    z = sp(t)[:, 2]
    assert z.min() >= 1.0 - 0.05 and z.max() <= 3.5 + 0.05


def test_infeasible_start_gives_no_spline():
    # Moving at 5 m/s with a speed bound of 2: the start violates the sampled bound.
    ref, _ = _demanding()
    start = _at_rest(0.0, 0.0, 3.0)
    start[1, 0] = 5.0
    res = _solve(ref, *_open_boxes(), start)
    assert res.spline is None
    assert "infeasible" in res.status


# --------------------------------------------------------------------- workspace
def _moving():
    ts = _sample_times()
    ref = np.zeros((P, S, 4))
    ref[..., 0] = np.minimum(1.5 * (ts - T0), 3.0)
    ref[..., 2] = 3.0
    return ref


def _halfplanes(b: float, ny: float = 1.0) -> np.ndarray:
    """``n . p >= b`` with ``n = (sqrt(1 - ny^2), ny)`` on pieces 2-4, and ``y <= 2`` in
    the second slot on pieces 3-4."""
    hp = np.zeros((P, S, 2, 3))
    hp[2:5, :, 0] = [math.sqrt(1.0 - ny * ny), ny, b]
    hp[3:5, :, 1] = [0.0, -1.0, -2.0]
    return hp


def test_warm_start_same_problem_same_solution_fewer_iterations():
    ref, start = _demanding()
    ws = TrackingWorkspace()
    first = _solve(ref, *_open_boxes(), start, workspace=ws)
    assert first.status == "solved" and ws.x is not None and ws.t0 == T0
    solver = ws.solver
    again = _solve(ref, *_open_boxes(), start, workspace=ws)
    assert again.status == "solved"
    assert ws.solver is solver  # updated in place, not set up again
    assert again.iterations <= first.iterations
    t = _dense(first.spline)
    np.testing.assert_allclose(again.spline(t), first.spline(t), atol=1e-2)


def test_changed_half_planes_through_a_workspace_equal_a_fresh_solve():
    ref, start = _moving(), _at_rest(0.0, 0.0, 3.0)
    ts = _sample_times()
    for first in (None, _halfplanes(0.4)):
        ws = TrackingWorkspace()
        assert _solve(ref, *_open_boxes(), start, workspace=ws, halfplanes=first).status == "solved"
        for hp in (_halfplanes(0.4), _halfplanes(0.6, 0.8), None, _halfplanes(0.2)):
            reused = _solve(ref, *_open_boxes(), start, workspace=ws, halfplanes=hp)
            fresh = _solve(ref, *_open_boxes(), start, halfplanes=hp)
            assert reused.status == fresh.status == "solved"
            t = _dense(fresh.spline)
            np.testing.assert_allclose(reused.spline(t), fresh.spline(t), atol=1e-2)
            if hp is not None:
                xy = reused.spline(ts.ravel())[:, :2].reshape(P, S, 2)
                used = np.any(hp[..., :2] != 0, axis=-1)  # (P, S, slots)
                lhs = np.einsum("psc,pskc->psk", xy, hp[..., :2])
                assert np.all(lhs[used] >= hp[..., 2][used] - 2e-3)
                # The first half-plane binds (the reference is at y = 0).
                assert np.min(lhs[..., 0][used[..., 0]] - hp[..., 0, 2][used[..., 0]]) < 0.05


def test_workspace_is_rebuilt_when_the_pattern_changes():
    ws = TrackingWorkspace()
    ref = _moving()
    _solve(ref, *_open_boxes(), _at_rest(0.0, 0.0, 3.0), workspace=ws)
    key = ws.key
    res = _solve(ref, *_open_boxes(), _at_rest(0.0, 0.0, 3.0), workspace=ws, track_weight=50.0)
    assert res.status == "solved" and ws.key != key
    fresh = _solve(ref, *_open_boxes(), _at_rest(0.0, 0.0, 3.0), track_weight=50.0)
    t = _dense(fresh.spline)
    np.testing.assert_allclose(res.spline(t), fresh.spline(t), atol=1e-2)


def test_failed_solve_clears_the_warm_start():
    ws = TrackingWorkspace()
    ref, start = _demanding()
    assert _solve(ref, *_open_boxes(), start, workspace=ws).status == "solved"
    bad = start.copy()
    bad[1, 0] = 5.0
    assert _solve(ref, *_open_boxes(), bad, workspace=ws).spline is None
    assert ws.x is None
    # The workspace still works afterwards, and agrees with a fresh solve.
    again = _solve(ref, *_open_boxes(), start, workspace=ws)
    fresh = _solve(ref, *_open_boxes(), start)
    t = _dense(fresh.spline)
    np.testing.assert_allclose(again.spline(t), fresh.spline(t), atol=1e-2)
