"""The benchmark scripts run (on tiny sizes), so they cannot rot."""

import csv
import importlib.util
import sys
from pathlib import Path

from filmplan.mapf.movingai import BENCHMARK_DIR

ROOT = Path(__file__).resolve().parents[1]
DATA = BENCHMARK_DIR


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_mapf_harness_writes_csv_table_and_plot(tmp_path, monkeypatch, capsys):
    bench = _load("mapf_movingai")
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "mapf_movingai.py",
            str(DATA / "random-32-32-10.map"),
            str(DATA / "random-32-32-10-random-1.scen"),
            "--ks",
            "5",
            "10",
            "--solvers",
            "cbs",
            "prioritized",
            "--time-limit",
            "20",
            "--out-dir",
            str(tmp_path),
        ],
    )
    bench.main()
    rows = list(csv.DictReader(open(tmp_path / "random-32-32-10.csv")))
    assert [(r["k"], r["solver"]) for r in rows] == [
        ("5", "cbs"),
        ("10", "cbs"),
        ("5", "prioritized"),
        ("10", "prioritized"),
    ]
    assert all(r["solved"] == "True" and r["valid"] == "yes" for r in rows)
    assert rows[1]["soc"] == "232" == rows[1]["reference"]
    assert (tmp_path / "random-32-32-10.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 10 | cbs | True | 232 |" in (tmp_path / "random-32-32-10.md").read_text()


def test_table1_script_on_one_small_config(monkeypatch):
    t1 = _load("table1_quick")
    monkeypatch.setattr(t1, "CONFIGS", [(2, 2, 0.05, 12)])
    rows = t1.run(seeds=1, duration=4.0)
    text = t1.table(rows, 1, 4.0)
    assert len(rows) == 2 and rows[0]["runs"][0]["collisions"] == 0
    assert "| 2/2/5% | ilp |" in text and "| 2/2/5% | ring-greedy |" in text


def test_mapf_harness_appends_runs(tmp_path, monkeypatch):
    bench = _load("mapf_movingai")
    base = [
        "mapf_movingai.py",
        str(DATA / "random-32-32-10.map"),
        str(DATA / "random-32-32-10-random-1.scen"),
        "--time-limit",
        "20",
        "--out-dir",
        str(tmp_path),
    ]
    monkeypatch.setattr(sys, "argv", [*base, "--ks", "5", "--solvers", "cbs"])
    bench.main()
    monkeypatch.setattr(sys, "argv", [*base, "--ks", "5", "8", "--solvers", "lacam", "--append"])
    bench.main()
    rows = list(csv.DictReader(open(tmp_path / "random-32-32-10.csv")))
    assert [(r["k"], r["solver"]) for r in rows] == [("5", "cbs"), ("5", "lacam"), ("8", "lacam")]
    md = (tmp_path / "random-32-32-10.md").read_text()
    assert md.count("- `python benchmarks/mapf_movingai.py") == 2


def test_the_bounded_tracker_keeps_a_flyable_path_and_bounds_a_teleport():
    import numpy as np

    tc = _load("trajectory_compare")
    h = 0.1
    t = np.arange(0.0, 2.0, h)
    # At rest for 0.5 s, then 1 m/s^2 along x (inside both bounds): reproduced.
    s = 0.5 * np.clip(t - 0.5, 0.0, None) ** 2
    ref = np.stack([s, np.zeros_like(s)], axis=1)
    assert np.abs(tc.bounded_track(ref, h, 2.0, 3.0) - ref).max() < 1e-3
    # A jump of 1 m at 0.5 s: the tracked path stays within the bounds and lags it.
    jump = np.stack([(t >= 0.5).astype(float), np.zeros_like(t)], axis=1)
    got = tc.bounded_track(jump, h, 2.0, 3.0)
    v = np.diff(got, axis=0) / h
    a = np.diff(v, axis=0) / h
    assert np.linalg.norm(v, axis=1).max() <= 2.0 + 1e-3
    assert np.linalg.norm(a, axis=1).max() <= 3.0 + 1e-3
    assert got[5, 0] < 0.5 and abs(got[-1, 0] - 1.0) < 1e-3


def test_trajectory_compare_on_one_small_config():
    tc = _load("trajectory_compare")
    rows = tc.run(1, 4.0, [(2, 2, 0.05, 12)])
    assert sorted(r["mode"] for r in rows) == sorted(tc.MODES)
    assert all(0.0 <= r["coverage"] <= 1.0 for r in rows)
    text = tc.table(rows)
    for mode in tc.MODES:
        assert f"| 2/2/5% | {mode} |" in text


def test_contact_escapes_finds_the_way_out_at_the_full_bounds_only_when_there_is_one():
    from test_smooth_stage import run_at_scene

    from filmplan.scene import parse_scene

    ce = _load("contact_escapes")

    def run_at(max_accel):
        return parse_scene(run_at_scene(max_accel), source="run-at")

    # At 3 m/s^2 the drone is at most 0.375 m away when the actor is on its start.
    for max_accel, clear in ((5.7, True), (3.0, False)):
        best = ce.best_escapes(run_at(max_accel), 0, 0, 0.4, 0.7)
        assert (best["straight"][0] > 0) is clear
        assert (best["grid"][0] > 0) is clear


def test_replan_latency_times_every_stage_and_marks_what_a_tree_cannot_plan():
    rl = _load("replan_latency")
    shot = rl.measure_one((2, 2, 12), 0, 4.0)
    assert {"viewpoints", "assignment", "obstacles", "routes", "total"} <= set(shot)
    assert len({len(v) for v in shot.values()}) == 1  # one entry per re-plan and stage
    this = {rl._key(2, 2, 12): shot, rl._key(9, 9, 3): {"error": "InfeasibleError: too few"}}
    ref = {rl._key(2, 2, 12): {k: [2 * x for x in v] for k, v in shot.items()}}
    text = rl.table(this, ref, "REF")
    assert "| 2 x 2 on 12 x 12 | total |" in text and "| 0.50 |" in text
    assert "not planned: InfeasibleError" in text


def test_coverage_headroom_points_one_camera_at_the_most_actors():
    import numpy as np

    from filmplan.generate import random_scene

    sys.path.insert(0, str(ROOT / "benchmarks"))
    ch = _load("coverage_headroom")
    scene = random_scene(2, 3, 0.0, size=10, seed=0)
    # Sample 0: actors at bearings 0, 0.5 and 2.0 rad from drone 0, which alone can film
    # them; one 90-degree frame holds the first two. Sample 1: drone 1 films the third.
    bearing = np.zeros((2, 3, 2))
    bearing[0, :, :] = np.array([0.0, 0.5, 2.0])[:, None]
    bearing[1, 2, 1] = -3.0
    can = np.zeros((2, 3, 2), dtype=bool)
    can[0] = True
    can[1, 2, 1] = True
    out = ch.greedy_one_yaw(scene, can, bearing)
    assert out[:, 0].tolist() == [True, True, False]
    assert out[:, 1].tolist() == [True, True, True]
    # All on one run: every column is a share, and coverage never exceeds the bound.
    r = ch.headroom((1, 2, 0.0, 10), 0, 4.0)
    for part in (0, 1):
        assert r["plan"][part] <= r["all round"][part] <= r["bound"][part] <= r["pairs"][part]
        assert r["one yaw, greedy"][part] <= r["all round"][part]
    for b in r["buckets"]:
        assert b["plan"] <= b["all round"] <= b["bound"] <= b["pairs"]
        assert b["plan"] <= b["assignment bound"] <= b["bound"]
    # Some drone could have filmed each lost pair: idle or busy, never neither.
    who = ch.headroom((2, 3, 0.15, 14), 1, 4.0)["who"]
    assert who["lost"] > 0
    assert who["idle"] + who["busy"] == who["lost"]
    assert who["idle, its own drone"] <= who["idle"]
