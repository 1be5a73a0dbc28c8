"""The animated shot: a GIF that opens, moves, shows the scene, and is the same every run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from filmplan.animate import animate_plan
from filmplan.cli import main
from filmplan.errors import SceneError

HERE = Path(__file__).parent
OBSTACLE = (140, 140, 140)  # plot's "0.55" grey
DRONE_1 = (31, 119, 180)  # tab10 blue, the first drone's disc
DRONE_2 = (255, 127, 14)  # tab10 orange
ACTOR = (255, 215, 0)  # gold stars


def small_plan(duration: float = 4.0) -> dict:
    """Two drones crossing a 12 x 8 map with a wall, each filming a walking actor."""
    rows = ["." * 12 for _ in range(8)]
    rows[3] = "....@@@@...."
    t = np.round(np.arange(0, duration + 1e-9, 0.1), 6)
    f = t / duration
    a1 = np.c_[t, 2.5 + 6.0 * f, np.full_like(t, 1.5)]
    a2 = np.c_[t, 9.5 - 6.0 * f, np.full_like(t, 6.0)]
    d1 = np.c_[t, 0.8 + 5.0 * f, np.full_like(t, 0.8), np.full_like(t, 3.0), np.zeros_like(t)]
    d2 = np.c_[t, 11.2 - 5.0 * f, np.full_like(t, 7.2), np.full_like(t, 3.0), np.zeros_like(t)]
    for d, a in ((d1, a1), (d2, a2)):
        d[:, 4] = np.arctan2(a[:, 2] - d[:, 2], a[:, 1] - d[:, 1])
    return {
        "scene": "small",
        "map": {"cell_size": 1.0, "rows": rows},
        "camera": {"fov_deg": 90, "min_range": 1.0, "max_range": 4.0},
        "drones": [
            {"id": "d1", "radius": 0.3, "samples": d1.tolist()},
            {"id": "d2", "radius": 0.3, "samples": d2.tolist()},
        ],
        "actors": [
            {"id": "a1", "radius": 0.3, "samples": a1.tolist()},
            {"id": "a2", "radius": 0.3, "samples": a2.tolist()},
        ],
        "assignments": [
            {"t": 0.0, "drone": "d1", "actor": "a1"},
            {"t": 0.0, "drone": "d2", "actor": "a2"},
        ],
        "metrics": {"coverage": 0.9},
    }


def frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for n in range(im.n_frames):
            im.seek(n)
            out.append(np.asarray(im.convert("RGB")).astype(int))
        return out


def count(frame: np.ndarray, rgb: tuple[int, int, int]) -> int:
    return int((np.abs(frame - np.array(rgb)).max(axis=-1) <= 2).sum())


def test_gif_has_the_frames_size_and_timing_asked_for(tmp_path):
    out = animate_plan(small_plan(), tmp_path / "shot.gif", fps=5, stride=4, width_px=320)
    assert out == tmp_path / "shot.gif"
    assert out.read_bytes()[:6] == b"GIF89a"
    with Image.open(out) as im:
        assert im.format == "GIF"
        # 41 samples, every 4th: t = 0.0, 0.4, ..., 4.0.
        assert im.n_frames == 11
        assert im.size[0] == 320 and 150 < im.size[1] < 320  # 12 x 8 map: wider than high
        assert im.info["loop"] == 0
        assert im.info["duration"] == 200
    assert list(tmp_path.iterdir()) == [out]  # no temp file left behind


def test_final_time_is_always_a_frame(tmp_path):
    out = animate_plan(small_plan(), tmp_path / "shot.gif", stride=3, width_px=160)
    with Image.open(out) as im:
        assert im.n_frames == 15  # t = 0.0, 0.3, ..., 3.9, and 4.0


def test_first_frame_shows_obstacles_actors_and_drones(tmp_path):
    out = animate_plan(small_plan(), tmp_path / "shot.gif", stride=10)
    first, last = frames(out)[0], frames(out)[-1]
    assert count(first, OBSTACLE) > 500  # four 1 m cells at ~38 px/m
    assert count(first, DRONE_1) > 20 and count(first, DRONE_2) > 20
    assert count(first, ACTOR) > 10
    # The drones move: the first drone's disc is left of centre at the start and
    # right of it at the end (it flies from x = 0.8 m to x = 5.8 m of 12 m).
    cols_first = np.nonzero((np.abs(first - np.array(DRONE_1)).max(-1) <= 2).any(0))[0]
    cols_last = np.nonzero((np.abs(last - np.array(DRONE_1)).max(-1) <= 2).any(0))[0]
    assert np.median(cols_last) > np.median(cols_first) + 50


def test_same_plan_same_bytes(tmp_path):
    a = animate_plan(small_plan(), tmp_path / "a.gif", stride=5)
    b = animate_plan(small_plan(), tmp_path / "b.gif", stride=5)
    assert a.read_bytes() == b.read_bytes()


def test_trail_length_changes_the_picture(tmp_path):
    short = animate_plan(small_plan(), tmp_path / "a.gif", stride=40, trail_s=0.0)
    long = animate_plan(small_plan(), tmp_path / "b.gif", stride=40, trail_s=4.0)
    # The last frame of the long-trail GIF has more drone-coloured pixels (the trace).
    assert count(frames(long)[-1], DRONE_1) > count(frames(short)[-1], DRONE_1) + 50


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fps": 0}, "fps must be a number in"),
        ({"stride": 0}, "stride must be a positive integer, got 0"),
        ({"stride": 1.5}, "stride must be a positive integer"),
        ({"width_px": 10}, r"width_px must be an integer in \[64, 4096\], got 10"),
        ({"trail_s": -1.0}, "trail_s must be a non-negative"),
    ],
)
def test_bad_options_are_rejected_before_drawing(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        animate_plan(small_plan(), tmp_path / "shot.gif", **kwargs)
    assert not list(tmp_path.iterdir())


def test_bad_plan_is_a_scene_error(tmp_path):
    with pytest.raises(SceneError, match="plan: must be a dict"):
        animate_plan([1, 2], tmp_path / "shot.gif")
    doc = small_plan()
    del doc["camera"]
    with pytest.raises(SceneError, match="plan: camera is missing"):
        animate_plan(doc, tmp_path / "shot.gif")
    assert not list(tmp_path.iterdir())


def test_plan_object_and_its_document_draw_the_same_gif(tmp_path):
    from dataclasses import replace

    from filmplan import plan, plan_to_dict, random_scene

    sc = random_scene(2, 2, 0.05, size=10, seed=3)
    p = plan(replace(sc, time=replace(sc.time, duration=4.0)))
    a = animate_plan(p, tmp_path / "a.gif", stride=4)
    b = animate_plan(plan_to_dict(p), tmp_path / "b.gif", stride=4)
    assert a.read_bytes() == b.read_bytes()


def test_cli_gif_writes_the_shot_of_plan_json(tmp_path, capsys):
    out = tmp_path / "out"
    scene = HERE / "scenes" / "bottleneck.yaml"
    assert main(["plan", str(scene), "--out", str(out), "--gif"]) == 0
    assert f"wrote {out / 'shot.gif'}" in capsys.readouterr().out
    assert (out / "plan.png").exists() and (out / "snapshots.png").exists()
    gif = out / "shot.gif"
    assert 10_000 < gif.stat().st_size < 2_000_000
    with Image.open(gif) as im:
        assert im.size[0] == 480 and im.n_frames == 81  # 16 s at 10 Hz, every 2nd sample
    # The written plan.json, read back, draws the same GIF.
    again = animate_plan(json.loads((out / "plan.json").read_text()), tmp_path / "again.gif")
    assert again.read_bytes() == gif.read_bytes()


def test_cli_gif_with_no_png(tmp_path):
    out = tmp_path / "out"
    scene = HERE / "scenes" / "bottleneck.yaml"
    assert main(["plan", str(scene), "--out", str(out), "--gif", "--no-png"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["plan.json", "shot.gif"]
    with Image.open(out / "shot.gif") as im:
        assert im.n_frames > 1


def test_cli_bad_scene_with_gif_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(tmp_path / "none.yaml"), "--out", str(out), "--gif"]) == 2
    assert "none.yaml: cannot read scene file" in capsys.readouterr().err
    assert not out.exists()
