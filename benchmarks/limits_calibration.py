"""Calibrate the resource estimate of ``filmplan.limits`` against measured runs.

Plans a fixed set of scenes (the shipped ones and random scenes from 2 drones on 16 x 16
cells to 50 drones and 50 actors on 64 x 64, maps up to 512 x 512, long shots, long
horizons, short steps, a big lattice), each in a fresh process, and measures the wall
time of ``filmplan.plan(scene)`` and the process's peak resident memory
(``getrusage`` ``ru_maxrss``, which includes the interpreter and the libraries). Prints
a Markdown table of the estimate against the measurement, and the ratio of the two.

``--fit`` refits ``filmplan.limits.TIME_COEFFICIENTS`` and ``MEMORY_COEFFICIENTS`` from
the measurements and prints them, to be copied into ``filmplan/limits.py``: time by
non-negative least squares on relative errors, stage by stage of ``Replan.timing`` (the
time outside the re-plans as one more stage), then all scaled so that the worst under-
and over-estimate of a run's time are the same factor; memory by the same least squares
on the peak, except the terms whose cost follows from the arrays they hold
(``lattice``, ``actor blocks``, ``shot``, ``samples``), which keep their
coefficients. Timings need a
quiet machine.

Usage::

    python benchmarks/limits_calibration.py --save results/limits/measurements.json \\
        --out results/limits/calibration.md
    python benchmarks/limits_calibration.py --load results/limits/measurements.json --fit
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: (name, case): a shipped scene file, or random_scene's arguments with time settings.
CASES: list[tuple[str, dict]] = [
    ("bottleneck.yaml", {"path": "tests/scenes/bottleneck.yaml"}),
    ("crossing.yaml", {"path": "tests/scenes/crossing.yaml"}),
    ("dense-20.yaml", {"path": "tests/scenes/dense-20.yaml"}),
    ("demo.yaml", {"path": "filmplan/data/demo.yaml"}),
    ("2d 1a 16x16", {"drones": 2, "actors": 1, "density": 0.1, "size": 16, "duration": 4}),
    ("10d 10a 32x32", {"drones": 10, "actors": 10, "density": 0.1, "size": 32, "duration": 4}),
    ("20d 20a 48x48", {"drones": 20, "actors": 20, "density": 0.1, "size": 48, "duration": 4}),
    ("50d 50a 64x64", {"drones": 50, "actors": 50, "density": 0.05, "size": 64, "duration": 4}),
    ("50d 10a 64x64", {"drones": 50, "actors": 10, "density": 0.05, "size": 64, "duration": 4}),
    ("10d 50a 64x64", {"drones": 10, "actors": 50, "density": 0.05, "size": 64, "duration": 4}),
    ("5d 5a 128x128", {"drones": 5, "actors": 5, "density": 0.1, "size": 128, "duration": 4}),
    ("20d 5a 128x128", {"drones": 20, "actors": 5, "density": 0.1, "size": 128, "duration": 4}),
    ("5d 5a 256x256", {"drones": 5, "actors": 5, "density": 0.1, "size": 256, "duration": 4}),
    ("2d 2a 512x512", {"drones": 2, "actors": 2, "density": 0.1, "size": 512, "duration": 2}),
    ("5d 3a 60 s", {"drones": 5, "actors": 3, "density": 0.1, "size": 32, "duration": 60}),
    (
        "5d 2a 300 s",
        {"drones": 5, "actors": 2, "density": 0.0, "size": 16, "duration": 300, "replan_every": 10},
    ),
    (
        "1d 1a 600 s",
        {"drones": 1, "actors": 1, "density": 0.0, "size": 16, "duration": 600, "replan_every": 10},
    ),
    (
        "5d 3a horizon 40 s",
        {
            "drones": 5,
            "actors": 3,
            "density": 0.1,
            "size": 32,
            "duration": 8,
            "horizon": 40,
            "replan_every": 4,
        },
    ),
    (
        "3d 2a horizon 80 s",
        {
            "drones": 3,
            "actors": 2,
            "density": 0.05,
            "size": 24,
            "duration": 4,
            "horizon": 80,
            "replan_every": 4,
        },
    ),
    (
        "5d 3a dt 0.25 s",
        {
            "drones": 5,
            "actors": 3,
            "density": 0.1,
            "size": 32,
            "duration": 8,
            "dt": 0.25,
            "max_speed": 4.0,
        },
    ),
    (
        "5d 3a 64 yaw bins",
        {"drones": 5, "actors": 3, "density": 0.1, "size": 32, "duration": 4, "yaw_bins": 64},
    ),
]

_TIME_KEYS = ("dt", "horizon", "replan_every", "duration")


def _scene(case: dict):
    from filmplan.generate import random_scene
    from filmplan.scene import Lattice, TimeSettings, load_scene

    if "path" in case:
        return load_scene(ROOT / case["path"])
    return random_scene(
        case["drones"],
        case["actors"],
        case["density"],
        size=case["size"],
        seed=case.get("seed", 1),
        time=TimeSettings(**{k: case[k] for k in _TIME_KEYS if k in case}),
        lattice=Lattice(yaw_bins=case["yaw_bins"]) if "yaw_bins" in case else None,
        max_speed=case.get("max_speed", 2.0),
    )


def measure_one(case: dict) -> dict:
    """Plan ``case`` in this process: wall time, peak memory, stage sums and sizes."""
    import resource
    from dataclasses import asdict

    from filmplan.limits import estimate_scene
    from filmplan.pipeline import plan

    scene = _scene(case)
    start = time.perf_counter()
    planned = plan(scene)
    wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    stages: dict[str, float] = {}
    for rp in planned.execution.replans:
        for k, v in rp.timing.items():
            stages[k] = stages.get(k, 0.0) + v
    est = estimate_scene(scene)
    return {
        "wall_s": wall,
        "peak_bytes": peak,
        "stages": stages,
        "sizes": asdict(est.sizes),
        "pairs_measured": sum(rp.assignment.n_variables for rp in planned.execution.replans),
    }


def measure(names: list[str] | None, repeat: int = 1) -> list[dict]:
    """Every case (or those named) measured in a fresh process each, ``repeat`` times:
    the fastest run is kept (on a shared machine the others are slowed by other work)."""
    rows = []
    for name, case in CASES:
        if names and name not in names:
            continue
        runs = []
        for _ in range(repeat):
            proc = subprocess.run(
                [sys.executable, __file__, "--one", json.dumps(case)],
                cwd=ROOT,
                capture_output=True,
                text=True,
                check=True,
            )
            runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        best = min(runs, key=lambda r: r["wall_s"])
        row = {"name": name, "case": case, "runs": len(runs), **best}
        rows.append(row)
        print(f"{name}: {row['wall_s']:.1f} s, {row['peak_bytes'] / 1e6:.0f} MB", file=sys.stderr)
    return rows


def _sizes(rows: list[dict]) -> list:
    """The sizes of each measured case, from the scene made again (so a change to
    ``filmplan.limits.scene_sizes`` is seen without measuring again)."""
    from filmplan.limits import scene_sizes

    return [scene_sizes(_scene(r["case"])) for r in rows]


def table(rows: list[dict]) -> str:
    """Markdown table: the estimate against the measurement for each case."""
    from filmplan.limits import estimate

    out = [
        "| scene | cells | drones | actors | steps | re-plans | est. time [s] | measured [s] "
        "| ratio | est. memory [MB] | measured [MB] | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    worst = [1.0, 1.0]
    for r, s in zip(rows, _sizes(rows), strict=True):
        e = estimate(s)
        rt, rm = e.time_s / r["wall_s"], e.memory_bytes / r["peak_bytes"]
        worst = [max(worst[0], rt, 1 / rt), max(worst[1], rm, 1 / rm)]
        out.append(
            f"| {r['name']} | {s.cells:.0f} | {s.drones:.0f} | {s.actors:.0f} | {s.steps:.0f} "
            f"| {s.replans:.0f} | {e.time_s:.1f} | {r['wall_s']:.1f} | {rt:.2f} "
            f"| {e.memory_bytes / 1e6:.0f} | {r['peak_bytes'] / 1e6:.0f} | {rm:.2f} |"
        )
    out.append("")
    out.append(
        f"Worst factor between estimate and measurement: time {worst[0]:.2f}x, "
        f"memory {worst[1]:.2f}x (ratio = estimate / measured)."
    )
    return "\n".join(out)


#: Time terms fitted on each stage of ``Replan.timing``; ``rest`` is the wall time
#: outside the re-plans (set-up, sampling, metrics). Each stage also gets a constant,
#: summed into the ``start`` term (imports happen in the first assignment and flight).
_STAGES = {
    "viewpoints": ("distance maps", "viewpoints"),
    "assignment": ("assignment",),
    "obstacles": ("actor blocks",),
    "routes": ("routes",),
    "trajectory": ("flights", "collision checks"),
    "rest": ("grid", "clearance", "metrics"),
}
#: Memory terms whose cost per unit follows from the arrays they hold: not refitted.
_FIXED_MEMORY = ("lattice", "actor blocks", "shot", "samples")


def _nnls_relative(features: list[list[float]], y: list[float]) -> list[float]:
    import numpy as np
    from scipy.optimize import nnls

    a = np.array(features, dtype=float)
    b = np.array(y, dtype=float)
    w = 1.0 / np.maximum(b, 1e-9)
    coef, _ = nnls(a * w[:, None], b * w)
    return [float(c) for c in coef]


def fit(rows: list[dict]) -> str:
    """Refitted coefficients, as dict literals to paste into ``filmplan/limits.py``."""
    from filmplan.limits import MEMORY_COEFFICIENTS, MEMORY_TERMS, TIME_TERMS

    feats = {name: f for name, _, f in TIME_TERMS}
    sizes = _sizes(rows)
    coef: dict[str, float] = {"start": 0.0}
    for stage, terms in _STAGES.items():
        if stage == "rest":
            y = [r["wall_s"] - r["stages"]["total"] for r in rows]
        else:
            y = [r["stages"].get(stage, 0.0) for r in rows]
        x = [[1.0] + [feats[t](s) for t in terms] for s in sizes]
        c = _nnls_relative(x, y)
        coef["start"] += c[0]
        coef.update(zip(terms, c[1:], strict=True))
    # Scale the time terms so that the worst under- and over-estimate of the whole run's
    # time are the same factor (the stages' fits centre each stage, not the total).
    ratios = [
        sum(coef[name] * f(s) for name, _, f in TIME_TERMS) / r["wall_s"]
        for r, s in zip(rows, sizes, strict=True)
    ]
    centre = math.sqrt(min(ratios) * max(ratios))
    coef = {k: v / centre for k, v in coef.items()}
    lines = ["TIME_COEFFICIENTS = {"]
    lines += [f'    "{name}": {coef[name]:.3g},' for name, *_ in TIME_TERMS] + ["}"]
    fixed = {k: v for k, v in MEMORY_COEFFICIENTS.items() if k in _FIXED_MEMORY}
    free = [(name, f) for name, _, f in MEMORY_TERMS if name not in fixed]
    known = [(name, f) for name, _, f in MEMORY_TERMS if name in fixed]
    y = [
        r["peak_bytes"] - sum(fixed[name] * f(s) for name, f in known)
        for r, s in zip(rows, sizes, strict=True)
    ]
    c = _nnls_relative([[f(s) for _, f in free] for s in sizes], y)
    mem = {**fixed, **dict(zip([n for n, _ in free], c, strict=True))}
    lines += ["MEMORY_COEFFICIENTS = {"]
    lines += [f'    "{name}": {mem[name]:.3g},' for name, *_ in MEMORY_TERMS] + ["}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--cases", nargs="*", help="only these cases (by name)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per case, fastest kept")
    ap.add_argument("--save", type=Path, help="write the measurements (JSON) here")
    ap.add_argument("--load", type=Path, help="use stored measurements instead of running")
    ap.add_argument("--fit", action="store_true", help="print refitted coefficients")
    ap.add_argument("--out", type=Path, help="write the table (Markdown) here")
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(measure_one(json.loads(args.one))))
        return 0
    cmd = "python benchmarks/limits_calibration.py " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    if args.load:
        stored = json.loads(args.load.read_text())
        rows, measured_by, note = stored["rows"], stored["command"], stored["note"]
    else:
        load = os.getloadavg()[0]
        rows, measured_by = measure(args.cases, args.repeat), cmd
        note = f"load average {load:.1f} before, {os.getloadavg()[0]:.1f} after"
    if args.save:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        stored = {"command": measured_by, "note": note, "rows": rows}
        args.save.write_text(json.dumps(stored, indent=1) + "\n")
    if args.fit:
        print(fit(rows))
    text = table(rows)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        made = (
            f"The measurements are in `{args.load}`, made by `{measured_by}` ({note}); "
            f"this table by `{cmd}`"
            if args.load
            else f"Made by `{measured_by}` ({note})"
        )
        args.out.write_text(
            "# The resource estimate against measured runs\n\n"
            f"{made}, on a {os.cpu_count()}-core machine shared with other work (Python "
            f"{platform.python_version()}), {time.strftime('%Y-%m-%d')}. Time: wall time of "
            "`filmplan.plan(scene)` in a fresh process; memory: that process's peak "
            "resident set (`ru_maxrss`, interpreter and libraries included). The estimate "
            "is `filmplan.limits.estimate_scene(scene)` with the coefficients fitted on "
            "these measurements by `--fit` (see `docs/limits.md`).\n\n" + text + "\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
