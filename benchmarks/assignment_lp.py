"""The assignment's linear relaxation against its integer program, instance by instance.

``assign_ilp`` solves the relaxation of the integer program first and keeps its optimum
when it is integral (then it is the integer program's optimum); only a fractional
optimum goes on to the integer program. This script plans the Table 1 batch's runs
(``benchmarks/batch/table1.yaml``, the first ``--seeds`` seeds of every run), the
re-plan latency sizes and three with fewer drones than actors, and at every re-plan
solves the same instance both ways: the objective values must agree (the
relaxation's bound is the integer optimum), and the table gives how often the
relaxation was integral and what each way took (HiGHS' solve time, and with the
model built by cvxpy).

Usage::

    python benchmarks/assignment_lp.py --seeds 2 --out results/speed/assignment_lp.md
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import shlex
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TABLE1 = ROOT / "benchmarks" / "batch" / "table1.yaml"
#: (drones, actors, map side) at 15 % obstacles: replan_latency.py's sizes, and fewer
#: drones than actors (where a drone may frame several and the relaxation can be
#: fractional).
SIZES = ((10, 10, 32), (20, 20, 48), (50, 50, 64), (2, 5, 24), (4, 12, 32), (6, 10, 32))


def _value(solved, b, w1: float, gain: np.ndarray) -> float:
    """The objective at a solution: ``w1 * (actors covered) + gain @ x``."""
    x = np.round(solved.x)
    return float(w1 * np.count_nonzero(b @ x > 0.5) + gain @ x)


def _shadowed(label: str, make_scene) -> list[dict]:
    """Plan one scene; per re-plan the relaxation's and the integer program's answer."""
    import filmplan.assign as assign
    from filmplan.pipeline import plan

    rows: list[dict] = []
    solve = assign._solve_program

    def both(b, a_mat, w1, gain, time_limit, *, integer):
        t0 = time.perf_counter()
        lp = solve(b, a_mat, w1, gain, time_limit, integer=False)
        t1 = time.perf_counter()
        ip = solve(b, a_mat, w1, gain, time_limit, integer=True)
        t2 = time.perf_counter()
        rows.append(
            {
                "case": label,
                "pairs": len(gain),
                "integral": lp.integral,
                "lp_value": _value(lp, b, w1, gain) if lp.integral else None,
                "ip_value": _value(ip, b, w1, gain),
                "ip_status": ip.status,
                "lp_s": lp.solve_time,
                "ip_s": ip.solve_time,
                "lp_wall": t1 - t0,
                "ip_wall": t2 - t1,
            }
        )
        return ip if integer else lp

    assign._solve_program = both
    try:
        plan(make_scene())
    finally:
        assign._solve_program = solve
    return rows


def _table1(run_id: str) -> list[dict]:
    from filmplan.batch import load_config, run_scene

    (run,) = [r for r in load_config(TABLE1).runs() if r.run_id == run_id]
    s = run.scenario
    label = f"Table 1 {s.drones} drones, {s.actors} actors, {s.density:.0%} on {s.size} x {s.size}"
    return _shadowed(label, lambda: run_scene(run))


def _size(size: tuple[int, int, int]) -> list[dict]:
    from filmplan.generate import random_scene

    d, a, side = size

    def make():
        scene = random_scene(d, a, 0.15, size=side, seed=0)
        return replace(scene, time=replace(scene.time, duration=4.0))

    return _shadowed(f"{d} x {a} on {side} x {side}", make)


def _work(job: tuple[str, object]) -> list[dict]:
    kind, arg = job
    return _table1(arg) if kind == "table1" else _size(arg)  # type: ignore[arg-type]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2, help="Table 1 seeds per configuration")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    from filmplan.batch import load_config

    cfg = load_config(TABLE1)
    keep = set(sorted({r.seed for r in cfg.runs()})[: args.seeds])
    jobs = [("table1", r.run_id) for r in cfg.runs() if r.seed in keep and r.method.name == "ilp"]
    jobs += [("size", s) for s in SIZES]
    with mp.Pool(args.workers) as pool:
        rows = [row for part in pool.map(_work, jobs) for row in part]
    lines = [
        "| instances | relaxation integral | objective equal where integral "
        "| HiGHS median relaxation / integer [ms] | with cvxpy median relaxation / integer [ms] "
        "| case |",
        "|---|---|---|---|---|---|",
    ]
    unequal = 0
    for case in dict.fromkeys(r["case"] for r in rows):
        part = [r for r in rows if r["case"] == case]
        whole = [r for r in part if r["integral"]]
        equal = sum(
            abs(r["lp_value"] - r["ip_value"]) <= 1e-6 * max(1.0, abs(r["ip_value"])) for r in whole
        )
        unequal += len(whole) - equal
        ms = {
            k: 1e3 * float(np.median([r[k] for r in part]))
            for k in ("lp_s", "ip_s", "lp_wall", "ip_wall")
        }
        lines.append(
            f"| {len(part)} | {len(whole)} | {equal} of {len(whole)} "
            f"| {ms['lp_s']:.1f} / {ms['ip_s']:.1f} "
            f"| {ms['lp_wall']:.1f} / {ms['ip_wall']:.1f} | {case} |"
        )
    command = "python benchmarks/assignment_lp.py " + shlex.join(
        argv if argv is not None else sys.argv[1:]
    )
    text = "\n".join(
        [
            "# The assignment's linear relaxation against its integer program",
            "",
            f"Made by `{command}` on the 2-core machine ({args.workers} processes). Every "
            "re-plan's instance solved both ways; the planner goes on with the relaxation's "
            "answer where it is integral (as here), so later instances are those the new "
            "code meets. Integer program: HiGHS branch and bound without presolve, zero gap.",
            "",
            *lines,
            "",
            f"Instances where an integral relaxation's objective differs from the integer "
            f"optimum: {unequal}.",
            "",
        ]
    )
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 1 if unequal else 0


if __name__ == "__main__":
    sys.exit(main())
