"""Fuzzed loaders: every input either loads (and plans) or is one SceneError line.

Valid scenes (the ``scene_dict`` base of conftest and the shipped scenes) are mutated
as mappings and as YAML text: wrong types, NaN / inf, huge and negative numbers, empty
and giant lists, duplicate ids, keys given twice, drones inside actors, unicode, deep
nesting, alias bombs, non-UTF-8 bytes, ``map.file`` outside the folder or at a folder,
malformed MovingAI maps and scenarios. The outcome must be a loaded scene that passes a
cheap check, or a :class:`SceneError` whose one-line message starts with the file and
names a key: never another exception, never a hang, never unbounded memory (every bomb
is refused before it is expanded). Each rule also has a pinned message below.
"""

from __future__ import annotations

import contextlib
import copy
import io
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import BASE_SCENE
from hypothesis import example, given, settings
from hypothesis import strategies as st

from filmplan import scene as scene_module
from filmplan.cli import main
from filmplan.errors import SceneError
from filmplan.generate import random_scene
from filmplan.grid import Grid
from filmplan.limits import Limits, estimate_scene
from filmplan.mapf.movingai import read_scenario, run_mapf
from filmplan.scene import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    TimeSettings,
    load_scene,
    parse_scene,
    scene_to_dict,
)

HERE = Path(__file__).parent
SHIPPED = [
    HERE.parent / "filmplan" / "data" / "demo.yaml",
    *sorted((HERE / "scenes").glob("*.yaml")),
]
BASES = [BASE_SCENE] + [yaml.safe_load(p.read_text()) for p in SHIPPED]
TOP = {"format", "name", "seed", "map", "drones", "actors", "camera", "viewpoints", "time"}
TOP |= {"planner", "scene", "line"}
#: Top-level keys the text mutations add (an anchor, alias bombs).
TOP |= {"x-anchor"} | {f"l{k}" for k in range(12)}
#: Unknown keys the mutations add (each must be refused as such).
ODD_KEYS = ["colour", "Drones", "drones ", "ключ", "a\nb", "", "x" * 200, "1", "null"]


def _yaml(doc) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


def _expect_outcome(load, source: str):
    """Run ``load()``: a Scene that passes a cheap check, or a one-line SceneError that
    starts with ``source`` and names a key. Returns the scene or the message."""
    try:
        scene = load()
    except SceneError as exc:
        msg = str(exc)
        assert "\n" not in msg and "\r" not in msg, msg
        assert msg.startswith(f"{source}: "), msg
        key = msg[len(source) + 2 :].split(" ", 1)[0]
        head = re.split(r"[.\[]", key, maxsplit=1)[0]
        assert key and (head in TOP or "is not a known key" in msg), msg
        return msg
    # Loaded: it is within the limits, and it survives a round trip through a mapping.
    est = estimate_scene(scene)
    assert est.memory_bytes <= Limits().max_memory_gb * 1e9 and est.time_s <= 3600
    again = parse_scene(scene_to_dict(scene), source="again")
    assert again.drones.count == scene.drones.count and len(again.actors) == len(scene.actors)
    return scene


