"""CBS on a MovingAI map and scenario over a list of k: a table from real runs.

Usage::

    python benchmarks/mapf_movingai.py ../shared/data/movingai/random-32-32-10.map \\
        ../shared/data/movingai/random-32-32-10-random-1.scen --ks 10 20 30 40 50 60 \\
        --time-limit 60 --out results/issue2/mapf-random-32-32-10.md

Each row is one ``run_mapf`` call (the same code path as ``filmplan mapf``); the
solution is re-checked by the independent validator before it is reported.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from filmplan.grid import Grid
from filmplan.mapf import join_times, read_scenario, run_mapf, validate_paths

#: Optimal sums of costs on random-32-32-10 / random-1 (CBSH2-RTC, shared/data README).
REFERENCE = {10: 232, 20: 474, 30: 720, 40: 940, 50: 1118, 60: 1338, 70: 1541, 80: 1776}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map")
    ap.add_argument("scen")
    ap.add_argument("--ks", type=int, nargs="+", default=[10, 20, 30, 40, 50, 60])
    ap.add_argument("--solver", default="cbs")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--out")
    args = ap.parse_args()
    grid = Grid.from_movingai(args.map)
    lines = [
        "| k | solved | soc | reference optimum | lower bound | runtime [s] | nodes expanded | "
        "nodes generated | valid |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for k in args.ks:
        res, paths = _run(args, k)
        valid = "-"
        if res["solved"]:
            agents = read_scenario(args.scen, k)
            starts = [grid.vertex(*a.start) for a in agents]
            goals = [[grid.vertex(*a.goal)] for a in agents]
            errors = validate_paths(grid, starts, goals, paths)
            valid = "yes" if not errors and sum(join_times(goals, paths)) == res["soc"] else "NO"
        ref = REFERENCE.get(k, "")
        row = (
            f"| {k} | {res['solved']} | {res['soc']} | {ref} | {res['lower_bound']} | "
            f"{res['runtime_s']:.3f} | {res['nodes_expanded']} | {res['nodes_generated']} | "
            f"{valid} |"
        )
        lines.append(row)
        print(row, file=sys.stderr)
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        cmd = "python benchmarks/mapf_movingai.py " + " ".join(sys.argv[1:])
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(
            f"# {Path(args.map).stem}, {Path(args.scen).stem}, solver {args.solver}\n\n"
            f"Made by `{cmd}` on the 2-core machine.\n\n{text}"
        )


def _run(args, k):
    import json
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "paths.json"
        res = run_mapf(
            args.map, args.scen, k, solver=args.solver, time_limit=args.time_limit, paths_out=out
        )
        paths = []
        if res["solved"]:
            grid = Grid.from_movingai(args.map)
            paths = [
                tuple(grid.vertex(x, y) for x, y in a["path"])
                for a in json.loads(out.read_text())["agents"]
            ]
    return res, paths


if __name__ == "__main__":
    main()
