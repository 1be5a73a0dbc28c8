"""LaCAM's remedies switched off one at a time: PIBT's swap, re-insertion, restarts.

On the corridor instance of ``tests/test_mapf_lacam.py`` (``CORRIDOR_TOP``: an agent
resting on its goal at the top of a one-cell corridor must make way) and on random
draws (``tests/mapf_oracles.claim_draw``: at most 6 x 6 cells, at least 20 %
obstacles, 2-8 agents, static and time-augmented), each variant runs with the same
node budget. Prints, and with ``--out`` writes with the command, a table: draws solved,
proven infeasible, out of budget, draws CBS solves optimally that the variant did not
solve, the first solution's cost over CBS's optimum, expansions and runtime.

Usage::

    python benchmarks/lacam_ablation.py --draws 1000 --out results/mapf/lacam_ablation.md
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from mapf_oracles import claim_draw  # noqa: E402
from test_mapf_lacam import CORRIDOR_TOP, CORRIDOR_TOP_AGENTS  # noqa: E402

from filmplan.mapf.cbs import solve_cbs  # noqa: E402
from filmplan.mapf.env import GridEnvironment  # noqa: E402
from filmplan.mapf.lacam import LaCAMOptions, solve_lacam  # noqa: E402

VARIANTS = {
    "swap + re-insertion + restarts (default)": {},
    "no restarts": {"restarts": False},
    "no swap": {"swap": False},
    "no re-insertion": {"reinsert": False},
    "none (original LaCAM)": {"swap": False, "reinsert": False, "restarts": False},
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=400, help="draws per world kind")
    ap.add_argument("--node-limit", type=int, default=20_000)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    command = "python benchmarks/lacam_ablation.py " + shlex.join(
        argv if argv is not None else sys.argv[1:]
    )
    lines = [
        f"Made by `{command}`; node budget {args.node_limit} expansions, CBS 2,000 nodes.",
        "",
        "## The corridor instance (5 agents, 15 free cells, CBS optimum 26), seeds 0-4",
        "",
        "| variant | solved | expansions (median) | sum of costs (median) | runtime [ms] |",
        "|---|---|---|---|---|",
    ]
    corridor = GridEnvironment(CORRIDOR_TOP, *CORRIDOR_TOP_AGENTS)
    for name, kw in VARIANTS.items():
        runs = []
        for seed in range(5):
            t0 = time.perf_counter()
            r = solve_lacam(
                corridor,
                seed=seed,
                node_limit=args.node_limit,
                time_limit=None,
                options=LaCAMOptions(**kw),
            )
            runs.append((r, 1000 * (time.perf_counter() - t0)))
        ok = [r for r, _ in runs if r.status == "solved"]
        soc = f"{np.median([r.soc for r in ok]):.0f}" if ok else "-"
        lines.append(
            f"| {name} | {len(ok)}/5 | {np.median([r.stats.nodes_expanded for r, _ in runs]):.0f} "
            f"| {soc} | {np.median([ms for _, ms in runs]):.0f} |"
        )
    draws = [
        d
        for moving in (False, True)
        for s in range(args.draws)
        if (d := claim_draw(s, moving)) is not None
    ]
    envs = [d.environment() for d in draws]
    optima = [solve_cbs(e, node_limit=2_000, time_limit=None) for e in envs]
    lines += [
        "",
        f"## Random draws: {len(draws)} ({args.draws} seeds per world kind, static and "
        "time-augmented)",
        "",
        "| variant | solved | infeasible | out of budget | CBS-optimal draws unsolved "
        "| cost / optimum: median, p90, max | expansions p99 | runtime [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, kw in VARIANTS.items():
        t0 = time.perf_counter()
        results = [
            solve_lacam(e, node_limit=args.node_limit, time_limit=None, options=LaCAMOptions(**kw))
            for e in envs
        ]
        seconds = time.perf_counter() - t0
        status = [r.status for r in results]
        missed = sum(
            o.status == "optimal" and r.status != "solved"
            for r, o in zip(results, optima, strict=True)
        )
        ratio = np.array(
            [
                r.soc / o.soc
                for r, o in zip(results, optima, strict=True)
                if r.status == "solved" and o.status == "optimal" and o.soc > 0
            ]
        )
        q = np.percentile(ratio, [50, 90]) if ratio.size else (np.nan, np.nan)
        nodes = np.percentile([r.stats.nodes_expanded for r in results], 99)
        lines.append(
            f"| {name} | {status.count('solved')} | {status.count('infeasible')} "
            f"| {status.count('node_limit')} | {missed} | {q[0]:.2f}, {q[1]:.2f}, "
            f"{ratio.max() if ratio.size else np.nan:.1f} | {nodes:.0f} | {seconds:.1f} |"
        )
    text = "# LaCAM ablation\n\n" + "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
