"""Tests for filmplan.spline: known answers for the piecewise polynomial type."""

from __future__ import annotations

import numpy as np
import pytest

from filmplan.spline import PiecewisePolynomial


def _cubic_pp() -> PiecewisePolynomial:
    # One piece on [1, 3]: f(t) = (t - 1)^3 in dim 0, 2 - (t - 1) in dim 1.
    coeffs = np.zeros((1, 2, 4))
    coeffs[0, 0, 3] = 1.0
    coeffs[0, 1, :2] = [2.0, -1.0]
    return PiecewisePolynomial(breaks=[1.0, 3.0], coeffs=coeffs)


def test_properties_and_read_only():
    pp = _cubic_pp()
    assert (pp.pieces, pp.dims, pp.degree) == (1, 2, 3)
    assert (pp.t0, pp.t1, pp.duration) == (1.0, 3.0, 2.0)
    assert not pp.breaks.flags.writeable and not pp.coeffs.flags.writeable
    with pytest.raises(ValueError):
        pp.coeffs[0, 0, 0] = 1.0


def test_linear_exact_at_knots_and_midpoints():
    times = [0.0, 1.0, 3.0]
    points = [[0.0, 1.0, -2.0], [2.0, 1.0, 0.0], [4.0, -1.0, 4.0]]
    pp = PiecewisePolynomial.linear(times, points)
    assert (pp.pieces, pp.dims, pp.degree) == (2, 3, 1)
    np.testing.assert_array_equal(pp.sample(times), points)
    np.testing.assert_array_equal(pp(0.5), [1.0, 1.0, -1.0])
    np.testing.assert_array_equal(pp(2.0), [3.0, 0.0, 2.0])
    assert pp.continuity_error(0) == 0.0
    np.testing.assert_array_equal(pp.derivative()(2.0), [1.0, -1.0, 2.0])


def test_output_shapes():
    pp = _cubic_pp()
    assert pp(2.0).shape == (2,)
    assert pp(np.array([1.0, 2.0, 3.0])).shape == (3, 2)
    assert pp(np.ones((4, 5))).shape == (4, 5, 2)
    assert pp.sample(2.0).shape == (1, 2)
    assert pp.sample([]).shape == (0, 2)


def test_derivative_of_cubic_is_3t2():
    pp = _cubic_pp()
    d = pp.derivative()
    assert d.degree == 2
    np.testing.assert_array_equal(d.coeffs[0, 0], [0.0, 0.0, 3.0])
    t = np.linspace(1.0, 3.0, 11)
    np.testing.assert_allclose(d.sample(t)[:, 0], 3.0 * (t - 1.0) ** 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.sample(t)[:, 1], -1.0)
    np.testing.assert_array_equal(pp.derivative(3).coeffs[0, :, 0], [6.0, 0.0])
    # Degree never drops below 0; past the degree the derivative is zero.
    d5 = pp.derivative(5)
    assert d5.degree == 0 and not np.any(d5.coeffs)
    assert pp.derivative(0) is pp


def test_clamping_outside_range():
    pp = _cubic_pp()
    np.testing.assert_array_equal(pp(-10.0), pp(1.0))
    np.testing.assert_array_equal(pp(99.0), [8.0, 0.0])
    np.testing.assert_array_equal(pp.sample([0.0, 5.0]), [[0.0, 2.0], [8.0, 0.0]])
    # The derivative is held at its end value too.
    np.testing.assert_array_equal(pp.derivative()(99.0), [12.0, -1.0])


def test_break_belongs_to_the_piece_it_starts():
    c = np.array([[[0.0]], [[1.0]]])  # piecewise constant 0 then 1
    pp = PiecewisePolynomial(breaks=[0.0, 1.0, 2.0], coeffs=c)
    np.testing.assert_array_equal(pp.sample([0.0, 0.999, 1.0, 2.0]).ravel(), [0, 0, 1, 1])
    assert pp.continuity_error(0) == 1.0


def test_hermite_cubic_is_c1_and_matches_data():
    rng = np.random.default_rng(0)
    times = np.array([0.0, 0.7, 1.5, 3.0, 3.2])
    points = rng.normal(size=(5, 3))
    vel = rng.normal(size=(5, 3))
    pp = PiecewisePolynomial.hermite(times, points, vel)
    assert pp.degree == 3 and pp.pieces == 4
    assert pp.continuity_error(0) < 1e-9
    assert pp.continuity_error(1) < 1e-9
    assert pp.continuity_error(2) > 1e-3  # generic data: not C2
    np.testing.assert_allclose(pp.sample(times), points, atol=1e-12)
    np.testing.assert_allclose(pp.derivative().sample(times), vel, atol=1e-9)


def test_hermite_smoothstep_known_answer():
    pp = PiecewisePolynomial.hermite([0.0, 2.0], [[0.0], [1.0]], [[0.0], [0.0]])
    # f(t) = 3 (t/2)^2 - 2 (t/2)^3
    np.testing.assert_allclose(pp.coeffs[0, 0], [0.0, 0.0, 0.75, -0.25])
    np.testing.assert_allclose(pp(1.0), [0.5])


