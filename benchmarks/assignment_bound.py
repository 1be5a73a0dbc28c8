"""How much tighter the assignment bound is than the coverage bound, on the scenes of
``coverage_losses.py``.

Per row: coverage, the coverage bound (``metrics.coverage_bound``: the share of pairs
some drone could film, each pair on its own) and the assignment bound
(:func:`filmplan.bound.assignment_bound`: per sample, each drone at one point with one
yaw), both as shares of the pairs, coverage over each, the lowest seed's ratios, and
what each bound takes to compute per shot.

Usage::

    python benchmarks/assignment_bound.py --seeds 10 --out results/quality/assignment_bound.md
"""

from __future__ import annotations

import concurrent.futures as cf
import sys
import time
from pathlib import Path

import numpy as np

from filmplan import plan, random_scene
from filmplan.bound import assignment_bound, coverage_bound
from filmplan.metrics import coverage_mask
from filmplan.scene import TimeSettings

sys.path.insert(0, str(Path(__file__).parent))
from coverage_losses import CONFIGS, arguments  # noqa: E402


def shot(config: tuple[int, int, float, int], seed: int, duration: float) -> dict:
    """One shot's pairs filmed, pairs under each bound and the bounds' times [s]."""
    m, n, density, size = config
    scene = random_scene(m, n, density, size=size, seed=seed, time=TimeSettings(duration=duration))
    p = plan(scene)
    grid, cam = scene.grid, scene.camera
    covered = coverage_mask(grid, cam, p.drones, p.actors)
    c0 = time.perf_counter()
    coverable = coverage_bound(grid, cam, scene.drones, p.actors)
    c1 = time.perf_counter()
    assigned = assignment_bound(grid, cam, scene.drones, p.actors, coverable=coverable)
    c2 = time.perf_counter()
    if (covered.sum(axis=0) > assigned).any():  # a defect of the bound
        raise AssertionError(f"assignment bound broken: {scene.name}")
    return {
        "pairs": covered.size,
        "covered": int(covered.sum()),
        "coverable": int(coverable.sum()),
        "assigned": int(assigned.sum()),
        "t_bound": c1 - c0,
        "t_assigned": c2 - c1,
    }


def main() -> None:
    args = arguments(__doc__).parse_args()
    jobs = [(c, s) for c in CONFIGS for s in range(args.seeds)]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        results = list(
            pool.map(shot, [c for c, _ in jobs], [s for _, s in jobs], [args.duration] * len(jobs))
        )
    head = (
        "| drones / actors / density / map | coverage | coverage bound | assignment bound "
        "| coverage / coverage bound | coverage / assignment bound "
        "| lowest seed: / coverage bound, / assignment bound "
        "| coverage bound per shot [s] | assignment bound per shot [s] |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for c in CONFIGS:
        runs = [(s, r) for (cc, s), r in zip(jobs, results, strict=True) if cc == c]
        rows = [r for _, r in runs]
        seed, low = min(runs, key=lambda sr: (sr[1]["covered"] / sr[1]["coverable"], sr[0]))
        pairs, cov = sum(r["pairs"] for r in rows), sum(r["covered"] for r in rows)
        able, assigned = sum(r["coverable"] for r in rows), sum(r["assigned"] for r in rows)
        lines.append(
            f"| {c[0]} / {c[1]} / {c[2]:.0%} / {c[3]} | {cov / pairs:.3f} | {able / pairs:.3f} "
            f"| {assigned / pairs:.3f} | {cov / able:.3f} | {cov / assigned:.3f} "
            f"| {seed}: {low['covered'] / low['coverable']:.3f}, "
            f"{low['covered'] / low['assigned']:.3f} "
            f"| {np.median([r['t_bound'] for r in rows]):.2f} "
            f"| {np.median([r['t_assigned'] for r in rows]):.2f} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(
            "# The assignment bound against the coverage bound\n\n"
            f"Made by `python benchmarks/assignment_bound.py --seeds {args.seeds} --duration "
            f"{args.duration:g} --out {args.out}` ({args.duration:g} s shots, seeds 0 to "
            f"{args.seeds - 1} of `random_scene`, the defaults of the day).\n\n"
            + (__doc__ or "").split("\n\n")[1].replace("\n", " ")
            + "\n\n"
            + text
        )


if __name__ == "__main__":
    main()
