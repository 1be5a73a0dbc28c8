import argparse
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

import filmplan
from filmplan.cli import _parser, main
from filmplan.mapf.movingai import BENCHMARK_DIR

HERE = Path(__file__).parent
DATA = BENCHMARK_DIR


def test_plan_writes_plan_and_pictures(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(HERE / "scenes" / "bottleneck.yaml"), "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["format"] == "filmplan.plan/1" and doc["scene"] == "bottleneck"
    for png in ("plan.png", "snapshots.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "coverage" in capsys.readouterr().out


def test_plan_shows_its_re_plans_on_a_terminal_only(tmp_path, capsys, monkeypatch):
    scene = str(HERE / "scenes" / "bottleneck.yaml")
    assert main(["plan", scene, "--out", str(tmp_path / "a"), "--no-png"]) == 0
    assert "re-plans" not in capsys.readouterr().err  # not a terminal: no bar
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(["plan", scene, "--out", str(tmp_path / "b"), "--no-png"]) == 0
    replans = len(json.loads((tmp_path / "b" / "plan.json").read_text())["replans"])
    err = capsys.readouterr().err
    assert "re-plans" in err and f"{replans}/{replans}" in err
    assert main(["plan", scene, "--out", str(tmp_path / "c"), "--no-png", "--no-progress"]) == 0
    assert "re-plans" not in capsys.readouterr().err


def test_bad_scene_exits_2_with_one_line_and_writes_nothing(tmp_path, scene_dict):
    scene_dict["drones"]["starts"].append([3.5, 1.5])
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(scene_dict))
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "filmplan.cli", "plan", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"filmplan: error: {bad}: drones.starts[2] (3.5, 1.5) lies in a blocked cell"
    ]
    assert proc.stdout == ""
    assert not out.exists()


def test_missing_scene_exits_2(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("filmplan: error: ") and "none.yaml: cannot read scene file" in err
    assert not (tmp_path / "o").exists()


def test_generate_round_trips(tmp_path):
    out = tmp_path / "s.yaml"
    assert (
        main(
            [
                "generate",
                "--drones",
                "3",
                "--actors",
                "2",
                "--density",
                "0.1",
                "--size",
                "14",
                "--seed",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    from filmplan.scene import load_scene

    s = load_scene(out)
    assert s.drones.count == 3 and len(s.actors) == 2


def test_mapf_prints_one_json_line(tmp_path, capsys):
    paths = tmp_path / "paths.json"
    rc = main(
        [
            "mapf",
            str(DATA / "random-32-32-10.map"),
            str(DATA / "random-32-32-10-random-1.scen"),
            "--agents",
            "10",
            "--paths-out",
            str(paths),
        ]
    )
    assert rc == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    res = json.loads(lines[0])
    assert res["solved"] is True and res["soc"] == 232 and res["agents"] == 10
    doc = json.loads(paths.read_text())
    assert len(doc["agents"]) == 10
    for a in doc["agents"]:
        assert a["path"][0] == a["start"] and a["path"][-1] == a["goal"]


def test_mapf_bad_input_exits_2(capsys):
    rc = main(
        [
            "mapf",
            str(DATA / "random-32-32-10.map"),
            str(DATA / "random-32-32-10-random-1.scen"),
            "--agents",
            "100000",
        ]
    )
    assert rc == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_demo_writes_its_folder(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["scene"] == "demo-courtyard" and doc["metrics"]["collisions"] == 0
    assert "coverage" in capsys.readouterr().out


@pytest.mark.parametrize("k, optimum", [(20, 474), (30, 720)])
def test_mapf_cbs_is_optimal_on_the_benchmark(k, optimum, capsys):
    rc = main(
        [
            "mapf",
            str(DATA / "random-32-32-10.map"),
            str(DATA / "random-32-32-10-random-1.scen"),
            "--agents",
            str(k),
            "--time-limit",
            "60",
        ]
    )
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["solved"], res["soc"], res["lower_bound"]) == (True, optimum, optimum)


def test_mapf_lacam_solves_the_tunnel_and_400_agents(capsys):
    assert (
        main(
            [
                "mapf",
                str(DATA / "tunnel.map"),
                str(DATA / "tunnel.scen"),
                "--agents",
                "4",
                "--solver",
                "lacam",
                "--time-limit",
                "30",
            ]
        )
        == 0
    )
    tunnel = json.loads(capsys.readouterr().out)
    assert tunnel["solved"] and tunnel["soc"] >= tunnel["lower_bound"]
    assert (
        main(
            [
                "mapf",
                str(DATA / "random-32-32-10.map"),
                str(DATA / "random-32-32-10-random-1.scen"),
                "--agents",
                "400",
                "--solver",
                "lacam",
                "--time-limit",
                "60",
            ]
        )
        == 0
    )
    big = json.loads(capsys.readouterr().out)
    assert big["solved"] and big["agents"] == 400 and big["soc"] >= big["lower_bound"]


def test_mapf_eecbs_200_agents_within_its_bound(capsys):
    assert (
        main(
            [
                "mapf",
                str(DATA / "random-32-32-10.map"),
                str(DATA / "random-32-32-10-random-1.scen"),
                "--agents",
                "200",
                "--solver",
                "eecbs",
                "--w",
                "1.2",
                "--time-limit",
                "60",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    assert res["solved"] and res["soc"] <= 1.2 * res["lower_bound"]


def test_plan_exports_crazyswarm_trajectories(tmp_path, capsys):
    out = tmp_path / "out"
    assert (
        main(
            [
                "plan",
                str(HERE / "scenes" / "bottleneck.yaml"),
                "--out",
                str(out),
                "--no-png",
                "--export-crazyswarm",
                str(out / "cs"),
            ]
        )
        == 0
    )
    files = sorted(p.name for p in (out / "cs").iterdir())
    assert files == ["d1.csv", "d2.csv", "d3.csv"]
    assert (out / "cs" / "d1.csv").read_text().startswith("Duration,x^0,")


def test_version_is_the_one_in_pyproject(capsys):
    pyproject = tomllib.loads((HERE.parent / "pyproject.toml").read_text())
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out == f"filmplan {pyproject['project']['version']}\n"
    assert filmplan.__version__ == pyproject["project"]["version"]


def _subcommands() -> list[str]:
    (sub,) = (a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices)


@pytest.mark.parametrize("command", [[], *([c] for c in _subcommands())], ids=" ".join)
def test_help_is_plain_text(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([*command, "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: filmplan {' '.join(command)}".rstrip())
    assert "``" not in text and not re.search(r":[a-z]+:`", text), text
