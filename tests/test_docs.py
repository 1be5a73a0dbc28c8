"""The documentation stands on its own and keeps up with the code.

- No file of the repository refers to a place outside it that a clone does not have.
- Every relative Markdown link in README.md and docs/ leads to a file of the repository
  (and, with a ``#fragment`` into a Markdown file, to one of its headings).
- docs/api.rst, the API reference's source, lists every public module and every name
  of ``filmplan.__all__``.
- docs/formats/scene.md names every key the scene parser accepts, docs/formats/plan.md
  every key of a real plan.json, docs/formats/mapf.md every key ``filmplan mapf``
  writes; the scene examples in docs/formats/scene.md load.

A key is documented when a table row starts with its full path in backticks, e.g.
`drones.max_speed`, `actors[].waypoints`, `replans[].mapf.soc`.
"""

from __future__ import annotations

import copy
import importlib
import json
import pkgutil
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

import filmplan
from filmplan.cli import main
from filmplan.errors import SceneError
from filmplan.mapf.movingai import benchmark_file, run_mapf
from filmplan.scene import parse_scene, scene_to_dict

ROOT = Path(__file__).resolve().parents[1]
FORMATS = ROOT / "docs" / "formats"
# Assembled from pieces so that this file does not contain them.
FORBIDDEN = ("../" + "shared", "/" + "work/")
UNKNOWN_KEY = "zz_not_a_key"

#: A scene that sets every key (map from rows); RANDOM_MAP swaps in the random source.
RICH_SCENE: dict[str, Any] = {
    "format": "filmplan.scene/1",
    "name": "docs-rich",
    "seed": 1,
    "map": {"cell_size": 1.0, "rows": ["......", "..@...", "......", "......"]},
    "drones": {
        "ids": ["cam-a", "cam-b"],
        "radius": 0.25,
        "max_speed": 2.0,
        "max_accel": 3.0,
        "altitude": [2.0, 6.0],
        "starts": [[0.5, 0.5], [5.5, 3.5]],
    },
    "actors": [{"id": "a1", "radius": 0.3, "waypoints": [[0, 3.5, 2.5], [4, 4.5, 2.5]]}],
    "camera": {"fov_deg": 90, "min_range": 1.0, "max_range": 8.0},
    "viewpoints": {"yaw_bins": 8, "tilt_deg": [25, 55], "distances": [2, 4]},
    "time": {"dt": 0.5, "horizon": 4.0, "replan_every": 2.0, "duration": 4.0},
    "planner": {
        "assignment": "ilp",
        "min_yaw_separation_deg": 45,
        "switch_penalty": 3.0,
        "quality_weight": 10.0,
        "cbs_node_limit": 2000,
        "cbs_time_limit": 20.0,
        "trajectory": "smooth",
        "refine": "repair",
        "max_yaw_rate": 3.0,
    },
}
RANDOM_MAP = {"cell_size": 1.0, "random": {"width": 6, "height": 4, "obstacle_density": 0.0}}

#: Plan objects whose keys are data (stage, source or status names), not fixed names:
#: the object must be documented, and each key name and sub-key must appear backticked.
OPEN_PLAN_OBJECTS = (
    "metrics.route_status",
    "metrics.trajectory_sources",
    "metrics.timing",
    "replans[].timing",
    "replans[].trajectory.sources",
    "replans[].trajectory.qp_status",
)


# --------------------------------------------------------------------------- helpers
def _repository_files() -> list[Path]:
    """Tracked files, and new files not ignored, of the working tree; outside a git
    checkout (an unpacked sdist), every file but the ignored kinds."""
    done = (
        subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
        )
        if shutil.which("git")
        else None
    )
    if done is None or done.returncode != 0:
        skip = {".git", ".venv", "__pycache__", ".hypothesis", ".pytest_cache", "build", "dist"}
        skip |= {"_build", ".mypy_cache", ".ruff_cache"}  # docs/_build, the tools' caches
        return sorted(
            p
            for p in ROOT.rglob("*")
            if p.is_file()
            and not skip & set(p.relative_to(ROOT).parts)
            and not any(part.endswith(".egg-info") for part in p.parts)
        )
    names = sorted({n for n in done.stdout.decode().split("\0") if n})
    return [ROOT / n for n in names if (ROOT / n).is_file()]