# --------------------------------------------------------------------------- strategies
EVIL = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.sampled_from([0, -1, 1, 10**400, -(10**400), 2**63, 1e308, -1e308, 5e-324, -0.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.integers(-5, 5), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
    st.integers(1, 60).map(lambda d: _nested(d)),
)


def _nested(depth: int):
    value: object = 1
    for _ in range(depth):
        value = [value]
    return value


def _paths(doc, prefix=()):
    """Every (path, value) below ``doc``; a path is a tuple of keys and indices."""
    yield prefix, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


def _set(doc, path, value):
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


@st.composite
def mutated_scenes(draw):
    """A valid scene document with one to three mutations."""
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        path, value = draw(st.sampled_from(paths))
        op = draw(
            st.sampled_from(["replace", "scale", "delete", "add", "repeat", "distinct", "empty"])
        )
        if op == "replace" and path:
            _set(doc, path, draw(EVIL))
        elif op == "scale" and path and isinstance(value, (int, float)) and abs(value) < 1e300:
            factor = draw(st.sampled_from([-1, 0, 1e-9, 1e-3, 0.5, 1.01, 2, 1e3, 1e6, 1e12]))
            _set(doc, path, value * factor)
        elif op == "delete" and path and isinstance(doc, dict):
            parent = doc
            for p in path[:-1]:
                parent = parent[p]
            if isinstance(parent, dict):
                del parent[path[-1]]
            else:
                parent.pop(path[-1])
        elif op == "add" and isinstance(value, dict):
            value[draw(st.sampled_from(ODD_KEYS))] = draw(EVIL)
        elif op == "repeat" and isinstance(value, list) and value:
            value.extend([value[-1]] * draw(st.sampled_from([1, 10, 3000])))
        elif op == "distinct" and path and path[-1] == "actors" and isinstance(value, list):
            # Many actors with distinct ids: loads, or is refused by the limits.
            first = value[0] if value and isinstance(value[0], dict) else {"waypoints": [[0, 1, 1]]}
            n = draw(st.sampled_from([2, 50, 2000]))
            value[:] = [{**first, "id": f"x{k}"} for k in range(n)]
        elif op == "empty" and isinstance(value, (list, dict)):
            value.clear()
    return doc


# --------------------------------------------------------------------------- properties
@settings(max_examples=300)
@given(doc=mutated_scenes())
@example(doc={**BASE_SCENE, "time": {"dt": 5e-324}})
@example(doc={**BASE_SCENE, "time": {"replan_every": 1e-10, "horizon": 1e-10}})
@example(doc={**BASE_SCENE, "map": {"cell_size": 1e308, "rows": BASE_SCENE["map"]["rows"]}})
@example(doc={**BASE_SCENE, "viewpoints": {"yaw_bins": 10**12}})
@example(doc={**BASE_SCENE, "drones": {"starts": [[0.5, 0.5]], "radius": 10**400}})
@example(doc={**BASE_SCENE, "drones": {"starts": [[0.5, 0.5]], "a\nb": 1}})
@example(doc={**BASE_SCENE, "seed": _nested(60)})
# Found by the fuzz run: scaling a 400-digit integer overflowed in the strategy itself.
@example(doc={**BASE_SCENE, "seed": 10**400})
def test_mutated_scene_mappings_load_or_refuse(doc):
    _expect_outcome(lambda: parse_scene(doc, source="fuzz.yaml"), "fuzz.yaml")


@st.composite
def mutated_texts(draw):
    """A valid scene as YAML text, then mutated as bytes."""
    text = _yaml(draw(st.sampled_from(BASES)))
    lines = text.splitlines(keepends=True)
    op = draw(
        st.sampled_from(
            ["duplicate", "bytes", "truncate", "unicode", "alias", "bomb", "nest", "control"]
        )
    )
    n = draw(st.integers(0, len(lines) - 1))
    if op == "duplicate":
        lines.insert(n, lines[n])
    elif op == "truncate":
        lines = lines[:n]
    elif op == "unicode":
        extra = draw(st.text(min_size=1, max_size=8))
        lines[n] = lines[n].rstrip("\n") + extra + "\n"
    elif op == "alias":
        lines.insert(0, "x-anchor: &a [1, 2, 3]\n")
        lines[n] = re.sub(r": .*$", ": *a", lines[n], count=1)
    elif op == "bomb":
        width, levels = draw(st.integers(2, 12)), draw(st.integers(2, 9))
        bomb = [f"l0: &l0 [{', '.join(['lol'] * width)}]\n"]
        bomb += [f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * width)}]\n" for k in range(1, levels)]
        lines = bomb + lines
    elif op == "nest":
        depth = draw(st.integers(1, 400))
        lines[n] = re.sub(r": .*$", ": " + "[" * depth + "1" + "]" * depth, lines[n], count=1)
    elif op == "control":
        lines[n] = lines[n].rstrip("\n") + draw(st.sampled_from(["\x00", "\x07", "\x1b", "\ufffe"]))
        lines[n] += "\n"
    raw = "".join(lines).encode()
    if op == "bytes":
        at = draw(st.integers(0, max(len(raw) - 1, 0)))
        raw = raw[:at] + draw(st.binary(min_size=1, max_size=4)) + raw[at:]
    return raw


@settings(max_examples=200)
@given(raw=mutated_texts())
@example(raw=b"format: filmplan.scene/1\nname: x\nname: y\n")
@example(raw=b"seed: " + b"[" * 100_000)
@example(raw=b"seed: " + b"1" * 5000 + b"\n")
@example(raw=b"name: 2001-13-45\n")
@example(raw=b"name: !!bool maybe\n")
@example(raw=b"name: !!float abc\n")
@example(raw="name: \ud800\n".encode("utf-8", "surrogatepass"))
def test_mutated_scene_texts_load_or_refuse(raw):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.yaml"
        path.write_bytes(raw)
        _expect_outcome(lambda: load_scene(path), str(path))


@settings(max_examples=100)
@given(base=st.sampled_from(BASES), data=st.data())
def test_a_key_given_twice_is_always_refused(base, data):
    text = yaml.safe_dump(base, sort_keys=False, default_flow_style=False)
    lines = text.splitlines(keepends=True)
    keyed = [n for n, ln in enumerate(lines) if re.match(r"^\s*[a-z_]+:", ln)]
    n = data.draw(st.sampled_from(keyed))
    key = lines[n].split(":", 1)[0].strip()
    indent = lines[n][: len(lines[n]) - len(lines[n].lstrip())]
    lines.insert(n, f"{indent}{key}: 0\n")  # before it: the original may open a block
    with pytest.raises(
        SceneError, match=rf"^s\.yaml: \S*{key} is given twice \(lines \d+ and \d+\)"
    ):
        scene_module.yaml_document("".join(lines), "s.yaml")


@settings(max_examples=60)
@given(width=st.integers(1, 30), levels=st.integers(1, 12))
# Found by the fuzz run: no list is too big, the document as a whole is ("scene").
@example(width=5, levels=8)
def test_alias_bombs_are_refused_before_expansion(width, levels):
    lines = [f"l0: &l0 [{', '.join(['x'] * width)}]"]
    lines += [f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * width)}]" for k in range(1, levels)]
    expanded = 1 + sum(  # the document with every alias expanded
        1 + sum(width**j for j in range(1, k + 2)) for k in range(levels)
    )
    text = "\n".join(lines)
    if expanded > MAX_NODES:
        with pytest.raises(
            SceneError, match=r"^b\.yaml: (l\d+|scene) \(line \d+\) expands to \d+ YAML"
        ):
            scene_module.yaml_document(text, "b.yaml")
    else:
        assert len(scene_module.yaml_document(text, "b.yaml")) == levels


