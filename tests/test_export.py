"""Tests for filmplan.export: the Crazyswarm trajectory CSV."""

from __future__ import annotations

import numpy as np
import pytest

from filmplan.errors import SceneError
from filmplan.export import CRAZYSWARM_HEADER, crazyswarm_csv, read_crazyswarm_csv
from filmplan.spline import PiecewisePolynomial

HEADER = (
    "Duration,"
    "x^0,x^1,x^2,x^3,x^4,x^5,x^6,x^7,"
    "y^0,y^1,y^2,y^3,y^4,y^5,y^6,y^7,"
    "z^0,z^1,z^2,z^3,z^4,z^5,z^6,z^7,"
    "yaw^0,yaw^1,yaw^2,yaw^3,yaw^4,yaw^5,yaw^6,yaw^7"
)


def _quintic(t0: float = 0.0) -> PiecewisePolynomial:
    rng = np.random.default_rng(7)
    times = t0 + np.array([0.0, 0.37, 1.1, 2.0])
    p, v, a = rng.normal(size=(3, 4, 4))
    return PiecewisePolynomial.hermite(times, p, v, a)


def test_header_exact(tmp_path):
    assert CRAZYSWARM_HEADER == HEADER
    f = crazyswarm_csv(_quintic(), tmp_path / "t.csv")
    lines = f.read_text().splitlines()
    assert lines[0] == HEADER
    assert len(lines) == 4
    assert all(len(ln.split(",")) == 33 for ln in lines[1:])


def test_known_row(tmp_path):
    pp = PiecewisePolynomial.linear([0.0, 2.0], [[0.0, 1.0, 1.5, 0.0], [2.0, 1.0, 1.5, 0.5]])
    row = crazyswarm_csv(pp, tmp_path / "t.csv").read_text().splitlines()[1].split(",")
    assert row[0] == "2"
    assert row[1:9] == ["0", "1"] + ["0"] * 6  # x = t
    assert row[9:17] == ["1"] + ["0"] * 7
    assert row[17:25] == ["1.5"] + ["0"] * 7
    assert row[25:33] == ["0", "0.25"] + ["0"] * 6


def test_round_trip_same_samples(tmp_path):
    pp = _quintic(t0=5.0)
    back = read_crazyswarm_csv(crazyswarm_csv(pp, tmp_path / "sub" / "t.csv"))
    assert (back.pieces, back.dims, back.degree, back.t0) == (3, 4, 7, 0.0)
    np.testing.assert_allclose(back.breaks, pp.breaks - 5.0, rtol=0, atol=1e-12)
    s = np.linspace(-0.5, pp.duration + 0.5, 301)
    np.testing.assert_allclose(back.sample(s), pp.sample(s + 5.0), rtol=0, atol=1e-12)
    # Full precision: the coefficients come back bit for bit.
    np.testing.assert_array_equal(back.coeffs, pp.with_degree(7).coeffs)


def test_degree_7_accepted_degree_8_rejected(tmp_path):
    c7 = np.zeros((1, 4, 8))
    c7[0, :, 7] = 1.0
    crazyswarm_csv(PiecewisePolynomial(breaks=[0, 1], coeffs=c7), tmp_path / "ok.csv")
    c8 = np.zeros((1, 4, 9))
    with pytest.raises(ValueError, match="spline degree must be <= 7 for Crazyswarm, got 8"):
        crazyswarm_csv(PiecewisePolynomial(breaks=[0, 1], coeffs=c8), tmp_path / "bad.csv")
    assert not (tmp_path / "bad.csv").exists()


def test_wrong_dims_rejected(tmp_path):
    pp = PiecewisePolynomial.linear([0.0, 1.0], [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    with pytest.raises(ValueError, match=r"spline must have 4 dims \(x, y, z, yaw\), got 3"):
        crazyswarm_csv(pp, tmp_path / "t.csv")


def test_atomic_overwrite_leaves_no_temp_files(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("old")
    crazyswarm_csv(_quintic(), f)
    crazyswarm_csv(_quintic(), f)
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]
    assert f.read_text().startswith("Duration,")


def test_read_errors(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("Duration,x^0\n1,2\n")
    with pytest.raises(SceneError, match="line 1 header must be"):
        read_crazyswarm_csv(f)
    f.write_text(HEADER + "\n1,2,3\n")
    with pytest.raises(SceneError, match="line 2 has 3 values, expected 33"):
        read_crazyswarm_csv(f)
    f.write_text(HEADER + "\n" + ",".join(["0"] * 33) + "\n")
    with pytest.raises(SceneError, match="line 2 duration must be positive, got 0.0"):
        read_crazyswarm_csv(f)
    f.write_text(HEADER + "\n" + ",".join(["1"] + ["a"] * 32) + "\n")
    with pytest.raises(SceneError, match="line 2 has a value that is not a number"):
        read_crazyswarm_csv(f)
    f.write_text(HEADER + "\n")
    with pytest.raises(SceneError, match="no pieces after the header"):
        read_crazyswarm_csv(f)


def test_plan_to_crazyswarm_flies_the_plan_samples(tmp_path):
    import math

    from filmplan.export import plan_to_crazyswarm

    t = np.round(np.arange(0, 2.01, 0.1), 9)
    yaw = np.where(t < 1.0, math.pi - 0.05, -math.pi + 0.05)  # crosses the +-pi seam
    samples = np.column_stack([t, 0.5 + t, 1.5 + 0 * t, 3.0 + 0.1 * t, yaw])
    doc = {"drones": [{"id": "cam-a", "samples": samples.tolist()}]}
    (path,) = plan_to_crazyswarm(doc, tmp_path / "cs")
    assert path.name == "cam-a.csv"
    back = read_crazyswarm_csv(path)
    assert back.pieces == len(t) - 1
    got = back(t)
    np.testing.assert_allclose(got[:, :3], samples[:, 1:4], atol=1e-12)
    # Yaw is unwrapped: the same heading, with no 2 pi jump between pieces.
    np.testing.assert_allclose(np.angle(np.exp(1j * (got[:, 3] - yaw))), 0.0, atol=1e-12)
    assert np.max(np.abs(np.diff(got[:, 3]))) < 0.2