def test_hermite_quintic_is_c2_and_matches_data():
    rng = np.random.default_rng(1)
    times = np.array([0.0, 0.5, 2.0, 2.25])
    points, vel, acc = rng.normal(size=(3, 4, 2))
    pp = PiecewisePolynomial.hermite(times, points, vel, acc)
    assert pp.degree == 5
    for order in (0, 1, 2):
        assert pp.continuity_error(order) < 1e-9
    assert pp.continuity_error(3) > 1e-3
    np.testing.assert_allclose(pp.sample(times), points, atol=1e-12)
    np.testing.assert_allclose(pp.derivative().sample(times), vel, atol=1e-9)
    np.testing.assert_allclose(pp.derivative(2).sample(times), acc, atol=1e-9)


def test_hermite_quintic_reproduces_a_quintic():
    # Hermite data taken from one quintic: the interpolant is that quintic.
    c = np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.05])
    f = np.polynomial.Polynomial(c)
    times = np.array([0.0, 1.3, 2.0])
    pp = PiecewisePolynomial.hermite(
        times, f(times)[:, None], f.deriv()(times)[:, None], f.deriv(2)(times)[:, None]
    )
    np.testing.assert_allclose(pp.coeffs[0, 0], c, atol=1e-12)
    t = np.linspace(0, 2, 17)
    np.testing.assert_allclose(pp.sample(t)[:, 0], f(t), atol=1e-12)


def test_with_degree_pads_and_keeps_values():
    pp = _cubic_pp()
    p7 = pp.with_degree(7)
    assert p7.degree == 7
    np.testing.assert_array_equal(p7.coeffs[..., 4:], 0.0)
    t = np.linspace(0, 4, 9)
    np.testing.assert_array_equal(p7.sample(t), pp.sample(t))
    assert pp.with_degree(3) is pp
    with pytest.raises(ValueError, match="n must be an integer >= degree 3"):
        pp.with_degree(2)


def test_shifted():
    pp = _cubic_pp()
    s = pp.shifted(-1.0)
    assert (s.t0, s.t1) == (0.0, 2.0)
    np.testing.assert_array_equal(s(1.0), pp(2.0))


def test_concatenate():
    a = PiecewisePolynomial.linear([0.0, 1.0], [[0.0], [1.0]])
    b = PiecewisePolynomial.hermite([1.0, 2.0, 4.0], [[1.0], [0.0], [2.0]], [[1.0], [0], [0]])
    ab = a.concatenate(b)
    assert (ab.pieces, ab.degree, ab.t0, ab.t1) == (3, 3, 0.0, 4.0)
    np.testing.assert_array_equal(ab.breaks, [0.0, 1.0, 2.0, 4.0])
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(ab.sample(t[t < 1]), a.sample(t[t < 1]))
    np.testing.assert_allclose(ab.sample(t[t >= 1]), b.sample(t[t >= 1]))
    assert ab.continuity_error(1) < 1e-12  # a's slope 1 meets b's start velocity 1
    with pytest.raises(ValueError, match="other must start at t1 = 1.0 s, got t0 = 2.0 s"):
        a.concatenate(b.shifted(1.0))
    with pytest.raises(ValueError, match="dims differ: 1 and 2"):
        a.concatenate(PiecewisePolynomial.linear([1.0, 2.0], [[0, 0], [1, 1]]))


def test_equality_and_hash():
    a, b = _cubic_pp(), _cubic_pp()
    assert a == b and hash(a) == hash(b)
    assert a != a.shifted(1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"breaks": [0.0], "coeffs": np.zeros((0, 1, 1))}, "breaks must be a 1D array"),
        ({"breaks": [0.0, 1.0], "coeffs": np.zeros((2, 1, 1))}, r"coeffs must have shape \(P, D"),
        ({"breaks": [0.0, 1.0], "coeffs": np.zeros((1, 1))}, r"coeffs must have shape \(P, D"),
        ({"breaks": [0.0, 1.0, 1.0], "coeffs": np.zeros((2, 1, 1))}, "strictly increasing"),
        ({"breaks": [0.0, np.nan], "coeffs": np.zeros((1, 1, 1))}, "breaks must be finite"),
        ({"breaks": [0.0, 1.0], "coeffs": np.full((1, 1, 1), np.inf)}, "coeffs must be finite"),
    ],
)
def test_constructor_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PiecewisePolynomial(**kwargs)


