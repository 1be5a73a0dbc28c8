"""The benchmark scripts run (on tiny sizes), so they cannot rot."""

import csv
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "movingai"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(not DATA.exists(), reason="shared MovingAI data not present")
def test_mapf_harness_writes_csv_table_and_plot(tmp_path, monkeypatch, capsys):
    bench = _load("mapf_movingai")
    monkeypatch.setattr(sys, "argv", [
        "mapf_movingai.py", str(DATA / "random-32-32-10.map"),
        str(DATA / "random-32-32-10-random-1.scen"), "--ks", "5", "10",
        "--solvers", "cbs", "prioritized", "--time-limit", "20", "--out-dir", str(tmp_path)])
    bench.main()
    rows = list(csv.DictReader(open(tmp_path / "random-32-32-10.csv")))
    assert [(r["k"], r["solver"]) for r in rows] == [
        ("5", "cbs"), ("10", "cbs"), ("5", "prioritized"), ("10", "prioritized")]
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


@pytest.mark.skipif(not DATA.exists(), reason="shared MovingAI data not present")
def test_mapf_harness_appends_runs(tmp_path, monkeypatch):
    bench = _load("mapf_movingai")
    base = ["mapf_movingai.py", str(DATA / "random-32-32-10.map"),
            str(DATA / "random-32-32-10-random-1.scen"), "--time-limit", "20", "--out-dir", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", [*base, "--ks", "5", "--solvers", "cbs"])
    bench.main()
    monkeypatch.setattr(sys, "argv", [*base, "--ks", "5", "8", "--solvers", "lacam", "--append"])
    bench.main()
    rows = list(csv.DictReader(open(tmp_path / "random-32-32-10.csv")))
    assert [(r["k"], r["solver"]) for r in rows] == [("5", "cbs"), ("5", "lacam"), ("8", "lacam")]
    md = (tmp_path / "random-32-32-10.md").read_text()
    assert md.count("- `python benchmarks/mapf_movingai.py") == 2
