"""Where coverage is lost: every (actor, sample) pair that the reach-limited bound calls
coverable but the plan does not cover, attributed to a cause.

For such a pair the drone the latest re-plan assigned to the actor is looked at (none:
``unassigned``), and the first of the coverage rule's conditions it fails names the
cause: ``too far`` / ``too near`` (horizontal range), ``yaw off`` (field of view),
``occluded`` (sight line). Each is split by where the drone is: ``at target`` when it is
within 1 m of its viewpoint's point (the actor's position plus the viewpoint's offset),
``behind`` otherwise; and by whether that point itself would film the actor (range,
sight line, free cell): ``bad view`` when it would not. ``first 6 s`` is the share of the
lost pairs in the shot's first 6 s (the drones' flight from their starts). ``worst
seed`` names the row's seed of least coverage, with its coverage and bound. The
hand-over and route-lag medians are over all of a row's hand-overs (their number in
brackets) and route-lag samples, not over its runs' medians.

Usage::

    python benchmarks/coverage_losses.py --seeds 20 --out results/quality/coverage_losses.md
    python benchmarks/coverage_losses.py --seeds 20 --planner yaw=assigned  # an ablation
    python benchmarks/coverage_losses.py --seeds 20 --horizon 6  # another time.horizon
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import math
from collections import Counter
from dataclasses import replace

import numpy as np

from filmplan import plan, random_scene
from filmplan.bound import coverage_bound
from filmplan.grid import wrap_angle
from filmplan.metrics import coverage_mask, handovers, route_lag
from filmplan.scene import PlannerSettings, TimeSettings

#: The scene format's planning horizon [s] (``time.horizon``).
HORIZON = TimeSettings().horizon
#: (drones, actors, density, map side): Table 1's largest row, the density sweep at 20 %
#: and three with fewer drones than actors.
CONFIGS = (
    (10, 10, 0.15, 32),
    (10, 10, 0.20, 32),
    (2, 5, 0.10, 24),
    (4, 12, 0.10, 32),
    (6, 10, 0.15, 32),
)
CAUSES = ("unassigned", "too far", "too near", "yaw off", "occluded")


def losses(
    config: tuple[int, int, float, int],
    seed: int,
    duration: float,
    planner: PlannerSettings,
    horizon: float = HORIZON,
) -> dict:
    m, n, density, size = config
    time = TimeSettings(duration=duration)
    scene = random_scene(m, n, density, size=size, seed=seed, time=time, planner=planner)
    # The same scene at another horizon (generated at the default one: its actors'
    # spacing is checked over the shot and a horizon beyond it).
    scene = replace(scene, time=replace(time, horizon=horizon))
    p = plan(scene)
    grid, cam = scene.grid, scene.camera
    covered = coverage_mask(grid, cam, p.drones, p.actors)
    coverable = coverage_bound(grid, cam, scene.drones, p.actors)
    replans = p.execution.replans
    times = np.array([rp.t for rp in replans])
    films = np.array([[-1 if a is None else a for a in rp.assignment.actor] for rp in replans])
    _, gaps = handovers(films, times, covered, p.actors[0, :, 0])
    count: Counter[str] = Counter()
    early = 0
    for a, k in np.argwhere(coverable & ~covered):
        t = float(p.actors[a, k, 0])
        early += t < 6.0
        rp = replans[int(np.searchsorted(times, t + 1e-9)) - 1]
        drones = [d for d, actor in enumerate(rp.assignment.actor) if actor == a]
        if not drones:
            count["unassigned"] += 1
            continue
        d = drones[0]
        view = rp.assignment.viewpoint[d]
        actor, drone = p.actors[a, k, 1:3], p.drones[d, k, 1:3]
        rel = actor - drone
        dist = math.hypot(*rel)
        if dist > cam.max_range:
            cause = "too far"
        elif dist < cam.min_range:
            cause = "too near"
        elif abs(wrap_angle(math.atan2(rel[1], rel[0]) - p.drones[d, k, 4])) > cam.half_fov:
            cause = "yaw off"
        else:
            cause = "occluded"
        target = actor + np.asarray(view.offset)
        place = "at target" if math.hypot(*(target - drone)) <= 1.0 else "behind"
        i, j = grid.cell_of(float(target[0]), float(target[1]))
        good = (
            grid.in_bounds(i, j)
            and not grid.blocked[j, i]
            and cam.min_range <= math.hypot(*(target - actor)) <= cam.max_range
            and grid.line_of_sight(tuple(target), tuple(actor))
        )
        count[cause] += 1
        count[f"{cause}: {place}"] += 1
        if not good:
            count[f"{cause}: bad view"] += 1
    return {
        "in_frame": p.metrics["drones_in_frame"],
        "handovers": p.metrics["handovers"]["count"],
        "actor_minutes": n * duration / 60.0,
        "handover_gaps": gaps,
        "route_lag": route_lag(grid, p.execution.routes, scene.time.dt, p.drones).tolist(),
        "pairs": covered.size,
        "covered": int(covered.sum()),
        "coverable": int(coverable.sum()),
        "collisions": p.metrics["collisions"],
        "early": early,
        "count": count,
    }


def arguments(doc: str | None) -> argparse.ArgumentParser:
    """The options of these benchmarks: seeds a row, shot length, workers, output."""
    ap = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    return ap


def main() -> None:
    ap = arguments(__doc__)
    ap.add_argument(
        "--planner",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="planner settings other than the defaults (e.g. yaw=assigned)",
    )
    ap.add_argument("--horizon", type=float, default=HORIZON, help="time.horizon [s]")
    args = ap.parse_args()
    planner = _planner(args.planner)
    jobs = [(c, s) for c in CONFIGS for s in range(args.seeds)]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        configs, seeds = [c for c, _ in jobs], [s for _, s in jobs]
        results = list(
            pool.map(
                losses,
                configs,
                seeds,
                [args.duration] * len(jobs),
                [planner] * len(jobs),
                [args.horizon] * len(jobs),
            )
        )
    head = (
        "| drones / actors / density / map | coverage | bound | coverage / bound | lost "
        "(share of coverable) | first 6 s | "
        + " | ".join(CAUSES)
        + " | of which behind | of which bad view | collisions | drone in frame "
        "| hand-overs per actor-minute | uncovered around a hand-over, median [s] (hand-overs) "
        "| route lag, median [m] | worst seed: coverage (bound) |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for c in CONFIGS:
        runs = [(s, r) for (cc, s), r in zip(jobs, results, strict=True) if cc == c]
        rows = [r for _, r in runs]
        seed, worst = min(runs, key=lambda sr: (sr[1]["covered"] / sr[1]["pairs"], sr[0]))
        pairs = sum(r["pairs"] for r in rows)
        cov, able = sum(r["covered"] for r in rows), sum(r["coverable"] for r in rows)
        lost = able - cov
        total: Counter[str] = sum((r["count"] for r in rows), Counter())
        share = [f"{total[x] / max(lost, 1):.2f}" for x in CAUSES]
        behind = sum(total[f"{x}: behind"] for x in CAUSES[1:])
        bad = sum(total[f"{x}: bad view"] for x in CAUSES[1:])
        lines.append(
            f"| {c[0]} / {c[1]} / {c[2]:.0%} / {c[3]} | {cov / pairs:.3f} | {able / pairs:.3f} "
            f"| {cov / max(able, 1):.3f} | {lost / max(able, 1):.3f} "
            f"| {sum(r['early'] for r in rows) / max(lost, 1):.2f} | "
            + " | ".join(share)
            + f" | {behind / max(lost, 1):.2f} | {bad / max(lost, 1):.2f} "
            f"| {sum(r['collisions'] for r in rows)} "
            + shot_columns(rows)
            + f" {seed}: {worst['covered'] / worst['pairs']:.3f} "
            f"({worst['coverable'] / worst['pairs']:.3f}) |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        cmd = "python benchmarks/coverage_losses.py " + " ".join(
            f"--{k} {v}" for k, v in (("seeds", args.seeds), ("duration", args.duration))
        )
        if args.horizon != HORIZON:
            cmd += f" --horizon {args.horizon:g}"
        if args.planner:
            cmd += " --planner " + " ".join(args.planner)
        with open(args.out, "w") as f:
            f.write(
                "# Where coverage is lost\n\n"
                f"Made by `{cmd} --out {args.out}` ({args.seeds} seeds a row, "
                f"{args.duration:g} s shots, {args.horizon:g} s horizon, `random_scene` with "
                f"seeds 0 to {args.seeds - 1}).\n\n"
                + (__doc__ or "").split("\n\n")[1].replace("\n", " ")
                + "\n\n"
                + text
            )


def shot_columns(rows: list[dict]) -> str:
    """The table's last columns for a row's runs: drone in the shot, hand-overs per
    actor-minute, the median uncovered time around a hand-over (over all the row's
    hand-overs, their number in brackets) and the median route lag (over all its
    samples)."""
    minutes = sum(r["actor_minutes"] for r in rows)
    gaps = [g for r in rows for g in r["handover_gaps"]]
    lags = [x for r in rows for x in r["route_lag"]]
    return (
        f"| {np.mean([r['in_frame'] for r in rows]):.3f} "
        f"| {sum(r['handovers'] for r in rows) / minutes:.2f} "
        + (f"| {np.median(gaps):.2f} ({len(gaps)}) " if gaps else "| – ")
        + (f"| {np.median(lags):.2f} |" if lags else "| – |")
    )


def _planner(items: list[str]) -> PlannerSettings:
    """``PlannerSettings`` with ``KEY=VALUE`` items over its defaults (typed as they are)."""
    base = PlannerSettings()
    changes = {}
    for item in items:
        key, _, value = item.partition("=")
        kind = type(getattr(base, key))
        changes[key] = kind(value)
    return replace(base, **changes)


if __name__ == "__main__":
    main()