@settings(max_examples=60)
@given(depth=st.integers(1, 400), flow=st.booleans())
def test_deep_nesting_is_refused_at_the_bound(depth, flow):
    if flow:
        text = "a: " + "[" * depth + "]" * depth
    else:
        text = "".join(f"{'  ' * k}k{k}:\n" for k in range(depth)) + "  " * depth + "v"
    if depth > MAX_DEPTH:  # the deepest node is ``depth`` levels below the root
        with pytest.raises(
            SceneError,
            match=rf"^d\.yaml: \S+ \(line \d+\) is nested deeper than {MAX_DEPTH} levels",
        ):
            scene_module.yaml_document(text, "d.yaml")
    else:
        scene_module.yaml_document(text, "d.yaml")


@st.composite
def movingai_maps(draw):
    """A MovingAI map file (bytes), valid or broken in its header or body."""
    w, h = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    rows = ["".join(draw(st.sampled_from(".@TGSOW")) for _ in range(w)) for _ in range(h)]
    header = ["type octile", f"height {h}", f"width {w}", "map"]
    op = draw(
        st.sampled_from(
            [
                "ok",
                "crlf",
                "no-map",
                "bad-num",
                "absurd",
                "negative",
                "words",
                "short",
                "long",
                "missing",
                "symbol",
                "bytes",
                "long-header",
            ]
        )
    )
    if op == "no-map":
        header.remove("map")
    elif op == "bad-num":
        header[1] = f"height {draw(st.sampled_from(['x', '1.5', '', '1e3', '9' * 5000]))}"
    elif op == "absurd":
        header[1:3] = [
            f"height {10 ** draw(st.integers(5, 40))}",
            f"width {10 ** draw(st.integers(5, 40))}",
        ]
    elif op == "negative":
        header[1] = f"height {draw(st.integers(-5, 0))}"
    elif op == "words":
        header.insert(1, "type octile extra")
    elif op == "short" and w > 1:
        rows[draw(st.integers(0, h - 1))] = rows[0][:-1]
    elif op == "long":
        rows[draw(st.integers(0, h - 1))] += "." * draw(st.integers(1, 5))
    elif op == "missing":
        rows = rows[: draw(st.integers(0, h - 1))]
    elif op == "symbol":
        k = draw(st.integers(0, h - 1))
        rows[k] = draw(st.sampled_from("x# é\t")) + rows[k][1:]
    elif op == "long-header":
        header.insert(0, "c " + "x" * 1000)
    end = "\r\n" if op == "crlf" else "\n"
    raw = (end.join(header + rows) + end).encode()
    if op == "bytes":
        at = draw(st.integers(0, len(raw) - 1))
        raw = raw[:at] + draw(st.sampled_from([b"\xff", b"\xc3", b"\x00", b"\xe2\x82"])) + raw[at:]
    return raw


@settings(max_examples=150)
@given(raw=movingai_maps())
@example(raw=b"type octile\nheight 100000\nwidth 100000\nmap\n....\n")
def test_movingai_maps_read_or_refuse(raw):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.map"
        path.write_bytes(raw)
        try:
            grid = Grid.from_movingai(path)
        except SceneError as exc:
            assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc)
        else:
            assert grid.width >= 1 and grid.height >= 1
        # The same file as a scene's map.file: loads, or one line naming map.file.
        doc = copy.deepcopy(BASE_SCENE)
        doc["map"] = {"file": "m.map"}
        doc["drones"]["starts"] = [[0.5, 0.5]]
        doc["actors"] = [{"id": "a1", "waypoints": [[0, 0.5, 0.5]]}]
        scene_path = Path(tmp) / "s.yaml"
        scene_path.write_text(_yaml(doc))
        out = _expect_outcome(lambda: load_scene(scene_path), str(scene_path))
        assert isinstance(out, str) or out.grid.width >= 1


@st.composite
def scenarios(draw):
    """A ``.scen`` file for the 8 x 8 empty map: rows valid or broken."""
    rows = ["version 1"]
    for _ in range(draw(st.integers(0, 4))):
        cols = ["0", "empty-8-8.map", "8", "8"] + [str(draw(st.integers(0, 7))) for _ in range(4)]
        cols.append("3.5")
        op = draw(st.sampled_from(["ok", "few", "many", "text", "float", "out", "nan", "neg"]))
        if op == "few":
            cols = cols[: draw(st.integers(0, 8))]
        elif op == "many":
            cols.append("1")
        elif op == "text":
            cols[draw(st.integers(4, 8))] = draw(st.sampled_from(["x", "", "1e3", "٣"]))
        elif op == "float":
            cols[draw(st.integers(4, 7))] = "1.5"
        elif op == "out":
            cols[draw(st.integers(4, 7))] = str(draw(st.sampled_from([-1, 8, 100, 10**50])))
        elif op in ("nan", "neg"):
            cols[8] = "nan" if op == "nan" else "-2"
        rows.append("\t".join(cols))
    if draw(st.booleans()):
        rows[0] = draw(st.sampled_from(["version 2", "", "version", "VERSION 1"]))
    raw = ("\n".join(rows) + "\n").encode()
    if draw(st.integers(0, 5)) == 0:
        raw += b"\xff\xfe"
    return raw


