"""Smoothed flights against the paper's straight-line flight, on the same scenes.

For every configuration and seed, plans the scene twice (``planner.trajectory: smooth``
and ``linear``) and prints a Markdown table of means: coverage, collisions, the FCL
certificate, speed and acceleration re-checked *independently from the samples by
finite differences* (as a reader of plan.json would), and per-drone stage times per
10 s horizon. Usage::

    python benchmarks/trajectory_compare.py --seeds 10 --out results/issue4/compare.md
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from filmplan.generate import random_scene
from filmplan.pipeline import plan

sys.path.insert(0, str(Path(__file__).resolve().parent))
#: The paper's Table 1 rows (drones, actors, density, our map size).
from table1_quick import CONFIGS  # noqa: E402


def fd_dynamics(drones: np.ndarray) -> tuple[float, float]:
    """Max speed and acceleration of ``(m, T, 5)`` samples by finite differences."""
    t = drones[0, :, 0]
    h = np.diff(t)
    p = drones[:, :, 1:4]
    v = np.diff(p, axis=1) / h[None, :, None]
    a = np.diff(v, axis=1) / (0.5 * (h[1:] + h[:-1]))[None, :, None]
    return float(np.linalg.norm(v, axis=2).max()), float(np.linalg.norm(a, axis=2).max())


def run(seeds: int, duration: float, configs: list) -> list[dict]:
    rows = []
    for drones, actors, density, size in configs:
        for seed in range(seeds):
            base = random_scene(drones, actors, density, size=size, seed=seed)
            base = replace(base, time=replace(base.time, duration=duration))
            for mode in ("smooth", "linear"):
                sc = replace(base, planner=replace(base.planner, trajectory=mode))
                t = time.perf_counter()
                p = plan(sc)
                wall = time.perf_counter() - t
                m = p.metrics
                vmax, amax = fd_dynamics(p.drones)
                per = {}
                for stage in ("qp", "fcl", "trajectory"):
                    if stage in m["timing"]:
                        per[stage] = m["timing"][stage]["median"] / drones
                rows.append(
                    {
                        "config": (drones, actors, density, size),
                        "seed": seed,
                        "mode": mode,
                        "coverage": m["coverage"],
                        "collisions": m["collisions"],
                        "certified": m["certificate"]["ok"],
                        "speed_over": vmax > sc.drones.max_speed + 1e-6,
                        "accel_over": amax > sc.drones.max_accel + 1e-6,
                        "vmax": vmax,
                        "amax": amax,
                        "sources": m.get("trajectory_sources", {}),
                        "wall": wall,
                        **{f"t_{k}": v for k, v in per.items()},
                    }
                )
                print(
                    f"  {drones}/{actors}/{density:.0%} seed {seed} {mode}: coverage "
                    f"{m['coverage']:.3f} collisions {m['collisions']} a_max {amax:.2f}",
                    file=sys.stderr,
                )
    return rows


def table(rows: list[dict]) -> str:
    lines = [
        "| drones/actors/density | mode | coverage | collisions | certified | speed viol. "
        "| accel viol. | max a (FD) [m/s²] | held flights | QP / drone [ms] "
        "| FCL / drone [ms] | stage / drone [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    configs = sorted({r["config"] for r in rows}, key=lambda c: (c[0] * c[1], c))
    for c in configs:
        for mode in ("smooth", "linear"):
            rs = [r for r in rows if r["config"] == c and r["mode"] == mode]
            if not rs:
                continue

            def ms(key: str, rs: list = rs) -> str:
                vals = [r[key] for r in rs if key in r]
                return f"{1e3 * np.median(vals):.1f}" if vals else "-"

            held = sum(r["sources"].get("held", 0) for r in rs)
            flights = sum(sum(v for k, v in r["sources"].items() if k != "uncertified") for r in rs)
            lines.append(
                f"| {c[0]}/{c[1]}/{c[2]:.0%} | {mode} | "
                f"{np.mean([r['coverage'] for r in rs]):.3f} | "
                f"{sum(r['collisions'] for r in rs)} | "
                f"{sum(r['certified'] for r in rs)}/{len(rs)} | "
                f"{sum(r['speed_over'] for r in rs)} | {sum(r['accel_over'] for r in rs)} | "
                f"{max(r['amax'] for r in rs):.2f} | "
                f"{f'{held}/{flights}' if mode == 'smooth' else '-'} | "
                f"{ms('t_qp')} | {ms('t_fcl')} | {ms('t_trajectory')} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--configs", type=str, default="all", help="comma list of row numbers")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    configs = (
        CONFIGS if args.configs == "all" else [CONFIGS[int(i)] for i in args.configs.split(",")]
    )
    rows = run(args.seeds, args.duration, configs)
    text = table(rows)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        cmd = "python benchmarks/trajectory_compare.py " + " ".join(argv or sys.argv[1:])
        args.out.write_text(f"<!-- {cmd} -->\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
