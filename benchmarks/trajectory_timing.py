"""Per-drone cost of the continuous stage per 10 s horizon, for 10, 20 and 50 drones.

Plans short shots (default 8 s: re-plans at 0, 2, 4, 6 s, each over a 10 s horizon) of
random scenes and collects, per re-plan, the stage times ``timing["qp"]``, ``["fcl"]``,
``["refine"]`` and ``["trajectory"]`` (the whole of ``FlightStage.window`` for all
drones) from ``plan.execution.replans``, the QPs solved, and the route search time
``["routes"]`` for comparison. Prints a Markdown table; timings need an idle machine.
Usage::

    python benchmarks/trajectory_timing.py --seeds 3 --out results/trajectories/timing.md
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

from filmplan.generate import random_scene
from filmplan.pipeline import plan
from filmplan.scene import TimeSettings

#: (drones, actors, obstacle density, map side [cells]): about one drone per 55 free cells.
CONFIGS = [
    (10, 5, 0.05, 24),
    (20, 10, 0.075, 32),
    (50, 25, 0.10, 48),
]


def run(configs: list, seeds: int, duration: float, seeds_50: int | None) -> list[dict]:
    """One record per re-plan (and per run), over ``seeds`` seeds of every configuration."""
    rows = []
    for drones, actors, density, size in configs:
        n_seeds = seeds_50 if (drones >= 50 and seeds_50 is not None) else seeds
        for seed in range(n_seeds):
            sc = random_scene(
                drones,
                actors,
                density,
                size=size,
                seed=seed,
                time=TimeSettings(duration=duration, horizon=10.0),
            )
            t = time.perf_counter()
            p = plan(sc)
            wall = time.perf_counter() - t
            src = p.metrics.get("trajectory_sources", {})
            for k, rp in enumerate(p.execution.replans):
                tm = rp.timing
                rows.append(
                    {
                        "config": (drones, actors, density, size),
                        "seed": seed,
                        "replan": k,
                        "wall": wall,
                        "qp": tm["qp"],
                        "fcl": tm["fcl"],
                        "refine": tm["refine"],
                        "trajectory": tm["trajectory"],
                        "routes": tm["routes"],
                        "qp_solves": rp.trajectory.qp_solves,
                        "held": rp.trajectory.sources.get("held", 0),
                        "refined": rp.trajectory.sources.get("refined", 0),
                    }
                )
            print(
                f"  {drones}/{actors}/{density:.0%}/{size} seed {seed}: {wall:.1f} s, "
                f"{len(p.execution.replans)} re-plans, sources {src}",
                file=sys.stderr,
            )
    return rows


def table(rows: list[dict], duration: float) -> str:
    lines = [
        "| drones/actors/density/map | runs | re-plans | QP per drone median / p95 [ms] "
        "| QP solves per drone median | FCL per drone median [ms] | refine share "
        "| whole stage, all drones median / p95 [ms] | stage per drone median [ms] "
        "| routes (CBS) median [ms] | held / refined flights | wall per run median [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in sorted({r["config"] for r in rows}):
        rs = [r for r in rows if r["config"] == c]
        m = c[0]

        def per_drone(key: str, rs: list = rs, m: int = m) -> np.ndarray:
            return 1e3 * np.array([r[key] for r in rs]) / m

        qp = per_drone("qp")
        stage = 1e3 * np.array([r["trajectory"] for r in rs])
        share = sum(r["refine"] for r in rs) / max(sum(r["trajectory"] for r in rs), 1e-12)
        solves = np.array([r["qp_solves"] for r in rs]) / m
        walls = sorted({(r["seed"], r["wall"]) for r in rs})
        lines.append(
            f"| {c[0]}/{c[1]}/{c[2]:.1%}/{c[3]}² | {len(walls)} | {len(rs)} | "
            f"{np.median(qp):.1f} / {np.percentile(qp, 95):.1f} | {np.median(solves):.2f} | "
            f"{np.median(per_drone('fcl')):.1f} | {share:.1%} | "
            f"{np.median(stage):.0f} / {np.percentile(stage, 95):.0f} | "
            f"{np.median(stage) / m:.1f} | {1e3 * np.median([r['routes'] for r in rs]):.1f} | "
            f"{sum(r['held'] for r in rs)} / {sum(r['refined'] for r in rs)} | "
            f"{np.median([w for _, w in walls]):.1f} |"
        )
    lines += [
        "",
        f"Shots of {duration:g} s (re-plans every 2 s, horizon 10 s, dt 0.5 s), seeds 0.. of "
        "`random_scene`; per-drone figures are a re-plan's stage time divided by the drones. "
        "QP includes setup and every attempt (qp, qp_scp, stretched); FCL is the "
        "certification; refine share is casadi/Ipopt time over the whole stage; routes is "
        "the whole route search of the re-plan (not per drone). "
        f"Python {platform.python_version()}, {platform.machine()}, one process.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seeds-50", type=int, help="seeds for the 50-drone row (default --seeds)")
    ap.add_argument("--duration", type=float, default=8.0, help="shot length [s]")
    ap.add_argument("--configs", type=str, default="all", help="comma list of row numbers")
    ap.add_argument("--note", type=str, default="", help="extra note under the table")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    configs = (
        CONFIGS if args.configs == "all" else [CONFIGS[int(i)] for i in args.configs.split(",")]
    )
    rows = run(configs, args.seeds, args.duration, args.seeds_50)
    text = table(rows, args.duration)
    if args.note:
        text += "\n\n" + args.note
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        cmd = "python benchmarks/trajectory_timing.py " + " ".join(
            sys.argv[1:] if argv is None else argv
        )
        args.out.write_text(f"<!-- {cmd} -->\n\n`{cmd}`\n\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