@settings(max_examples=100)
@given(raw=scenarios(), k=st.integers(-1, 6))
def test_scenarios_read_or_refuse(raw, k):
    from filmplan.mapf.movingai import BENCHMARK_DIR

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.scen"
        path.write_bytes(raw)
        try:
            out = run_mapf(BENCHMARK_DIR / "empty-8-8.map", path, k, solver="prioritized")
        except SceneError as exc:
            assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc), str(exc)
        else:
            assert out["agents"] == k


@st.composite
def broken_scene_files(draw):
    """A scene file that is certainly refused (a key twice, a bad byte, a wrong type)."""
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    how = draw(st.sampled_from(["twice", "byte", "type", "bomb", "drone-in-actor"]))
    if how == "type":
        doc["drones"]["radius"] = draw(st.sampled_from(["big", None, [1], float("nan"), -1]))
    if how == "drone-in-actor":
        t, x, y = doc["actors"][0]["waypoints"][0]
        doc["drones"]["starts"][0] = [x, y]
    raw = _yaml(doc).encode()
    if how == "twice":
        raw = raw.replace(b"drones:\n", b"drones:\n  radius: 0.2\n  radius: 0.25\n", 1)
    elif how == "byte":
        raw = raw.replace(b"\nname: ", b"\nname: \xff", 1)
    elif how == "bomb":
        raw = (
            b"l0: &l0 [a, a, a, a, a, a, a, a, a, a]\n"
            + b"".join(
                b"l%d: &l%d [%s]\n" % (k, k, b", ".join([b"*l%d" % (k - 1)] * 10))
                for k in range(1, 7)
            )
            + raw
        )
    return raw


@settings(max_examples=25)
@given(raw=broken_scene_files())
def test_broken_scenes_through_the_cli_exit_2_with_one_line(raw):
    with tempfile.TemporaryDirectory() as tmp:
        path, out = Path(tmp) / "bad.yaml", Path(tmp) / "out"
        path.write_bytes(raw)
        err, std = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            assert main(["plan", str(path), "--out", str(out), "--no-png"]) == 2
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"filmplan: error: {path}: "), lines
        assert std.getvalue() == "" and not out.exists()


@settings(max_examples=6)
@given(
    dt=st.sampled_from([0.25, 0.5]),
    radius=st.sampled_from([0.05, 0.25, 0.35]),
    speed=st.sampled_from([2.0, 4.0, 50.0]),
    accel=st.sampled_from([0.5, 3.0, 100.0]),
    actor_radius=st.sampled_from([0.1, 0.3, 1.5]),
    start=st.sampled_from([[3.5, 3.5], [2.5, 2.5], [6.5, 2.5], [0.5, 3.5]]),
)
def test_tiny_valid_mutations_load_and_plan(dt, radius, speed, accel, actor_radius, start):
    from filmplan.pipeline import plan

    doc = copy.deepcopy(BASE_SCENE)
    doc["drones"].update(radius=radius, max_speed=speed, max_accel=accel)
    doc["drones"]["starts"][0] = start
    doc["actors"][0]["radius"] = actor_radius
    doc["time"] = {"dt": dt, "horizon": 2.0, "replan_every": 1.0, "duration": 2.0}
    out = _expect_outcome(lambda: parse_scene(doc, source="tiny.yaml"), "tiny.yaml")
    if isinstance(out, str):
        return
    planned = plan(out)
    assert planned.drones.shape[0] == out.drones.count
    assert np.isfinite(planned.drones).all()


