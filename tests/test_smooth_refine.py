"""Tests of the casadi/Ipopt refinement (filmplan.smooth.refine).

The case: a drone flies east along y = 1.5 and another drone hovers just off that line
at (3.0, 1.55). Half-planes linearised at the reference (what the tracking QP gets, see
``FlightStage._halfplanes``) point backwards before the other drone and forwards after
it, so the QP cannot pass: it is infeasible. The exact separation constraint lets the
refinement fly round it.
"""

from __future__ import annotations

import numpy as np
import pytest

from filmplan.smooth.refine import Clearance, refine
from filmplan.smooth.track import FlightBounds, sample_points, track_reference

P, S, DT, T0 = 8, 3, 0.5, 0.0
RADIUS, MARGIN = 0.25, 0.05
NEED = 2 * RADIUS + MARGIN  # centre distance the separation asks for [m]
OTHER = np.array([3.0, 1.55])
BOUNDS = FlightBounds(altitude=(2.0, 6.0), max_speed=2.0, max_accel=3.0, max_yaw_rate=3.0)
KW = dict(
    bounds=BOUNDS,
    sep_margin=MARGIN,
    near=1.0,
    track_weight=2000.0,
)


def _times() -> np.ndarray:
    return T0 + DT * (np.arange(P)[:, None] + sample_points(S)[None, :])


def _case():
    ts = _times()
    ref = np.zeros((P, S, 4))
    ref[..., 0] = np.interp(ts, [0.0, 3.5], [0.5, 5.5])
    ref[..., 1] = 1.5
    ref[..., 2] = 3.0
    lo, hi = np.full((P, S, 2), 0.27), np.full((P, S, 2), 6.73)
    start = np.zeros((3, 4))
    start[0] = [0.5, 1.5, 3.0, 0.0]
    return ref, lo, hi, start


def _others():
    return dict(
        clear=Clearance(
            others_xy=np.broadcast_to(OTHER, (1, P, S, 2)).copy(),
            other_radii=np.array([RADIUS]),
            actors_xy=np.zeros((0, P, S, 2)),
            actor_radii=np.zeros(0),
            radius=RADIUS,
        )
    )


@pytest.fixture(scope="module")
def refined():
    ref, lo, hi, start = _case()
    return refine(T0, DT, ref, lo, hi, start, **_others(), **KW)


def test_linearised_half_planes_are_conservative_here():
    ref, lo, hi, start = _case()
    rel = ref[..., :2] - OTHER
    dist = np.linalg.norm(rel, axis=-1)
    n = rel / dist[..., None]
    near = dist - NEED < 1.0
    hp = np.zeros((P, S, 2, 3))
    hp[..., 0, 0] = np.where(near, n[..., 0], 0.0)
    hp[..., 0, 1] = np.where(near, n[..., 1], 0.0)
    hp[..., 0, 2] = np.where(near, np.einsum("psc,c->ps", n, OTHER) + NEED, 0.0)
    kw = {k: KW[k] for k in ("bounds", "track_weight")}
    res = track_reference(T0, DT, ref, lo, hi, start, halfplanes=hp, **kw)
    assert res.spline is None and "infeasible" in res.status


def test_refinement_keeps_the_exact_separation_at_the_samples(refined):
    assert refined is not None
    ts = _times().ravel()
    p = refined(ts)
    gap = np.linalg.norm(p[:, :2] - OTHER, axis=1)
    assert gap.min() >= NEED - 1e-6
    assert gap.min() <= NEED + 0.05  # it flies close: the constraint is active
    # It did get past the other drone.
    assert refined(refined.t1)[0] > OTHER[0] + 1.0


def test_refinement_constraints_hold_at_the_samples(refined):
    ref, lo, hi, start = _case()
    sp = refined
    assert (sp.t0, sp.t1, sp.pieces, sp.dims, sp.degree) == (T0, T0 + P * DT, P, 4, 5)
    for m in range(3):
        np.testing.assert_allclose(sp.derivative(m)(T0), start[m], atol=1e-6)
    for order in range(5):  # a uniform quintic B-spline
        assert sp.continuity_error(order) < 1e-6 * DT**-order
    ts = _times().ravel()
    p, v, a = (sp.derivative(m)(ts) for m in range(3))
    tol = 1e-6
    assert np.linalg.norm(v[:, :3], axis=1).max() <= BOUNDS.max_speed + tol
    assert np.linalg.norm(a[:, :3], axis=1).max() <= BOUNDS.max_accel + tol
    assert np.abs(v[:, 3]).max() <= BOUNDS.max_yaw_rate + tol
    assert np.all((p[:, 2] >= 2.0 - tol) & (p[:, 2] <= 6.0 + tol))
    flat_lo, flat_hi = lo.reshape(-1, 2), hi.reshape(-1, 2)
    assert np.all((p[:, :2] >= flat_lo - tol) & (p[:, :2] <= flat_hi + tol))


def test_refinement_ends_at_rest(refined):
    np.testing.assert_allclose(refined.derivative(1)(refined.t1)[:3], 0.0, atol=1e-6)
    np.testing.assert_allclose(refined.derivative(2)(refined.t1)[:3], 0.0, atol=1e-6)


def test_refinement_without_others_tracks_the_reference():
    ref, lo, hi, start = _case()
    none = dict(
        clear=Clearance(
            others_xy=np.zeros((0, P, S, 2)),
            other_radii=np.zeros(0),
            actors_xy=np.zeros((0, P, S, 2)),
            actor_radii=np.zeros(0),
            radius=RADIUS,
        )
    )
    sp = refine(T0, DT, ref, lo, hi, start, **none, **KW)
    assert sp is not None
    p = sp(_times().ravel())
    assert np.abs(p[:, 1] - 1.5).max() < 1e-3  # straight along its line
    assert np.abs(p[:, 2] - 3.0).max() < 1e-3


def _start_with(**changes):
    ref, lo, hi, start = _case()
    if "speed" in changes:
        start[1, 0] = changes["speed"]
    if "z" in changes:
        start[0, 2] = changes["z"]
    if "box" in changes:
        hi[..., 0] = changes["box"]
    return ref, lo, hi, start


@pytest.mark.parametrize(
    "changes",
    [{"speed": 5.0}, {"z": 8.0}, {"box": 0.4}],
    ids=["too-fast-start", "start-above-the-band", "start-outside-its-box"],
)
def test_infeasible_cases_return_none_without_raising(changes):
    ref, lo, hi, start = _start_with(**changes)
    out = refine(T0, DT, ref, lo, hi, start, **_others(), **KW)
    assert out is None
