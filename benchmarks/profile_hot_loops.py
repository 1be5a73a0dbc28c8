"""The hot search loops left long on purpose, and the share of their solver they take.

``focal_search`` (ECBS/EECBS's low level) and ``PIBTStepper.step`` (LaCAM's and PIBT's
configuration generator) are inlined loops: every local name they read stays a fast
local, and splitting them puts a call inside the innermost loop. This profiles each
with pyinstrument on a MovingAI instance of the repository and prints (and with
``--out`` writes, with the command) the share of the solver's wall time spent inside
the loop (its own time and its callees').

Usage::

    python benchmarks/profile_hot_loops.py --out results/profiles/hot_loops.md
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

from pyinstrument import Profiler

from filmplan.mapf.ecbs import solve_eecbs
from filmplan.mapf.env import GridEnvironment
from filmplan.mapf.lacam import solve_lacam
from filmplan.mapf.movingai import benchmark_file, scenario_environment

MAP, SCEN = "random-32-32-10.map", "random-32-32-10-random-1.scen"


def _environment(k: int) -> GridEnvironment:
    return scenario_environment(benchmark_file(MAP), benchmark_file(SCEN), k)


def _inside(frame, name: str) -> float:
    """Seconds spent in frames of function ``name`` (outermost calls only)."""
    if frame.function == name:
        return frame.time
    return sum(_inside(child, name) for child in frame.children)


def profile(label: str, run, loop: str) -> dict:
    profiler = Profiler(interval=0.0005)
    t0 = time.perf_counter()
    profiler.start()
    result = run()
    profiler.stop()
    wall = time.perf_counter() - t0
    root = profiler.last_session.root_frame()
    share = _inside(root, loop) / root.time if root is not None and root.time else 0.0
    return {"run": label, "loop": loop, "status": str(result.status), "wall": wall, "share": share}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eecbs-agents", type=int, default=100)
    ap.add_argument("--lacam-agents", type=int, default=300)
    ap.add_argument("--out", help="write the table here (Markdown)")
    args = ap.parse_args()
    eecbs_env, lacam_env = _environment(args.eecbs_agents), _environment(args.lacam_agents)
    rows = [
        profile(
            f"EECBS w = 1.2, {MAP}, k = {args.eecbs_agents}",
            lambda: solve_eecbs(eecbs_env, w=1.2, time_limit=120),
            "focal_search",
        ),
        profile(
            f"LaCAM, {MAP}, k = {args.lacam_agents}",
            lambda: solve_lacam(lacam_env, time_limit=120),
            "step",
        ),
    ]
    lines = [
        "| run | loop | status | wall [s] | share of the run in the loop |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['run']} | `{r['loop']}` | {r['status']} | {r['wall']:.2f} | {r['share']:.0%} |"
        for r in rows
    ]
    table = "\n".join(lines)
    print(table)
    if args.out:
        command = shlex.join(["python", "benchmarks/profile_hot_loops.py", *sys.argv[1:]])
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(
                "# The hot search loops kept long on purpose\n\n"
                f"Made by `{command}` (pyinstrument, 0.5 ms interval; shares, not times, "
                "are the point: the machine was busy).\n\n" + table + "\n"
            )


if __name__ == "__main__":
    main()