# --------------------------------------------------------------------------- pinned rules
def _write(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def _scene_text(**changes) -> str:
    doc = copy.deepcopy(BASE_SCENE)
    doc.update(changes)
    return _yaml(doc)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "format: filmplan.scene/1\nname: a\nname: b\n",
            r": name is given twice \(lines 2 and 3\): YAML would keep only the last, so a "
            r"typo would go unseen \(filmplan rule: each key once per mapping\)$",
        ),
        (
            "drones:\n  radius: 0.2\n  starts: [[0.5, 0.5]]\n  radius: 0.3\n",
            r": drones.radius is given twice \(lines 2 and 4\)",
        ),
        ("camera: {fov_deg: 90, fov_deg: 80}\n", r": camera.fov_deg is given twice \(line 1\)"),
        (
            "actors:\n  - id: a1\n    id: a2\n",
            r": actors\[0\].id is given twice \(lines 2 and 3\)",
        ),
        ("1: a\n1: b\n", r": 1 is given twice"),
    ],
)
def test_duplicate_keys_are_refused(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(SceneError, match=re.escape(str(path)) + message):
        load_scene(path)


def test_merge_keys_may_override_what_they_merge(tmp_path, scene_dict):
    text = "base: &b {radius: 0.2, max_speed: 2.0}\n" + _yaml(scene_dict).replace(
        "drones:\n", "drones:\n  <<: *b\n  radius: 0.25\n", 1
    )
    data = scene_module.yaml_document(text, "m.yaml")
    assert data["drones"]["radius"] == 0.25 and data["drones"]["max_speed"] == 2.0


BILLION_LAUGHS = "\n".join(
    ['lol0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    + [f"lol{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 10)}]" for k in range(1, 9)]
)


def test_billion_laughs_is_refused_before_it_is_expanded(tmp_path):
    path = _write(tmp_path, BILLION_LAUGHS + "\n" + _scene_text())
    with pytest.raises(
        SceneError,
        match=re.escape(str(path)) + r": lol5 \(line 6\) expands to 1111111 YAML nodes with its "
        r"aliases, more than 500000 \(filmplan rule against alias bombs\)$",
    ):
        load_scene(path)


def test_a_recursive_alias_is_refused(tmp_path):
    path = _write(tmp_path, "seed: &a [1, *a]\n")
    with pytest.raises(
        SceneError,
        match=r"s.yaml: seed\[1\] \(line 1\) is an alias of a collection that contains it",
    ):
        load_scene(path)


def test_aliases_within_the_bound_load(tmp_path, scene_dict):
    text = _yaml(scene_dict).replace("starts:\n", "starts: &s\n", 1)
    path = _write(tmp_path, text + "camera: {fov_deg: 90}\n")
    assert load_scene(path).drones.count == 2


@pytest.mark.parametrize("depth", [MAX_DEPTH + 1, 100_000])
def test_deep_nesting_is_refused(tmp_path, depth):
    path = _write(tmp_path, "format: filmplan.scene/1\nseed: " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(
        SceneError,
        match=re.escape(str(path))
        + rf": seed(\[0\]){{{MAX_DEPTH}}} \(line 2\) is nested deeper than {MAX_DEPTH} levels \(filmplan rule\)$",
    ):
        load_scene(path)


def test_too_many_nodes_are_refused(monkeypatch, tmp_path):
    monkeypatch.setattr(scene_module, "MAX_NODES", 1000)
    path = _write(tmp_path, "seed: [" + ", ".join(["0"] * 2000) + "]\n")
    with pytest.raises(
        SceneError,
        match=re.escape(str(path))
        + r": seed\[997\] \(line 1\) makes the document longer than 1000 YAML nodes",
    ):
        load_scene(path)


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        (
            b"format: filmplan.scene/1\nname: caf\xe9\n",
            r": line 2 is not UTF-8 text \(byte 34 is 0xe9; filmplan reads YAML files as UTF-8\)$",
        ),
        (
            b"format: filmplan.scene/1\nname: \xff\n",
            r": line 2 is not UTF-8 text \(byte 31 is 0xff",
        ),
        (
            b"name: a\x07b\n",
            r": line 1 holds character #x0007, which YAML does not allow \(special characters are not allowed\)$",
        ),
        (
            b"seed: " + b"7" * 101 + b"\n",
            r": seed \(line 1\) is an integer literal of 101 characters, more than 100 \(filmplan rule\)$",
        ),
        (
            b"name: 2001-13-45\n",
            r": name \(line 1\) '2001-13-45' cannot be read as timestamp \(month must be in 1..12\)$",
        ),
        (b"name: !!bool maybe\n", r": name \(line 1\) 'maybe' cannot be read as bool"),
        (b"format: [unclosed\n", r": line 2 expected ',' or '\]', but got '<stream end>'$"),
    ],
)
def test_bytes_and_scalars_yaml_cannot_read(tmp_path, raw, message):
    path = _write(tmp_path, raw)
    with pytest.raises(SceneError, match=re.escape(str(path)) + message):
        load_scene(path)


def test_utf16_with_a_byte_order_mark_loads(tmp_path, scene_dict):
    path = _write(tmp_path, _yaml({**scene_dict, "name": "ünï"}).encode("utf-16"))
    with pytest.raises(SceneError, match=r"name must match \[a-z0-9._-\]\+, got 'ünï'"):
        load_scene(path)
    path = _write(tmp_path, _yaml(scene_dict).encode("utf-16"))
    assert load_scene(path).name == "tiny"


def test_unicode_keys_and_values_stay_on_one_line(scene_dict):
    scene_dict["drones"]["fa\u2028st"] = 1
    with pytest.raises(
        SceneError, match=r"^u.yaml: drones.'fa\\u2028st' is not a known key"
    ) as info:
        parse_scene(scene_dict, source="u.yaml")
    assert len(str(info.value).splitlines()) == 1


def test_a_file_too_large_is_refused_unread(tmp_path):
    path = _write(tmp_path, b"#" * (MAX_FILE_BYTES + 1))
    with pytest.raises(
        SceneError,
        match=re.escape(str(path))
        + r": file is larger than 8 MiB, the most filmplan reads as a scene file",
    ):
        load_scene(path)


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_an_endless_file_is_refused_unread():
    with pytest.raises(SceneError, match=r"^/dev/zero: file is larger than 8 MiB"):
        load_scene("/dev/zero")


def test_a_folder_as_the_scene_file(tmp_path):
    with pytest.raises(
        SceneError, match=re.escape(str(tmp_path)) + r": cannot read scene file \(Is a directory\)"
    ):
        load_scene(tmp_path)


# --------------------------------------------------------------------------- map.file
def _map_scene(tmp_path, file, **kw):
    doc = copy.deepcopy(BASE_SCENE)
    doc["map"] = {"file": file}
    return _write(tmp_path, _yaml(doc), **kw)


MAP_TEXT = "type octile\nheight 4\nwidth 8\nmap\n" + "\n".join(BASE_SCENE["map"]["rows"]) + "\n"


def test_map_file_is_read_relative_to_the_scene_folder(tmp_path, monkeypatch):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "m.map").write_text(MAP_TEXT)
    path = _map_scene(tmp_path, "maps/../maps/m.map")
    monkeypatch.chdir("/")
    assert load_scene(path).grid.blocked.sum() == 2


