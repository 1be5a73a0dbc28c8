"""The long property run: every MAPF solver's claim checked on many random draws.

Each draw (``tests/mapf_oracles.claim_draw``) is a grid of at most 6 x 6 cells with at
least 20 % obstacles and 2-8 agents, static or time-augmented (goal tracks and an
actor walking the map). On each, every solver runs within a node budget (never a
clock), every answer is checked by the independent validator, and each claim is
checked against the others and against oracles that share no code with the planners
(a joint breadth-first search for feasibility, a joint A* for the optimum, both with a
state budget):

- ``cbs optimal``: an ``optimal`` CBS answer is valid, equals the joint A* optimum
  (draws with at most ``--brute-agents`` agents), equals LaCAM*'s proven optimum, and
  is no dearer than any valid answer of another solver; CBS is never ``optimal`` on a
  draw the joint search proves infeasible.
- ``ecbs/eecbs bounded``: a ``solved`` answer is valid, costs at most ``w`` times the
  optimum, and its lower bound is at most the optimum.
- ``lacam complete``: LaCAM solves every feasible draw (with a small node budget, and a
  large one for a feasible draw the small one did not suffice for), its answers are
  valid and cost at least the optimum, it never says ``infeasible`` on a feasible draw,
  and on a draw the joint breadth-first search proves infeasible it says so or runs
  out of its budget (reported apart: a proof of infeasibility costs LaCAM every
  successor of every reachable configuration).
- ``lacam* optimal``: a LaCAM* answer it calls ``optimal`` is valid and equals the
  optimum (joint A*, or CBS's).
- ``pibt / prioritized valid``: PIBT's ``solved`` paths and prioritized planning's safe
  paths break no rule.

Prints (and with ``--out`` writes, with the command) a table per claim: draws on which
it was checked, failures, undecided draws (an oracle's budget ran out), the histogram
of CBS high-level nodes (how many draws needed a split), the spread of LaCAM's first
solution over the optimum, and the time taken. Every failure is listed with its seed
and world kind (reproduce it with ``claim_draw(seed, moving)``).

Usage::

    python benchmarks/solver_claims.py --draws 100000 --workers 2 \\
        --store claims.jsonl --out results/solver_claims/README.md
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import shlex
import sys
import time
from collections import Counter, deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from mapf_oracles import (  # noqa: E402
    Draw,
    OracleBudget,
    brute_force_soc,
    claim_draw,
    joint_feasible,
)

from filmplan.mapf.cbs import solve_cbs  # noqa: E402
from filmplan.mapf.ecbs import solve_ecbs, solve_eecbs  # noqa: E402
from filmplan.mapf.lacam import solve_lacam  # noqa: E402
from filmplan.mapf.pibt import solve_pibt  # noqa: E402
from filmplan.mapf.prioritized import solve_prioritized  # noqa: E402
from filmplan.mapf.validate import join_times, validate_paths  # noqa: E402

CLAIMS = (
    "cbs optimal",
    "ecbs bounded",
    "eecbs bounded",
    "lacam complete",
    "lacam* optimal",
    "pibt valid",
    "prioritized valid",
)
#: Node budgets per solver (deterministic); the joint BFS's budget counts joint moves
#: generated, the joint A*'s joint states.
BUDGETS = {
    "cbs": 200,
    "ecbs": 200,
    "lacam": 20_000,
    "lacam, feasible": 500_000,
    "lacam*": 3_000,
    "pibt": 300,
    "bfs": 50_000,
    "brute": 100_000,
}
W = 1.2
#: Histogram bins of CBS high-level nodes expanded.
SPLIT_BINS = ((1, 1), (2, 3), (4, 10), (11, 100), (101, 10**9))


def _valid(d: Draw, r) -> list[str]:
    return validate_paths(
        d.grid,
        d.starts,
        d.goals,
        r.paths,
        blocked_vertices=d.blocked_vertices,
        blocked_edges=d.blocked_edges,
    )


def _cost_errors(d: Draw, r) -> list[str]:
    errors = _valid(d, r)
    if not errors and list(r.costs) != join_times(d.goals, r.paths):
        errors.append(f"costs {r.costs} are not the join times")
    if not errors and r.soc != sum(r.costs):
        errors.append(f"soc {r.soc} is not the sum of the costs")
    return errors


def check_draw(seed: int, moving: bool, brute_agents: int) -> dict | None:
    """Run every solver on one draw; the claims it checked and any failure."""
    d = claim_draw(seed, moving)
    if d is None:
        return None
    env = d.environment()
    out: dict = {
        "seed": seed,
        "moving": moving,
        "agents": len(d.starts),
        "checked": Counter(),
        "undecided": Counter(),
        "budget": Counter(),
        "failures": [],
    }

    def fail(claim: str, why: str) -> None:
        out["failures"].append((claim, why))

    cbs = solve_cbs(env, node_limit=BUDGETS["cbs"], time_limit=None)
    out["cbs_nodes"] = cbs.stats.nodes_expanded if cbs.status == "optimal" else -1
    out["cbs_status"] = cbs.status
    lacam = solve_lacam(env, node_limit=BUDGETS["lacam"], time_limit=None)
    star = solve_lacam(env, anytime=True, node_limit=BUDGETS["lacam*"], time_limit=None)
    bounded = {
        "ecbs": solve_ecbs(env, w=W, node_limit=BUDGETS["ecbs"], time_limit=None),
        "eecbs": solve_eecbs(env, w=W, node_limit=BUDGETS["ecbs"], time_limit=None),
    }
    pibt = solve_pibt(env, max_steps=BUDGETS["pibt"])
    safe = solve_prioritized(env, safe=True)

    # The optimum: the joint A* where affordable, else the proven optima of CBS and
    # LaCAM* (each solver's optimality is checked against the other's, never its own).
    brute: int | None = None
    brute_known = False
    if len(d.starts) <= brute_agents:
        try:
            brute = brute_force_soc(
                d.grid,
                d.starts,
                d.goals,
                d.blocked_vertices,
                d.blocked_edges,
                budget=BUDGETS["brute"],
            )
            brute_known = True
        except OracleBudget:
            pass
    proven = {name: r.soc for name, r in (("cbs", cbs), ("lacam*", star)) if r.status == "optimal"}

    def reference(besides: str) -> tuple[bool, int | None]:
        """Whether the optimum is known without ``besides``'s word, and its value."""
        if brute_known:
            return True, brute
        others = [v for k, v in proven.items() if k != besides]
        return (True, min(others)) if others else (False, None)

    # Feasibility: any valid answer proves it; the oracles decide the rest.
    answers = [
        r
        for r in (cbs, lacam, star, *bounded.values(), pibt)
        if r.status in ("optimal", "solved") and not _valid(d, r)
    ]
    feasible: bool | None = True if answers else (brute is not None if brute_known else None)
    if feasible is None and lacam.status in ("infeasible", "node_limit"):
        try:
            feasible = joint_feasible(
                d.grid,
                d.starts,
                d.goals,
                d.blocked_vertices,
                d.blocked_edges,
                budget=BUDGETS["bfs"],
            )
        except OracleBudget:
            pass
    cheapest = min((r.soc for r in answers), default=None)
    if lacam.status == "node_limit" and feasible:
        # A feasible draw LaCAM has not solved yet: the large budget.
        out["lacam_second"] = True
        lacam = solve_lacam(env, node_limit=BUDGETS["lacam, feasible"], time_limit=None)

    # CBS: optimal means valid, the optimum, and no dearer than any valid answer.
    claim = "cbs optimal"
    if cbs.status == "optimal":
        out["checked"][claim] += 1
        known, optimum = reference("cbs")
        errors = _cost_errors(d, cbs)
        if errors:
            fail(claim, errors[0])
        elif known and optimum != cbs.soc:
            fail(claim, f"soc {cbs.soc}, optimum {optimum}")
        elif cheapest is not None and cheapest < cbs.soc:
            fail(claim, f"soc {cbs.soc} but a valid answer costs {cheapest}")
    elif cbs.status == "infeasible":
        out["checked"][claim] += 1
        if feasible:
            fail(claim, "infeasible on a feasible draw")
    # ECBS / EECBS: bounded by w.
    known, optimum = reference("")
    for name, r in bounded.items():
        claim = f"{name} bounded"
        if r.status == "infeasible":
            out["checked"][claim] += 1
            if feasible:
                fail(claim, "infeasible on a feasible draw")
            continue
        if r.status != "solved":
            continue
        errors = _cost_errors(d, r)
        if errors:
            out["checked"][claim] += 1
            fail(claim, errors[0])
        elif not known or optimum is None:
            out["undecided"][claim] += 1
        else:
            out["checked"][claim] += 1
            if r.soc > W * optimum + 1e-9:
                fail(claim, f"soc {r.soc} > {W} x optimum {optimum}")
            elif r.lower_bound is not None and r.lower_bound > optimum:
                fail(claim, f"lower bound {r.lower_bound} > optimum {optimum}")
    # LaCAM: complete.
    claim = "lacam complete"
    if lacam.status == "solved":
        out["checked"][claim] += 1
        errors = _cost_errors(d, lacam)
        if errors:
            fail(claim, errors[0])
        elif known and optimum is not None:
            if lacam.soc < optimum:
                fail(claim, f"soc {lacam.soc} below the optimum {optimum}")
            elif optimum > 0:
                out["lacam_ratio"] = lacam.soc / optimum
                out["lacam_excess"] = lacam.soc - optimum
    elif feasible is None:
        out["undecided"][claim] += 1
    else:
        out["checked"][claim] += 1
        if lacam.status == "infeasible" and feasible:
            fail(claim, "infeasible, but the draw has a plan")
        elif lacam.status == "node_limit" and feasible:
            fail(
                claim,
                f"no solution within {BUDGETS['lacam, feasible']} expansions on a feasible draw",
            )
        elif lacam.status == "node_limit":
            # Proving infeasibility takes LaCAM every successor of every reachable
            # configuration through its constraint trees: more than its budget here.
            out["checked"][claim] -= 1
            out["budget"][claim] += 1
    # LaCAM*: optimal when it says so.
    claim = "lacam* optimal"
    known, optimum = reference("lacam*")
    if star.status in ("optimal", "solved"):
        errors = _cost_errors(d, star)
        if errors:
            out["checked"][claim] += 1
            fail(claim, errors[0])
        elif star.status == "optimal" and known:
            out["checked"][claim] += 1
            if star.soc != optimum:
                fail(claim, f"soc {star.soc}, optimum {optimum}")
        else:
            out["undecided"][claim] += 1
    elif star.status == "infeasible":
        out["checked"][claim] += 1
        if feasible:
            fail(claim, "infeasible, but the draw has a plan")
    else:
        out["undecided"][claim] += 1
    out["star_done"] = star.status in ("optimal", "infeasible")
    # PIBT and prioritized: valid paths.
    if pibt.status == "solved":
        out["checked"]["pibt valid"] += 1
        errors = _cost_errors(d, pibt)
        if errors:
            fail("pibt valid", errors[0])
    out["checked"]["prioritized valid"] += 1
    bad = [e for e in _valid(d, safe) if not _excused(e, safe)]
    if bad:
        fail("prioritized valid", bad[0])
    out["feasible"] = feasible
    return out


