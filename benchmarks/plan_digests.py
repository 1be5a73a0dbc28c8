"""Fingerprints of the plans of a fixed set of scenes, to prove a refactoring exact.

Plans the packaged demo scene, every scene in ``tests/scenes/`` and the first
``--seeds`` seeds of every run of the Table 1 batch (``benchmarks/batch/table1.yaml``),
and prints the SHA-256 of each plan document with its timing keys
(:data:`filmplan.planfile.TIMING_KEYS`) removed: two runs of the same code give the same
digests, so a change meant to be exact must leave every one unchanged. A plan in which
a wall-clock limit fired (the assignment's time limit, a route search's) is marked: its
digest may differ between runs of the same code on a loaded machine, and it proves
nothing either way.

Usage::

    python benchmarks/plan_digests.py --save results/architecture/plan_digests.json
    python benchmarks/plan_digests.py --check results/architecture/plan_digests.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import sys
from pathlib import Path
from typing import Any

from filmplan.batch import load_config, run_scene
from filmplan.pipeline import plan
from filmplan.planfile import TIMING_KEYS, plan_to_dict
from filmplan.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "filmplan" / "data" / "demo.yaml"
SCENES = ROOT / "tests" / "scenes"
TABLE1 = ROOT / "benchmarks" / "batch" / "table1.yaml"


def _untimed(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _untimed(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_untimed(v) for v in obj]
    return obj


def _limit_fired(doc: dict) -> bool:
    """Whether a wall-clock limit decided part of the plan."""
    for rp in doc["replans"]:
        if str(rp["assignment"]["status"]).startswith("user_limit"):
            return True
        mapf = rp.get("mapf") or {}
        if "time_limit" in (mapf.get("status"), mapf.get("fallback_from")):
            return True
    return False


def cases(seeds: int) -> list[str]:
    """The names of the cases: ``demo``, ``scene:<file>``, ``table1:<run id>``."""
    names = ["demo"] + [f"scene:{p.name}" for p in sorted(SCENES.glob("*.yaml"))]
    cfg = load_config(TABLE1)
    keep = set(sorted({r.seed for r in cfg.runs()})[:seeds])
    return names + [f"table1:{r.run_id}" for r in cfg.runs() if r.seed in keep]


def digest(name: str) -> tuple[str, str, bool]:
    """``(name, sha256, limit fired)`` of one case's plan."""
    if name == "demo":
        scene = load_scene(DEMO)
    elif name.startswith("scene:"):
        scene = load_scene(SCENES / name.removeprefix("scene:"))
    else:
        run_id = name.removeprefix("table1:")
        (run,) = [r for r in load_config(TABLE1).runs() if r.run_id == run_id]
        scene = run_scene(run)
    doc = plan_to_dict(plan(scene))
    text = json.dumps(_untimed(doc), sort_keys=True, separators=(",", ":"))
    return name, hashlib.sha256(text.encode()).hexdigest(), _limit_fired(doc)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2, help="Table 1 seeds per run (default 2)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--save", type=Path, help="write the digests to this JSON file")
    ap.add_argument("--check", type=Path, help="compare with the digests in this JSON file")
    args = ap.parse_args(argv)
    names = cases(args.seeds)
    with mp.Pool(args.workers) as pool:
        rows = pool.map(digest, names)
    now = {n: {"sha256": h, "limit_fired": fired} for n, h, fired in rows}
    for n, h, fired in rows:
        print(f"{h[:16]}  {'LIMIT ' if fired else ''}{n}")
    if args.save:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        args.save.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
    if args.check:
        before = json.loads(args.check.read_text())
        changed = [n for n in now if n in before and before[n]["sha256"] != now[n]["sha256"]]
        missing = sorted(set(before) ^ set(now))
        fired = [n for n in now if now[n]["limit_fired"] or before.get(n, {}).get("limit_fired")]
        print(
            f"{len(now) - len(changed)} of {len(now)} plans unchanged; changed: "
            f"{', '.join(changed) or 'none'}; not in both: {', '.join(missing) or 'none'}; "
            f"a wall-clock limit fired in: {', '.join(fired) or 'none'}"
        )
        return 1 if changed or missing else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