@pytest.mark.parametrize("file", ["../m.map", "maps/../../m.map", "/etc/passwd", ".."])
def test_map_file_outside_the_scene_folder_is_refused(tmp_path, file):
    inner = tmp_path / "scene"
    inner.mkdir()
    (tmp_path / "m.map").write_text(MAP_TEXT)
    path = _map_scene(inner, file)
    with pytest.raises(
        SceneError,
        match=re.escape(f"{path}: map.file {file!r} lies outside the scene's folder")
        + r" .* \(filmplan rule: a scene reads only files in its own folder and below, by relative paths\)$",
    ):
        load_scene(path)


def test_map_file_that_is_a_folder_is_refused(tmp_path):
    (tmp_path / "maps").mkdir()
    path = _map_scene(tmp_path, "maps")
    with pytest.raises(
        SceneError, match=r"s.yaml: map.file 'maps' is a folder, not a MovingAI .map file"
    ):
        load_scene(path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX only")
def test_map_file_that_is_a_pipe_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "m.map")
    path = _map_scene(tmp_path, "m.map")
    with pytest.raises(SceneError, match=r"s.yaml: map.file 'm.map' is not a regular file"):
        load_scene(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("type octile\nheight 2\nwidth 3\n", r"no 'map' line before the map body"),
        (
            "type octile extra\nheight 2\nwidth 3\nmap\n...\n...\n",
            r"line 1: header line must be 'key value'",
        ),
        ("type octile\nheight two\nwidth 3\nmap\n", r"header needs integer 'height' and 'width'"),
        (
            "type octile\nheight 0\nwidth 3\nmap\n",
            r"header 'height' and 'width' must be at least 1, got height 0, width 3",
        ),
        (
            "type octile\nheight 2\nwidth 3\nmap\n...\n..\n",
            r"body must be 2 rows of 3 symbols \(line 6 has 2 symbols\)",
        ),
        (
            "type octile\nheight 2\nwidth 3\nmap\n...\n.....\n",
            r"body must be 2 rows of 3 symbols \(line 6 has 5 symbols\)",
        ),
        (
            "type octile\nheight 3\nwidth 3\nmap\n...\n...\n",
            r"body must be 3 rows of 3 symbols \(line 7 has no row\)",
        ),
        ("type octile\nheight 1\nwidth 3\nmap\n.x.\n", r"unknown map symbols \['x'\]"),
        ("c " + "x" * 300 + "\n", r"line 1: header line longer than 256 characters"),
        (
            "type octile\nheight 100000\nwidth 100000\nmap\n",
            r"map of 100000 x 100000 = 10000000000 cells is larger than the 16777216 cells filmplan reads from a MovingAI file",
        ),
    ],
)
def test_malformed_movingai_maps(tmp_path, text, message):
    path = _write(tmp_path, text, name="bad.map")
    with pytest.raises(SceneError, match=re.escape(str(path)) + ": " + message):
        Grid.from_movingai(path)


def test_movingai_map_not_utf8_and_crlf(tmp_path):
    path = _write(tmp_path, b"type octile\nheight 1\nwidth 3\nmap\n.\xff.\n", name="bad.map")
    with pytest.raises(SceneError, match=r"bad.map: line 5 is not UTF-8 text \(0xff at column 2\)"):
        Grid.from_movingai(path)
    path = _write(tmp_path, MAP_TEXT.replace("\n", "\r\n"), name="crlf.map")
    assert Grid.from_movingai(path).blocked.sum() == 2


def test_an_absurd_map_file_in_a_scene_is_refused_by_the_limits(tmp_path):
    _write(tmp_path, "type octile\nheight 100000\nwidth 100000\nmap\n", name="big.map")
    path = _map_scene(tmp_path, "big.map")
    with pytest.raises(
        SceneError,
        match=re.escape(str(path)) + r": planner.limits.max_memory_gb exceeded: estimated peak "
        r"memory [\d.e+]+ GB is above the limit 8 GB \(map.file \(100000 x 100000\); most of it grid",
    ):
        load_scene(path)