def _excused(error: str, r) -> bool:
    """Validator lines prioritized planning reports itself: goals of failed agents,
    anything of agents it says cannot be kept safe."""
    words = error.split()
    agents = {int(w.rstrip(":")) for w in words[1:4] if w.rstrip(":").isdigit()}
    if "ends on" in error and agents <= set(r.failed_agents):
        return True
    return bool(agents & set(r.unsafe_agents))


def _work(args: tuple[list[int], bool, int]) -> list[dict]:
    seeds, moving, brute_agents = args
    rows = []
    for seed in seeds:
        t0 = time.perf_counter()
        row = check_draw(seed, moving, brute_agents)
        if row is not None:
            row["seconds"] = time.perf_counter() - t0
            rows.append(row)
    return rows


def _load(store: Path | None) -> list[dict]:
    if store is None or not store.is_file():
        return []
    rows = []
    for line in store.read_text().splitlines():
        row = json.loads(line)
        for key in ("checked", "undecided", "budget"):
            row[key] = Counter(row[key])
        row["failures"] = [tuple(f) for f in row["failures"]]
        rows.append(row)
    return rows


def run(
    draws: int, workers: int, brute_agents: int, first_seed: int, store: Path | None
) -> list[dict]:
    """Check draws from ``first_seed`` on until ``draws`` are done, half static and half
    time-augmented, skipping those in ``store`` (each finished one is appended to it, so
    an interrupted run resumes where it stopped); all rows. Blocks of seeds of the two
    kinds alternate, so a run stopped early has both."""
    rows = _load(store)
    done = {(r["moving"], r["seed"]) for r in rows}
    need = {
        False: draws - draws // 2 - sum(not m for m, _ in done),
        True: draws // 2 - sum(m for m, _ in done),
    }
    chunk = 100
    t0 = time.perf_counter()
    out = store.open("a") if store is not None else None

    def keep(part: list[dict]) -> None:
        rows.extend(part)
        for r in part:
            need[r["moving"]] -= 1
            if out is not None:
                out.write(json.dumps(r) + "\n")
        if out is not None:
            out.flush()
        print(f"  {len(rows)} draws done, {time.perf_counter() - t0:.0f} s", flush=True)

    def jobs():
        # Per kind the next seed to try; blocks no larger than what is still needed.
        nxt = {False: first_seed, True: first_seed}
        while max(need.values()) > 0:
            for moving in (False, True):
                size = min(chunk, need[moving])
                if size <= 0:
                    continue
                lo = nxt[moving]
                nxt[moving] += size
                seeds = [x for x in range(lo, lo + size) if (moving, x) not in done]
                if seeds:
                    yield seeds, moving, brute_agents

    try:
        if workers <= 1:
            for job in jobs():
                keep(_work(job))
        else:
            with mp.Pool(workers) as pool:
                pending: deque = deque()
                for job in jobs():
                    pending.append(pool.apply_async(_work, (job,)))
                    while len(pending) >= 2 * workers:
                        keep(pending.popleft().get())
                while pending:
                    keep(pending.popleft().get())
    finally:
        if out is not None:
            out.close()
    return rows


