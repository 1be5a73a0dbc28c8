"""Coverage against its bound on scenes of groups of actors that cross, split and merge,
with at least as many drones as actors: the ratio per scene family and per density.

Scenes: ``random_scene(m, n, density, size=32, seed=s, group=family)`` for the families
``crossing``, ``splitting``, ``merging``, densities 0, 10 and 20 %, (m, n) = (6, 6) and
(8, 6), seeds ``0..S-1`` (20 s shots); every scene is planned with the defaults of the
day (or ``--planner KEY=VALUE`` over them) and the scene format's ``time.horizon``
(or ``--horizon``). With ``--bound assignment`` the bound is
:func:`filmplan.bound.assignment_bound` (per sample, each drone at one point with one
yaw) instead of the plan's ``coverage_bound``. With ``--against KEY=VALUE`` every scene
is planned again with those settings over the defaults instead, and a second table pairs
the two per scene: the mean ratio of each, their 10th percentiles, and the scenes on
which the defaults film a larger and a smaller share of the bound.

Usage::

    python benchmarks/coverage_families.py --seeds 12 --out results/quality/coverage_families.md
    python benchmarks/coverage_families.py --seeds 12 --bound assignment
    python benchmarks/coverage_families.py --seeds 12 --against share_value=0.5
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import itertools
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from filmplan import plan, random_scene
from filmplan.bound import assignment_bound
from filmplan.metrics import coverage_mask
from filmplan.scene import PlannerSettings, Scene, TimeSettings

sys.path.insert(0, str(Path(__file__).parent))
from coverage_losses import HORIZON, _planner  # noqa: E402

FAMILIES = ("crossing", "splitting", "merging")
DENSITIES = (0.0, 0.1, 0.2)
SIZES = ((6, 6), (8, 6))


def scene_of(
    job: tuple[str, float, tuple[int, int], int], planner: PlannerSettings | None = None
) -> Scene:
    """The scene of a job ``(family, density, (m, n), seed)``: a 20 s shot on 32 x 32."""
    family, density, (m, n), seed = job
    time = TimeSettings(duration=20.0)
    return random_scene(m, n, density, size=32, seed=seed, group=family, time=time, planner=planner)


def run(
    job: tuple[str, float, tuple[int, int], int],
    planner: PlannerSettings,
    horizon: float = HORIZON,
    bound: str = "coverage",
) -> dict:
    scene = scene_of(job, planner)
    # The same scene at another horizon (as in coverage_losses.losses).
    scene = replace(scene, time=replace(scene.time, horizon=horizon))
    p = plan(scene)
    metrics = p.metrics
    share, ratio = metrics["coverage_bound"], metrics["coverage_ratio"]
    if bound == "assignment":
        covered = coverage_mask(scene.grid, scene.camera, p.drones, p.actors)
        able = int(assignment_bound(scene.grid, scene.camera, scene.drones, p.actors).sum())
        share, ratio = able / covered.size, (covered.sum() / able if able else None)
    return {
        "coverage": metrics["coverage"],
        "bound": share,
        "ratio": ratio,
        "collisions": metrics["collisions"],
    }


def grouped(jobs: list[tuple], results: list, row: Callable[[str, list], str]) -> list[str]:
    """Table rows ``row(label, results)``: all the jobs, then per family, then per density."""
    pairs = list(zip(jobs, results, strict=True))
    return [
        row("all", results),
        *(row(f, [r for j, r in pairs if j[0] == f]) for f in FAMILIES),
        *(row(f"density {d:.0%}", [r for j, r in pairs if j[1] == d]) for d in DENSITIES),
    ]


def _row(label: str, rows: list[dict]) -> str:
    r = np.array([x["ratio"] for x in rows if x["ratio"] is not None])
    cov = np.array([x["coverage"] for x in rows])
    bound = np.array([x["bound"] for x in rows])
    return (
        f"| {label} | {len(rows)} | {np.median(cov):.3f} | {np.median(bound):.3f} "
        f"| {np.median(r):.3f} | {np.percentile(r, 10):.3f} | {r.min():.3f} "
        f"| {sum(x['collisions'] for x in rows)} |"
    )


def _paired(label: str, rows: list[tuple[dict, dict]]) -> str:
    """A row of ``(now, against)`` pairs: the mean ratios, their 10th percentiles, and
    the scenes on which ``now`` is above and below (rounded to 3 places, as printed)."""
    pairs = [(a["ratio"], b["ratio"]) for a, b in rows if None not in (a["ratio"], b["ratio"])]
    now, was = np.array(pairs).T
    diff = np.round(now, 3) - np.round(was, 3)
    return (
        f"| {label} | {len(pairs)} | {was.mean():.3f} | {now.mean():.3f} "
        f"| {np.percentile(was, 10):.3f} | {np.percentile(now, 10):.3f} "
        f"| {int((diff > 0).sum())} | {int((diff < 0).sum())} "
        f"| {sum(a['collisions'] + b['collisions'] for a, b in rows)} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--planner", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--horizon", type=float, default=HORIZON, help="time.horizon [s]")
    ap.add_argument("--bound", choices=("coverage", "assignment"), default="coverage")
    ap.add_argument("--against", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    planner = _planner(args.planner)
    jobs = list(itertools.product(FAMILIES, DENSITIES, SIZES, range(args.seeds)))
    n = len(jobs)
    with cf.ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, jobs, [planner] * n, [args.horizon] * n, [args.bound] * n))
        if args.against:
            other = [_planner(args.planner + args.against)] * n
            against = list(pool.map(run, jobs, other, [args.horizon] * n, [args.bound] * n))
    head = (
        "| scenes | runs | coverage (median) | bound (median) | coverage / bound: median "
        "| 10th percentile | worst | collisions |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|", *grouped(jobs, results, _row)]
    if args.against:
        lines += [
            "",
            f"Against `{' '.join(args.against)}`, scene by scene (coverage / bound):",
            "",
            "| scenes | runs | against: mean | now: mean | against: 10th percentile "
            "| now: 10th percentile | now above | now below | collisions |",
            "|---|---|---|---|---|---|---|---|---|",
            *grouped(jobs, list(zip(results, against, strict=True)), _paired),
        ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        cmd = f"python benchmarks/coverage_families.py --seeds {args.seeds}"
        if args.horizon != HORIZON:
            cmd += f" --horizon {args.horizon:g}"
        if args.planner:
            cmd += " --planner " + " ".join(args.planner)
        if args.bound != "coverage":
            cmd += f" --bound {args.bound}"
        if args.against:
            cmd += " --against " + " ".join(args.against)
        Path(args.out).write_text(
            "# Coverage against "
            + ("its bound" if args.bound == "coverage" else f"the {args.bound} bound")
            + " on scenes of groups\n\n"
            f"Made by `{cmd} --out {args.out}`.\n\n"
            + (__doc__ or "").split("\n\n")[1].replace("\n", " ")
            + "\n\n"
            + text
        )


if __name__ == "__main__":
    main()