@pytest.mark.parametrize(
    ("text", "k", "message"),
    [
        (
            "version 1\n0\tm\t8\t8\t0\t0\t1\t1\tnan\n",
            1,
            r"line 2: optimal length must be a finite number >= 0, got 'nan'",
        ),
        (
            "version 1\n0\tm\t8\t8\t0\t0\t1\t1\t-1\n",
            1,
            r"line 2: optimal length must be a finite number >= 0, got '-1'",
        ),
        (
            "version 1\n0\tm\t8\t8\t0\t0\t1\t1\t1\t9\n",
            1,
            r"line 2: expected 9 tab-separated columns, got 10",
        ),
        (
            "version 1\n0\tm\t8\t8\t0\t0.5\t1\t1\t1\n",
            1,
            r"line 2: start, goal and length must be numbers",
        ),
        (
            "version 1\n\n\n0\tm\t8\t8\t0\tx\t1\t1\t1\n",
            1,
            r"line 4: start, goal and length must be numbers",
        ),
        ("version 1\n0\tm\t8\t8\t0\t0\t1\t1\t1\n\xff\n", 2, r"line 3: not UTF-8 text"),
        ("version 1\n" + "x" * 5000 + "\n", 1, r"line 2: longer than 4096 characters"),
        ("", 1, r"line 1: scenario must start with 'version 1'"),
    ],
)
def test_malformed_scenarios(tmp_path, text, k, message):
    path = tmp_path / "bad.scen"
    path.write_bytes(
        text.encode("utf-8", "surrogateescape") if "\xff" not in text else text.encode("latin-1")
    )
    with pytest.raises(SceneError, match=re.escape(str(path)) + ": " + message):
        read_scenario(path, k)


def test_scenario_coordinates_outside_the_map(tmp_path):
    from filmplan.mapf.movingai import BENCHMARK_DIR

    path = tmp_path / "out.scen"
    path.write_text("version 1\n0\tm\t8\t8\t0\t0\t1\t1\t1\n0\tm\t8\t8\t9\t0\t1\t1\t1\n")
    with pytest.raises(
        SceneError,
        match=re.escape(str(path)) + r": agent 1: start \(9, 0\) is outside the map or blocked",
    ):
        run_mapf(BENCHMARK_DIR / "empty-8-8.map", path, 2)


# --------------------------------------------------------------------------- drone in actor
def test_a_drone_starting_inside_an_actor_is_refused(scene_dict):
    scene_dict["drones"]["starts"].append([3.7, 3.5])
    with pytest.raises(
        SceneError,
        match=r"^s.yaml: drones.starts\[2\] \(3.7, 3.5\) is 0.2 m from actor 'a1' \(actors\[0\]\) at "
        r"t = 0, closer than drones.radius \+ actors\[0\].radius = 0.55 m: a plan cannot start "
        r"in a collision \(filmplan rule\)$",
    ):
        parse_scene(scene_dict, source="s.yaml")


def test_drone_in_actor_uses_the_actors_held_first_position(scene_dict):
    scene_dict["actors"].append(
        {"id": "late", "radius": 1.0, "waypoints": [[5, 0.9, 0.9], [9, 5.5, 2.5]]}
    )
    with pytest.raises(
        SceneError,
        match=r"drones.starts\[0\] \(0.5, 0.5\) is 0.566 m from actor 'late' \(actors\[1\]\)",
    ):
        parse_scene(scene_dict, source="s.yaml")
    scene_dict["actors"][1]["radius"] = 0.3  # 0.566 m > 0.25 + 0.3: clear
    assert len(parse_scene(scene_dict).actors) == 2


def test_a_drone_just_clear_of_an_actor_loads(scene_dict):
    scene_dict["drones"]["starts"].append([4.1, 3.5])  # 0.6 m > 0.55 m
    assert parse_scene(scene_dict).drones.count == 3


def test_shipped_and_generated_scenes_still_load():
    for path in SHIPPED:
        assert load_scene(path).drones.count >= 1
    for seed in range(12):
        for drones, actors, density, size in ((3, 2, 0.1, 12), (6, 4, 0.2, 16), (10, 8, 0.05, 20)):
            sc = random_scene(drones, actors, density, size=size, seed=seed)
            again = parse_scene(scene_to_dict(sc), source="generated")
            assert again.drones.count == drones


# --------------------------------------------------------------------------- limits
def _fifty_by_fifty(duration=4.0):
    # Drawn for a 4 s shot (the actors' routes are separated over it), then lengthened:
    # the actors hold their last places.
    doc = scene_to_dict(random_scene(50, 50, 0.05, size=64, seed=1, time=TimeSettings(duration=4)))
    doc["time"]["duration"] = duration
    return doc


def test_the_defaults_accept_fifty_drones_and_fifty_actors_on_64x64():
    sc = parse_scene(_fifty_by_fifty(30.0), source="big.yaml")
    assert sc.drones.count == 50 and len(sc.actors) == 50 and sc.grid.n_vertices == 64 * 64


