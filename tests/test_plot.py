"""Pictures of a hand-made plan: files are written, valid, not blank, small, and no
pyplot or rcParams state leaks to the caller."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from filmplan.errors import SceneError
from filmplan.plot import plot_plan, plot_snapshots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ROOT = Path(__file__).resolve().parents[1]


def hand_plan(width: int = 12, height: int = 10, duration: float = 10.0) -> dict:
    """Two drones filming two actors on a ``width`` x ``height`` map with a few walls."""
    rows = [["."] * width for _ in range(height)]
    for i, j in (
        (3, 2),
        (4, 2),
        (3, 3),
        (4, 3),
        (8, 3),
        (8, 4),
        (8, 5),
        (2, 6),
        (2, 7),
        (7, 7),
        (8, 7),
    ):
        if i < width and j < height:
            rows[j][i] = "@"
    t = np.round(np.arange(0, duration + 1e-9, 0.1), 6)
    f = t / duration
    a1 = np.c_[t, 1.5 + 7.0 * f, np.full_like(t, 5.2)]
    a2 = np.c_[t, np.full_like(t, 10.5), 8.5 - 6.0 * f]
    d1 = np.c_[t, 0.5 + 6.0 * f, 1.2 + 0.3 * f, np.full_like(t, 3.0), np.zeros_like(t)]
    d2 = np.c_[t, 6.5 + 3.0 * f, 9.3 - 0.4 * f, np.full_like(t, 3.0), np.zeros_like(t)]
    for d, a in ((d1, a1), (d2, a2)):
        d[:, 4] = np.arctan2(a[:, 2] - d[:, 2], a[:, 1] - d[:, 1])
    return {
        "format": "filmplan.plan/1",
        "scene": "hand-12x10",
        "seed": 0,
        "map": {"cell_size": 1.0, "rows": ["".join(r) for r in rows]},
        "camera": {"fov_deg": 90, "min_range": 1.0, "max_range": 4.0},
        "drones": [
            {"id": "d1", "radius": 0.25, "samples": d1.tolist()},
            {"id": "d2", "radius": 0.25, "samples": d2.tolist()},
        ],
        "actors": [
            {"id": "a1", "radius": 0.3, "samples": a1.tolist()},
            {"id": "a2", "radius": 0.3, "samples": a2.tolist()},
        ],
        "assignments": [
            {"t": 0.0, "drone": "d1", "actor": "a1", "viewpoint": [1.5, 2, 3]},
            {"t": 0.0, "drone": "d2", "actor": "a2", "viewpoint": [9, 9, 3]},
            {"t": 6.0, "drone": "d1", "actor": "a1", "viewpoint": [6, 2, 3]},
            {"t": 6.0, "drone": "d2", "actor": None, "viewpoint": None},
        ],
        "metrics": {"coverage": 0.61, "collisions": 0},
    }


def assert_picture(path: Path, max_bytes: int = 500_000) -> np.ndarray:
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) < max_bytes
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    assert img[..., :3].var() > 1e-3, "picture is blank"
    return img


@pytest.fixture
def no_leaks():
    """Fail when a plot leaves pyplot figures, a changed backend or changed rcParams."""
    import matplotlib.pyplot as plt

    before = (plt.get_fignums(), matplotlib.get_backend(), dict(matplotlib.rcParams))
    yield
    assert plt.get_fignums() == before[0] == []
    assert matplotlib.get_backend() == before[1]
    assert dict(matplotlib.rcParams) == before[2]


def test_plot_plan_writes_a_png(tmp_path, no_leaks):
    out = tmp_path / "plan.png"
    fig = plot_plan(hand_plan(), out)
    img = assert_picture(out)
    assert img.shape[:2] == (int(fig.get_figheight() * 100), int(fig.get_figwidth() * 100))
    assert sorted(os.listdir(tmp_path)) == ["plan.png"]  # no temp file left behind
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax.get_title() == "hand-12x10 — coverage 61.0%"
    assert ax.get_legend() is not None
    assert ax.get_xlim() == (0.0, 12.0) and ax.get_ylim() == (0.0, 10.0)


def test_plot_plan_at_a_time_shows_positions_then(tmp_path, no_leaks):
    out = tmp_path / "plan_t3.png"
    fig = plot_plan(hand_plan(), out, t=3.0)
    assert_picture(out)
    ax = fig.axes[0]
    assert ax.get_title().endswith("t = 3.0 s")
    from matplotlib.patches import Circle, Wedge

    circles = [p for p in ax.patches if isinstance(p, Circle) and not isinstance(p, Wedge)]
    assert [tuple(np.round(c.center, 6)) for c in circles] == [(2.3, 1.29), (7.4, 9.18)]
    assert all(c.radius == 0.25 for c in circles)
    wedges = [p for p in ax.patches if isinstance(p, Wedge)]
    assert len(wedges) == 2 and all(w.r == 4.0 for w in wedges)
    assert all(w.theta2 - w.theta1 == pytest.approx(90.0) for w in wedges)
    # Traces end at time t: the drone trace of d1 stops at its current position.
    d1_trace = max(
        (ln for ln in ax.lines if ln.get_linestyle() == "-"), key=lambda ln: len(ln.get_xdata())
    )
    assert len(d1_trace.get_xdata()) == 31
    assert d1_trace.get_xdata()[-1] == pytest.approx(2.3)


def test_plot_plan_into_given_axes(no_leaks):
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.add_subplot()
    assert plot_plan(hand_plan(), ax=ax) is fig


def test_plot_snapshots_writes_the_paper_figure(tmp_path, no_leaks):
    out = tmp_path / "snapshots.png"
    fig = plot_snapshots(hand_plan(), out)
    assert_picture(out)
    titles = [ax.get_title() for ax in fig.axes]
    assert len(titles) == 8
    assert titles[0] == "t = 0.0 s" and titles[-1] == "t = 10.0 s"
    assert fig.legends


def test_plot_snapshots_custom_times_drop_unused_panels(tmp_path, no_leaks):
    fig = plot_snapshots(hand_plan(), None, times=[0, 2.5, 5], cols=2)
    assert [ax.get_title() for ax in fig.axes] == ["t = 0.0 s", "t = 2.5 s", "t = 5.0 s"]
    assert not list(tmp_path.iterdir())


def test_a_32x32_map_stays_small(tmp_path, no_leaks):
    rng = np.random.default_rng(0)
    plan = hand_plan(32, 32, duration=30.0)
    rows = [list(r) for r in plan["map"]["rows"]]
    for j, i in zip(*np.nonzero(rng.random((32, 32)) < 0.1), strict=True):
        rows[j][i] = "@"
    plan["map"]["rows"] = ["".join(r) for r in rows]
    plot_plan(plan, tmp_path / "big.png")
    plot_snapshots(plan, tmp_path / "big_snap.png")
    assert_picture(tmp_path / "big.png", max_bytes=300_000)
    assert_picture(tmp_path / "big_snap.png", max_bytes=500_000)


def test_bad_input_says_what_is_wrong():
    plan = hand_plan()
    del plan["drones"][1]["samples"]
    with pytest.raises(SceneError, match=r"plan: drones\[1\]\.samples is missing"):
        plot_plan(plan)
    with pytest.raises(ValueError, match=r"t = 11 s lies outside .* \[0, 10\] s"):
        plot_plan(hand_plan(), t=11.0)
    with pytest.raises(ValueError, match="cols must be a positive integer"):
        plot_snapshots(hand_plan(), None, cols=0)


def test_importing_plot_does_not_import_matplotlib():
    code = "import sys, filmplan.plot; print('matplotlib' in sys.modules)"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, check=True
    )
    assert out.stdout.strip() == "False"
