"""Two runs of one batch config, run by run: what a change did to coverage, cost and time.

Reads the ``runs.jsonl`` stores of two ``filmplan batch`` output folders made from the
same config (for example the code before a change, checked out with ``git worktree``,
and after it), pairs the runs by ``run_id`` and prints per configuration and method the
mean coverage and agents' cost, the collisions, the median planning time per shot
before and after, and how many runs came out identical (same coverage and cost); then
the route-status and flight-source totals that differ.

Usage::

    filmplan batch benchmarks/batch/table1.yaml --out BEFORE --workers 2   # old tree
    filmplan batch benchmarks/batch/table1.yaml --out AFTER --workers 2    # this tree
    python benchmarks/batch_compare.py BEFORE AFTER --out results/speed/table1_before_after.md
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def _runs(folder: Path) -> dict[str, dict]:
    rows = (json.loads(line) for line in (folder / "runs.jsonl").read_text().splitlines())
    return {r["run_id"]: r for r in rows if r.get("status") == "ok"}


def compare(before: dict[str, dict], after: dict[str, dict]) -> list[str]:
    common = [i for i in before if i in after]
    groups: dict[tuple, list[str]] = defaultdict(list)
    for i in common:
        r = before[i]
        groups[(r["drones"], r["actors"], r["density"], r["method"])].append(i)
    lines = [
        "| drones/actors/density | method | runs | coverage before -> after "
        "| agents' cost [m] before -> after | collisions before -> after "
        "| planning time per shot, median [s] before -> after | identical runs |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (m, n, density, method), ids in sorted(groups.items()):

        def mean(rows, key, ids=ids):
            return float(np.mean([rows[i][key] for i in ids]))

        def median(rows, key, ids=ids):
            return float(np.median([rows[i][key] for i in ids]))

        same = sum(
            before[i]["coverage"] == after[i]["coverage"]
            and before[i]["agents_total_cost"] == after[i]["agents_total_cost"]
            for i in ids
        )
        hits = [sum(rows[i]["collisions"] for i in ids) for rows in (before, after)]
        lines.append(
            f"| {m}/{n}/{density:.0%} | {method} | {len(ids)} "
            f"| {mean(before, 'coverage'):.3f} -> {mean(after, 'coverage'):.3f} "
            f"| {mean(before, 'agents_total_cost'):.1f} -> {mean(after, 'agents_total_cost'):.1f} "
            f"| {hits[0]} -> {hits[1]} "
            f"| {median(before, 'planning_time_s'):.2f} -> {median(after, 'planning_time_s'):.2f} "
            f"| {same} |"
        )
    lines += ["", "| total over all runs | before | after |", "|---|---|---|"]
    keys = sorted(
        {
            k
            for r in before.values()
            for k in r
            if k.startswith(("route_status.", "trajectory_sources."))
        }
    )
    for k in keys:
        totals = [sum(rows[i].get(k) or 0 for i in common) for rows in (before, after)]
        if any(totals):
            lines.append(f"| {k} | {totals[0]:g} | {totals[1]:g} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path, help="batch output folder of the code before")
    ap.add_argument("after", type=Path, help="batch output folder of the code after")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    before, after = _runs(args.before), _runs(args.after)
    command = "python benchmarks/batch_compare.py " + shlex.join(
        argv if argv is not None else sys.argv[1:]
    )
    text = "\n".join(
        [
            "# One batch, two versions of the code, run by run",
            "",
            f"Made by `{command}`; {len(set(before) & set(after))} runs in both.",
            "",
            *compare(before, after),
            "",
        ]
    )
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