_MEM = r"planner.limits.max_memory_gb exceeded: estimated peak memory [\d.e+]+ GB is above the limit 8 GB "
_TIME = r"planner.limits.max_time_s exceeded: estimated planning time [\d.e+]+ s \([\d.e+]+ \w+\) is above the limit 3600 s "


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda d: d.update(map={"random": {"width": 100_000, "height": 100_000}}),
            _MEM
            + r"\(map.random \(100000 x 100000\); most of it grid: [\d.e+]+ GB\); make the scene "
            r"smaller or raise the limit \(planner.limits in the scene, or filmplan plan "
            r"--max-memory-gb, --max-time-s, --no-limits; docs/limits.md\)$",
        ),
        (
            lambda d: d.update(
                map={"random": {"width": 128, "height": 128}},
                drones={"starts": [[k + 0.5, 0.5] for k in range(20)]},
                actors=[
                    {"id": f"a{k}", "waypoints": [[0, 0.5 + k % 128, 64.5 + k // 128 % 60]]}
                    for k in range(10_000)
                ],
                time={"duration": 30.0},
            ),
            _MEM + r"\(16384 map cells, 20 drones, 10000 actors, .*; most of it assignment",
        ),
        (
            lambda d: d.update(
                time={"dt": 1e-6, "horizon": 10.0, "duration": 6.0},
                drones={**d["drones"], "max_speed": 2e6},
            ),
            _MEM
            + r"\(32 map cells, 2 drones, 1 actors, 6e\+06 steps, 3 re-plans of 1e\+07 horizon steps, .*; most of it horizon",
        ),
        (
            lambda d: d.update(time={"duration": 1e9}),
            _MEM
            + r"\(32 map cells, 2 drones, 1 actors, 2e\+09 steps, 5e\+08 re-plans .*; most of it samples",
        ),
        (
            lambda d: d.update(time={"duration": 1e5, "replan_every": 0.5}),
            _TIME + r"\(32 map cells, 2 drones, 1 actors, 200000 steps, 200000 re-plans",
        ),
    ],
)
def test_scenes_too_big_are_refused_with_the_estimate(scene_dict, edit, message):
    edit(scene_dict)
    with pytest.raises(SceneError, match=r"^big.yaml: " + message) as info:
        parse_scene(scene_dict, source="big.yaml")
    assert "\n" not in str(info.value)


def test_a_long_fifty_drone_shot_is_refused_on_time():
    doc = _fifty_by_fifty(3600.0)
    with pytest.raises(
        SceneError,
        match=r"^big.yaml: "
        + _TIME.replace("3600 s ", r"3600 s \(4096 map cells, 50 drones, 50 actors"),
    ):
        parse_scene(doc, source="big.yaml")


def test_limits_can_be_raised_or_lifted(scene_dict):
    scene_dict["time"] = {"duration": 1e9}
    lifted = {"max_memory_gb": None, "max_time_s": None}
    assert parse_scene(scene_dict, limits=lifted).time.duration == 1e9
    scene_dict["planner"] = {"limits": False}
    sc = parse_scene(scene_dict)
    assert sc.limits == Limits(max_memory_gb=None, max_time_s=None)
    assert parse_scene(scene_to_dict(sc)).limits == sc.limits  # the round trip keeps them
    scene_dict["planner"] = {"limits": {"max_memory_gb": None, "max_time_s": 1e12}}
    assert parse_scene(scene_dict).limits.max_time_s == 1e12
    with pytest.raises(SceneError, match="planner.limits.max_memory_gb exceeded"):
        parse_scene(scene_dict, limits={"max_memory_gb": 8.0})


@pytest.mark.parametrize(
    ("limits", "message"),
    [
        (
            {"max_time_s": 1},
            r"^s.yaml: planner.limits.max_time_s exceeded: estimated planning time [\d.]+ s is above the limit 1 s",
        ),
        (
            {"max_memory_gb": 0.01},
            r"^s.yaml: planner.limits.max_memory_gb exceeded: .* above the limit 0.01 GB",
        ),
        (
            {"max_gb": 1},
            r"^s.yaml: planner.limits.max_gb is not a known key \(allowed: max_memory_gb, max_time_s\)$",
        ),
        ({"max_time_s": -1}, r"^s.yaml: planner.limits.max_time_s must be positive, got -1$"),
        (
            {"max_time_s": "1 h"},
            r"^s.yaml: planner.limits.max_time_s must be a finite number, got '1 h'$",
        ),
        ("none", r"^s.yaml: planner.limits must be a mapping, got str$"),
        (
            {"max_time_s": 10},
            r"^s.yaml: planner.cbs_time_limit 20 s is above planner.limits.max_time_s 10 s",
        ),
    ],
)
def test_limits_in_the_scene_are_checked(scene_dict, limits, message):
    scene_dict["planner"] = {"limits": limits}
    with pytest.raises(SceneError, match=message):
        parse_scene(scene_dict, source="s.yaml")


def test_cli_limit_flags(tmp_path, scene_dict, capsys):
    scene_dict["time"] = {"duration": 2.0, "horizon": 2.0, "replan_every": 1.0}
    path = _write(tmp_path, _yaml(scene_dict))
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out), "--no-png", "--max-time-s", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        f"filmplan: error: {path}: planner.limits.max_time_s exceeded: "
    )
    assert not out.exists()
    assert main(["plan", str(path), "--out", str(out), "--max-memory-gb", "-3"]) == 2
    assert (
        capsys.readouterr().err.strip()
        == "filmplan: error: --max-memory-gb must be a positive number, got -3"
    )
    scene_dict["planner"] = {"limits": {"max_time_s": 0.5}, "cbs_time_limit": 0.1}
    path = _write(tmp_path, _yaml(scene_dict))
    assert main(["plan", str(path), "--out", str(out), "--no-png"]) == 2
    capsys.readouterr()
    assert main(["plan", str(path), "--out", str(out), "--no-png", "--no-limits"]) == 0
    assert (out / "plan.json").exists()
