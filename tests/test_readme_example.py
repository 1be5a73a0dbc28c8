"""The Python API example in README.md (its first python block under "## Python API") runs
as written."""

from __future__ import annotations

import runpy
import shutil
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _example() -> str:
    text = README.read_text()
    section = text[text.index("## Python API") :]
    start = section.index("```python\n") + len("```python\n")
    return section[start : section.index("```", start)]


def test_api_example_is_ten_lines_of_code():
    code = [
        line
        for line in _example().splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]
    assert len(code) <= 10


def test_api_example_runs_and_writes_plan_picture_and_gif(tmp_path, monkeypatch, capsys):
    # Run from a copy of the repository's layout, so the example's relative paths hold and
    # nothing is written into the repository.
    (tmp_path / "filmplan" / "data").mkdir(parents=True)
    shutil.copy(ROOT / "filmplan" / "data" / "demo.yaml", tmp_path / "filmplan" / "data")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "example.py").write_text(_example())
    runpy.run_path(str(tmp_path / "example.py"), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("coverage 0.") and out[0].endswith("collisions 0")
    assert out[1].endswith("drones (4, 301, 5)")
    assert (tmp_path / "out" / "plan.json").read_text().startswith("{")
    assert (tmp_path / "out" / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(tmp_path / "out" / "shot.gif") as im:
        assert im.format == "GIF" and im.n_frames > 1
