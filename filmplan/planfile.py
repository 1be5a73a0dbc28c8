"""The plan file: ``filmplan.plan/1`` (docs/formats/plan.md), written atomically.

filmplan writes every key of the spec and a few more, documented in
``docs/plan-extensions.md``: per-re-plan records (``replans``), the planner settings, and
extra metrics. Timing figures live only under keys named ``*_time_s``, ``runtime_s``
and ``timing``, so two runs of one scene differ in nothing else.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from filmplan.atomic import write_text_atomic
from filmplan.pipeline import DIGITS, Plan

__all__ = [
    "FORMAT",
    "TIMING_KEYS",
    "plan_to_dict",
    "write_json_atomic",
    "write_text_atomic",
    "write_plan",
    "read_plan",
]

FORMAT = "filmplan.plan/1"
#: Keys that hold wall-clock figures (the only things two runs of one scene may differ in).
TIMING_KEYS = frozenset({"planning_time_s", "solve_time_s", "runtime_s", "timing"})


def _r(x: float) -> float:
    return round(float(x), DIGITS) + 0.0  # + 0.0 folds -0.0 into 0.0


def _clean(obj: Any) -> Any:
    """Round floats and make the document JSON-safe (no NaN or infinity)."""
    if isinstance(obj, float):
        return _r(obj) if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item"):  # numpy scalar
        return _clean(obj.item())
    return obj


def plan_to_dict(p: Plan) -> dict:
    """The plan as a ``filmplan.plan/1`` document (a JSON-ready dict)."""
    sc = p.scene
    ids = sc.drones.ids
    actor_ids = [a.id for a in sc.actors]
    assignments = []
    replans = []
    for rp in p.execution.replans:
        a = rp.assignment
        for d, did in enumerate(ids):
            vp, actor = a.viewpoint[d], a.actor[d]
            entry: dict[str, Any] = {
                "t": rp.t,
                "drone": did,
                "actor": None if actor is None else actor_ids[actor],
                "viewpoint": None if vp is None else list(vp.position),
            }
            if vp is not None:
                entry.update(
                    {"yaw": vp.yaw, "tilt": vp.tilt, "distance": vp.distance, "quality": vp.quality}
                )
            assignments.append(entry)
        replans.append(
            {
                "t": rp.t,
                "viewpoints": dataclasses.asdict(rp.viewpoints),
                "assignment": {
                    "method": a.method,
                    "status": a.status,
                    "objective": a.objective,
                    "cost": a.cost,
                    "covered": [actor_ids[i] for i in a.covered],
                    "solve_time_s": a.solve_time_s,
                },
                "mapf": dataclasses.asdict(rp.mapf),
                **({"trajectory": dataclasses.asdict(rp.trajectory)} if rp.trajectory else {}),
                "timing": rp.timing,
            }
        )
    doc = {
        "format": FORMAT,
        "scene": sc.name,
        "seed": sc.seed,
        "map": {"cell_size": sc.grid.cell_size, "rows": list(sc.grid.to_rows())},
        "camera": {
            "fov_deg": sc.camera.fov_deg,
            "min_range": sc.camera.min_range,
            "max_range": sc.camera.max_range,
        },
        "time": {
            "dt": sc.time.dt,
            "horizon": sc.time.horizon,
            "replan_every": sc.time.replan_every,
            "duration": sc.time.duration,
        },
        "planner": {
            "assignment": sc.planner.assignment,
            "routes": "cbs",
            "trajectory": "piecewise-linear" if p.execution.flights is None else "spline",
        },
        "drones": [
            {
                "id": did,
                "radius": sc.drones.radius,
                "max_speed": sc.drones.max_speed,
                "max_accel": sc.drones.max_accel,
                "altitude": list(sc.drones.altitude),
                "route": [list(sc.grid.cell(int(v))) for v in p.execution.routes[d]],
                "samples": p.drones[d].tolist(),
            }
            for d, did in enumerate(ids)
        ],
        "actors": [
            {"id": a.id, "radius": a.radius, "samples": p.actors[n].tolist()}
            for n, a in enumerate(sc.actors)
        ],
        "assignments": assignments,
        "replans": replans,
        "metrics": p.metrics,
    }
    return _clean(doc)


def write_json_atomic(doc: dict, path: str | Path) -> Path:
    """Write ``doc`` as JSON to ``path`` atomically (:func:`write_text_atomic`)."""
    return write_text_atomic(json.dumps(doc, separators=(",", ":"), sort_keys=False) + "\n", path)


def write_plan(p: Plan, out_dir: str | Path) -> Path:
    """Write ``out_dir/plan.json`` atomically and return its path."""
    return write_json_atomic(plan_to_dict(p), Path(out_dir) / "plan.json")


def read_plan(path: str | Path) -> dict:
    """Read a plan file back as a dict."""
    return json.loads(Path(path).read_text())