def _markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code spans."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.lstrip().startswith(("```", "~~~")):
            fenced = not fenced
            continue
        if not fenced:
            out.append(re.sub(r"`[^`]*`", "", line))
    return "\n".join(out)


def _links(text: str) -> list[str]:
    """Targets of the inline links, images and reference definitions of ``text``."""
    prose = _prose(text)
    targets = re.findall(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", prose)
    targets += re.findall(r"^\s*\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", prose, flags=re.M)
    return targets


def _anchors(path: Path) -> set[str]:
    """The heading anchors of a Markdown file, as GitHub makes them."""
    seen: dict[str, int] = {}
    anchors = set()
    fenced = False
    for line in path.read_text().splitlines():
        if line.lstrip().startswith(("```", "~~~")):
            fenced = not fenced
            continue
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if fenced or not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def _backticked(path: Path) -> set[str]:
    return set(re.findall(r"`([^`\n]+)`", path.read_text()))


def _table_keys(path: Path) -> set[str]:
    """The backticked names that start a table row (the keys a page documents)."""
    return set(re.findall(r"^\|\s*`([^`\n]+)`", path.read_text(), flags=re.M))


def _key_paths(obj: Any, prefix: str = "") -> list[str]:
    """Dotted paths of every mapping key in ``obj``; a list of mappings adds ``[]``."""
    out: list[str] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            path = f"{prefix}.{k}" if prefix else str(k)
            out.append(path)
            out += _key_paths(v, path)
    elif isinstance(obj, list):
        for v in obj:
            if isinstance(v, dict):
                out += _key_paths(v, f"{prefix}[]")
    return list(dict.fromkeys(out))


def _mapping_locations(obj: Any, at: tuple = ()) -> list[tuple]:
    """Locations (tuples of keys and list indices) of every mapping in ``obj``."""
    out: list[tuple] = []
    if isinstance(obj, dict):
        out.append(at)
        for k, v in obj.items():
            out += _mapping_locations(v, (*at, k))
    elif isinstance(obj, list):
        for n, v in enumerate(obj):
            out += _mapping_locations(v, (*at, n))
    return out


def _where(at: tuple, *, indices: bool) -> str:
    """``("actors", 0, "radius")`` as ``actors[0].radius`` (or ``actors[].radius``)."""
    text = ""
    for part in at:
        if isinstance(part, int):
            text += f"[{part}]" if indices else "[]"
        else:
            text += f".{part}" if text else part
    return text


def _scene_keys() -> set[str]:
    """Every key the scene parser accepts: the keys of full scenes, what
    ``scene_to_dict`` writes, and the allowed keys each mapping's error names."""
    keys: set[str] = set()
    for doc in (RICH_SCENE, {**RICH_SCENE, "map": RANDOM_MAP}):
        keys.update(_key_paths(doc))
        keys.update(_key_paths(scene_to_dict(parse_scene(doc, source="rich.yaml"))))
        for at in _mapping_locations(doc):
            probe = copy.deepcopy(doc)
            node = probe
            for part in at:
                node = node[part]
            node[UNKNOWN_KEY] = 1
            with pytest.raises(SceneError) as err:
                parse_scene(probe, source="probe.yaml")
            message = str(err.value)
            where = _where(at, indices=True)
            probed = f"{where}.{UNKNOWN_KEY}" if where else UNKNOWN_KEY
            assert probed in message, f"the probe of {probed} failed elsewhere: {message}"
            allowed = re.search(r"\(allowed: ([^)]*)\)", message)
            assert allowed, f"an unknown key should list the allowed ones: {message}"
            prefix = _where(at, indices=False)
            keys.update(f"{prefix}.{k}" if prefix else k for k in allowed.group(1).split(", "))
    return keys


def _missing(keys: list[str], doc: Path, open_objects: tuple[str, ...] = ()) -> list[str]:
    """The keys without a table row of their own in ``doc``. Below an open object, the
    object needs its row, and the data key's name and the fixed sub-keys need only be
    named in backticks somewhere."""
    rows, named = _table_keys(doc), _backticked(doc)
    missing = []
    for key in keys:
        base = next((o for o in open_objects if key.startswith(o + ".")), None)
        if base is None:
            missing += [] if key in rows else [key]
            continue
        missing += [] if base in rows else [base]
        missing += [f"{key} ({n})" for n in key[len(base) + 1 :].split(".") if n not in named]
    return sorted(set(missing))


# --------------------------------------------------------------------------- tests
def test_no_file_refers_to_places_outside_the_repository():
    hits = []
    for path in _repository_files():
        data = path.read_bytes()
        for bad in FORBIDDEN:
            if bad.encode() in data:
                line = data[: data.index(bad.encode())].count(b"\n") + 1
                hits.append(f"{path.relative_to(ROOT)}:{line}: {bad!r}")
    assert hits == []


def test_relative_markdown_links_lead_into_the_repository():
    broken = []
    for md in _markdown_files():
        for target in _links(md.read_text()):
            if re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", target):
                continue  # https:, mailto:, ...
            file_part, _, fragment = target.partition("#")
            dest = (md.parent / file_part).resolve() if file_part else md
            where = f"{md.relative_to(ROOT)}: {target}"
            if not dest.is_relative_to(ROOT):
                broken.append(f"{where} (outside the repository)")
            elif not dest.exists():
                broken.append(f"{where} (no such file)")
            elif fragment and dest.suffix == ".md" and fragment not in _anchors(dest):
                broken.append(f"{where} (no such heading)")
    assert broken == []


def test_scene_doc_names_every_key_the_parser_accepts():
    keys = sorted(_scene_keys())
    assert {"format", "map.random.obstacle_density", "actors[].waypoints"} <= set(keys)
    assert _missing(keys, FORMATS / "scene.md") == []


def test_scene_doc_examples_load():
    blocks = re.findall(r"```yaml\n(.*?)```", (FORMATS / "scene.md").read_text(), flags=re.S)
    scenes = [yaml.safe_load(b) for b in blocks if b.startswith("format: filmplan.scene/1")]
    assert len(scenes) >= 3
    for doc in scenes:
        # The map.file example sits next to a copy of a shipped benchmark map.
        parse_scene(doc, source=doc["name"], base_dir=benchmark_file("random-32-32-10.map").parent)


def test_plan_doc_names_every_key_of_a_real_plan(tmp_path):
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(RICH_SCENE, sort_keys=False))
    assert main(["plan", str(scene), "--out", str(tmp_path / "out"), "--no-png"]) == 0
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    keys = _key_paths(doc)
    assert "assignments[].quality" in keys and "replans[].trajectory.sources" in keys
    assert _missing(keys, FORMATS / "plan.md", OPEN_PLAN_OBJECTS) == []


def test_mapf_doc_names_every_key_the_command_writes(tmp_path):
    paths = tmp_path / "paths.json"
    line = run_mapf(
        benchmark_file("empty-8-8.map"), benchmark_file("tunnel.scen"), 2, paths_out=paths
    )
    assert line["solved"]
    keys = _key_paths(line) + _key_paths(json.loads(paths.read_text()))
    assert _missing(keys, FORMATS / "mapf.md") == []


def _api_entries() -> tuple[list[str], list[str]]:
    """docs/api.rst's two kinds of autosummary entries: the names of ``filmplan`` (as
    ``~module.name``) and the modules (under ``:recursive:``), relative to ``filmplan``."""
    text = (ROOT / "docs" / "api.rst").read_text()
    names = re.findall(r"^   ~([\w.]+)$", text, flags=re.M)
    (listing,) = re.findall(r":recursive:\n\n((?:   \w+\n)+)", text)
    return names, listing.split()


def test_api_reference_lists_every_public_module():
    _, listed = _api_entries()
    public = {
        m.name
        for m in pkgutil.walk_packages(filmplan.__path__, "filmplan.")
        if not any(part.startswith("_") for part in m.name.split("."))
    }
    # A listed package's page lists its modules (autosummary :recursive:).
    assert {m.split(".")[1] for m in public} == set(listed)
    assert len(listed) == len(set(listed))


def test_api_reference_lists_every_top_level_name_where_it_is_defined():
    names, _ = _api_entries()
    assert sorted(n.rsplit(".", 1)[1] for n in names) == sorted(
        set(filmplan.__all__) - {"__version__"}
    )
    for entry in names:
        module_name, name = f"filmplan.{entry}".rsplit(".", 1)
        module = importlib.import_module(module_name)
        assert getattr(module, name) is getattr(filmplan, name), entry
        # autodoc documents a module's __all__: the name gets its entry on that page.
        assert name in module.__all__, entry