def test_interpolation_validation():
    with pytest.raises(ValueError, match="times must be strictly increasing"):
        PiecewisePolynomial.linear([0.0, 1.0, 0.5], [[0.0], [1.0], [2.0]])
    with pytest.raises(ValueError, match=r"points must have shape \(K, D\) = \(2, D\)"):
        PiecewisePolynomial.linear([0.0, 1.0], [[0.0], [1.0], [2.0]])
    with pytest.raises(ValueError, match=r"velocities must have shape \(K, D\)"):
        PiecewisePolynomial.hermite([0.0, 1.0], [[0.0], [1.0]], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"velocities must have shape \(2, 1\)"):
        PiecewisePolynomial.hermite([0.0, 1.0], [[0.0], [1.0]], [[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match=r"accelerations must have shape \(2, 1\)"):
        PiecewisePolynomial.hermite([0, 1], [[0.0], [1.0]], [[0], [0]], [[0, 0], [0, 0]])
    with pytest.raises(ValueError, match="order must be a non-negative integer"):
        _cubic_pp().derivative(-1)
    with pytest.raises(ValueError, match="evaluation times must be finite"):
        _cubic_pp()(np.nan)


# ----------------------------------------------------------------- window
def _random_quintic(seed: int = 4) -> PiecewisePolynomial:
    rng = np.random.default_rng(seed)
    times = np.array([0.0, 0.5, 1.25, 2.0, 3.0])
    p, v, a = rng.normal(size=(3, 5, 3))
    return PiecewisePolynomial.hermite(times, p, v, a)


@pytest.mark.parametrize(
    ("t0", "t1", "pieces"),
    [
        (0.0, 3.0, 4),  # the whole
        (0.5, 2.0, 2),  # on breaks
        (0.7, 2.6, 3),  # cut inside the first and the last piece
        (0.2, 0.4, 1),  # inside one piece
        (1.25, 1.3, 1),  # starts on a break, ends inside
        (2.9, 3.0, 1),
    ],
)
def test_window_equals_the_original_with_derivatives(t0, t1, pieces):
    pp = _random_quintic()
    w = pp.window(t0, t1)
    assert (w.t0, w.t1, w.pieces, w.dims, w.degree) == (t0, t1, pieces, 3, 5)
    t = np.linspace(t0, t1, 101)
    for order in range(6):
        # Past C2 the derivatives jump at breaks: at its end the window has the left
        # limit, the original the next piece's value.
        tt = t if order <= 2 else t[:-1]
        np.testing.assert_allclose(
            w.derivative(order)(tt), pp.derivative(order)(tt), rtol=1e-9, atol=1e-9
        )
    for order in range(3):  # C2 stays C2
        assert w.continuity_error(order) < 1e-9
    np.testing.assert_array_equal(w.breaks[1:-1], pp.breaks[(pp.breaks > t0) & (pp.breaks < t1)])


def test_window_of_the_whole_is_the_same_polynomial():
    pp = _random_quintic()
    assert pp.window(pp.t0, pp.t1) == pp


def test_window_cut_inside_a_piece_is_a_taylor_shift():
    # f(t) = 1 + 2 t + 3 t^2 + 4 t^3 on [0, 2]; about t = 0.5 its Taylor coefficients are
    # f(0.5) = 3.25, f'(0.5) = 8, f''(0.5) / 2 = 9, f'''(0.5) / 6 = 4.
    pp = PiecewisePolynomial(breaks=[0.0, 2.0], coeffs=[[[1.0, 2.0, 3.0, 4.0]]])
    w = pp.window(0.5, 1.5)
    np.testing.assert_allclose(w.coeffs[0, 0], [3.25, 8.0, 9.0, 4.0], atol=1e-12)
    np.testing.assert_array_equal(w.breaks, [0.5, 1.5])
    # The docstring example.
    lin = PiecewisePolynomial.linear([0.0, 2.0], [[0.0], [4.0]])
    assert lin.window(0.5, 1.5)(1.0).tolist() == [2.0]
    # Only the first piece is re-expanded; later pieces keep their coefficients.
    pp = _random_quintic()
    w = pp.window(0.7, 2.6)
    np.testing.assert_array_equal(w.coeffs[1:], pp.coeffs[2:4])


def test_window_tolerates_rounding_at_the_ends():
    pp = _random_quintic()
    w = pp.window(-1e-10, 3.0 + 1e-10)
    assert w.pieces == 4
    np.testing.assert_allclose(w(np.linspace(0, 3, 31)), pp(np.linspace(0, 3, 31)), atol=1e-9)
    # A window starting a hair before a break uses the next piece as it is.
    w = pp.window(0.5 - 1e-10, 1.0)
    assert w.pieces == 1
    np.testing.assert_allclose(w(0.75), pp(0.75), atol=1e-9)


@pytest.mark.parametrize(
    ("t0", "t1"),
    [(1.0, 1.0), (2.0, 1.0), (-0.1, 1.0), (1.0, 3.1), (-2.0, -1.0), (4.0, 5.0)],
)
def test_window_rejects_empty_or_outside_intervals(t0, t1):
    pp = _random_quintic()
    match = rf"^window \[{t0}, {t1}\] must be a non-empty part of \[0.0, 3.0\]$"
    with pytest.raises(ValueError, match=match):
        pp.window(t0, t1)


def test_window_shorter_than_the_tolerance_next_to_a_break():
    pp = _random_quintic()
    w = pp.window(0.5 - 2e-10, 0.5 - 1e-10)  # non-empty, inside piece 0
    np.testing.assert_allclose(w(0.5 - 1.5e-10), pp(0.5 - 1.5e-10), atol=1e-9)
