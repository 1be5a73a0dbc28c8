"""Profile CBS on one MovingAI instance with a fixed node budget (the hot path).

Usage::

    python benchmarks/profile_cbs.py --agents 60 --node-limit 3000 [--pyinstrument]
        [--plain]

Prints the wall time, the high-level nodes and the low-level expansions per second;
with ``--pyinstrument`` (``pip install pyinstrument``) also the call-tree profile.
"""

from __future__ import annotations

import argparse
import time

from filmplan.mapf import run_mapf
from filmplan.mapf.movingai import BENCHMARK_DIR

PLAIN = {
    "conflict_selection": "earliest",
    "heuristic": "none",
    "bypass": False,
    "target_reasoning": False,
    "disjoint_splitting": False,
    "corridor_reasoning": False,
}
DATA = BENCHMARK_DIR


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(DATA / "random-32-32-10.map"))
    ap.add_argument("--scen", default=str(DATA / "random-32-32-10-random-1.scen"))
    ap.add_argument("--agents", type=int, default=60)
    ap.add_argument("--node-limit", type=int, default=3000)
    ap.add_argument("--pyinstrument", action="store_true")
    ap.add_argument(
        "--plain",
        action="store_true",
        help="the issue-2 search: earliest conflict, no heuristic, no bypass, "
        "no target reasoning, no disjoint splitting",
    )
    args = ap.parse_args()
    profiler = None
    if args.pyinstrument:
        from pyinstrument import Profiler

        profiler = Profiler()
        profiler.start()
    t = time.perf_counter()
    res = run_mapf(
        args.map,
        args.scen,
        args.agents,
        time_limit=600.0,
        node_limit=args.node_limit,
        **(PLAIN if args.plain else {}),
    )
    wall = time.perf_counter() - t
    if profiler is not None:
        profiler.stop()
        print(profiler.output_text(unicode=False, color=False, show_all=False))
    print(
        f"k={args.agents} node_limit={args.node_limit}: solved={res['solved']} "
        f"nodes_expanded={res['nodes_expanded']} wall={wall:.2f} s"
    )


if __name__ == "__main__":
    main()