def report(rows: list[dict], command: str, workers: int) -> str:
    seconds = sum(r["seconds"] for r in rows)
    lines = [
        f"Made by `{command}` on the 2-core machine: {seconds / 3600:.1f} h of checking "
        f"({seconds / max(len(rows), 1):.2f} s a draw) in {workers} processes.",
        "",
    ]
    for title, sel in (("static", False), ("time-augmented", True), ("all", None)):
        part = [r for r in rows if sel is None or r["moving"] == sel]
        lines += [f"## {title} worlds: {len(part)} draws", ""]
        lines += [
            "| claim | checked | failures | undecided (an oracle's budget) "
            "| infeasible, proof beyond the solver's budget |",
            "|---|---|---|---|---|",
        ]
        for claim in CLAIMS:
            checked = sum(r["checked"][claim] for r in part)
            failed = sum(1 for r in part for c, _ in r["failures"] if c == claim)
            undecided = sum(r["undecided"][claim] for r in part)
            budget = sum(r["budget"][claim] for r in part)
            lines.append(f"| {claim} | {checked} | {failed} | {undecided} | {budget} |")
        lines.append("")
    lines += ["## CBS high-level nodes expanded (draws CBS solved within its budget)", ""]
    solved = [r["cbs_nodes"] for r in rows if r["cbs_nodes"] > 0]
    lines += ["| nodes | draws | share |", "|---|---|---|"]
    for lo, hi in SPLIT_BINS:
        n = sum(lo <= x <= hi for x in solved)
        label = f"{lo}" if lo == hi else (f"{lo}-{hi}" if hi < 10**9 else f">= {lo}")
        lines.append(f"| {label} | {n} | {n / max(len(solved), 1):.1%} |")
    split = sum(x > 1 for x in solved)
    lines += [
        "",
        f"Draws that needed a CBS split: {split} of {len(rows)} ({split / max(len(rows), 1):.1%}); "
        f"CBS stopped by its budget on {sum(r['cbs_status'] == 'node_limit' for r in rows)}.",
        "",
    ]
    ratios = np.array([r["lacam_ratio"] for r in rows if "lacam_ratio" in r])
    excess = np.array([r["lacam_excess"] for r in rows if "lacam_excess" in r])
    if ratios.size:
        q = np.percentile(ratios, [50, 90, 99])
        lines += [
            "## LaCAM's first solution over the optimum",
            "",
            "| draws | optimal | median | p90 | p99 | max | mean excess [steps] |",
            "|---|---|---|---|---|---|---|",
            f"| {ratios.size} | {np.mean(excess == 0):.1%} | {q[0]:.3f} | {q[1]:.3f} | {q[2]:.3f} "
            f"| {ratios.max():.3f} | {excess.mean():.2f} |",
            "",
        ]
    second = sum(r.get("lacam_second", False) for r in rows)
    lines += [
        f"LaCAM needed more than {BUDGETS['lacam']} expansions (then got "
        f"{BUDGETS['lacam, feasible']}) on {second} feasible draws.",
        "",
    ]
    by_agents = Counter(r["agents"] for r in rows)
    done = Counter(r["agents"] for r in rows if r["star_done"])
    lines += [
        "## LaCAM* run to completion within its budget, by agents",
        "",
        "| agents | draws | completed |",
        "|---|---|---|",
    ]
    for m in sorted(by_agents):
        lines.append(f"| {m} | {by_agents[m]} | {done[m]} ({done[m] / by_agents[m]:.0%}) |")
    failures = [(r["seed"], r["moving"], c, why) for r in rows for c, why in r["failures"]]
    lines += ["", f"## Failures: {len(failures)}", ""]
    for seed, moving, claim, why in sorted(failures)[:200]:
        lines.append(f"- `claim_draw({seed}, moving={moving})`: {claim}: {why}")
    budgets = ", ".join(f"{k} {v}" for k, v in BUDGETS.items())
    lines += ["", f"Budgets (node or state counts, never a clock): {budgets}; w = {W}.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=1000, help="draws (half static, half moving)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument(
        "--brute-agents",
        type=int,
        default=4,
        help="run the joint A* on draws with at most this many agents",
    )
    ap.add_argument("--out", type=Path)
    ap.add_argument(
        "--store", type=Path, help="JSON lines of finished draws (appended; a rerun resumes)"
    )
    args = ap.parse_args(argv)
    command = "python benchmarks/solver_claims.py " + shlex.join(
        argv if argv is not None else sys.argv[1:]
    )
    rows = run(args.draws, args.workers, args.brute_agents, args.first_seed, args.store)
    text = f"# Solver claims on {len(rows)} random draws\n\n" + report(rows, command, args.workers)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 1 if any(r["failures"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
