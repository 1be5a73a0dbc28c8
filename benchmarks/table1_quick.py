"""The paper's Table 1 configurations, ILP+CBS against the paper's ring-greedy scheme.

Prints a Markdown table (mean over seeds) from real runs of ``filmplan.plan`` on random
scenes: coverage, agents' and actors' total cost, nodes expanded, initial viewpoints and
planning time per re-plan. Usage::

    python benchmarks/table1_quick.py --seeds 5 --out results/table1_quick/linear_basic_cbs.md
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
from filmplan.report import PAPER_TABLE1

#: (drones, actors, obstacle density, map size) — the paper's rows; map sizes are ours.
CONFIGS = [
    (3, 2, 0.07, 16),
    (2, 2, 0.05, 16),
    (3, 3, 0.05, 16),
    (5, 5, 0.10, 24),
    (10, 10, 0.15, 32),
]
#: The paper's reported numbers: initial viewpoints, actors' cost, agents' cost, nodes.
PAPER = {(d, a): row for (d, a, _), row in PAPER_TABLE1.items()}


def run(seeds: int, duration: float) -> list[dict]:
    rows = []
    for drones, actors, density, size in CONFIGS:
        for method in ("ilp", "ring-greedy"):
            runs = []
            for seed in range(seeds):
                sc = random_scene(drones, actors, density, size=size, seed=seed)
                sc = replace(
                    sc,
                    time=replace(sc.time, duration=duration),
                    planner=replace(sc.planner, assignment=method),
                )
                t = time.perf_counter()
                m = plan(sc).metrics
                runs.append({**m, "wall": time.perf_counter() - t})
                print(
                    f"  {drones}/{actors}/{density:.0%} {method} seed {seed}: coverage "
                    f"{m['coverage']:.3f} collisions {m['collisions']}",
                    file=sys.stderr,
                )
            rows.append({"config": (drones, actors, density), "method": method, "runs": runs})
    return rows


def table(rows: list[dict], seeds: int, duration: float) -> str:
    def ms(key, runs, fmt="{:.1f}"):
        v = np.array([r[key] for r in runs], dtype=float)
        return f"{fmt.format(v.mean())} ± {fmt.format(v.std())}"

    out = [
        f"Random scenes, {seeds} seeds per row, {duration:g} s shots; mean ± std. "
        "Paper columns: its Table 1 (one scene each). Nodes expanded are summed over the "
        "re-plans (10 per shot; a conflict-free re-plan expands 1).",
        "",
        "| drones/actors/density | method | initial viewpoints | coverage | tracking accuracy | "
        "actors' cost [m] | agents' cost [m] | nodes expanded | re-plan time median [s] | "
        "CBS time per re-plan median / p95 [s] | re-plans on fallback | collisions | "
        "paper: viewpoints / actors' / agents' / nodes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        d, a, p = row["config"]
        runs = row["runs"]
        paper = PAPER[(d, a)]
        out.append(
            f"| {d}/{a}/{p:.0%} | {row['method']} | {ms('initial_viewpoints', runs, '{:.0f}')} | "
            f"{ms('coverage', runs, '{:.3f}')} | {ms('tracking_accuracy', runs, '{:.3f}')} | "
            f"{ms('actors_total_cost', runs)} | "
            f"{ms('agents_total_cost', runs)} | {ms('nodes_expanded', runs, '{:.1f}')} | "
            f"{np.mean([r['timing']['total']['median'] for r in runs]):.3f} | "
            f"{np.median([r['timing']['routes']['median'] for r in runs]):.4f} / "
            f"{np.max([r['timing']['routes']['p95'] for r in runs]):.4f} | "
            f"{sum(n for r in runs for st, n in r['route_status'].items() if st != 'optimal')} "
            f"of {sum(r['replans'] for r in runs)} | "
            f"{sum(r['collisions'] for r in runs)} | "
            f"{paper[0]} / {paper[1]} / {paper[2]} / {paper[3]} |"
        )
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--duration", type=float, default=20.0, help="shot length [s]")
    ap.add_argument("--out", help="also write the table to this Markdown file")
    args = ap.parse_args()
    text = table(run(args.seeds, args.duration), args.seeds, args.duration)
    print(text)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        cmd = "python benchmarks/table1_quick.py " + " ".join(sys.argv[1:])
        Path(args.out).write_text(f"# Table 1 configurations\n\nMade by `{cmd}`.\n\n{text}")


if __name__ == "__main__":
    main()
