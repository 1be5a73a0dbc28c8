"""What the casadi/Ipopt repair (``planner.refine: repair``) buys and costs, against the
default ``off``: the same shots planned both ways, one after the other in one process.

Per row and setting: mean coverage and the worst seed's, collisions, Ipopt solves (the
plan's ``refine_solves``), the flights they gave (source ``refined``), the flights held
or flown out of the way instead (``held``, ``dash``, ``escape``), the whole re-plan's
median and 95th percentile, and the share of the re-plan time spent in the repair. Each
worker first plans a short 2 x 2 shot, untimed (loading compiled code), and the settings
take turns at going first, seed by seed. The
rows are the scenes of ``coverage_losses.py`` and 20 drones filming 20 actors on a 48 x
48 map at 15 % (``--seeds-20`` seeds). Ratios within a run compare; absolute times
depend on the machine and on what else runs on it.

Usage::

    python benchmarks/refine_cost.py --seeds 20 --seeds-20 6 --out results/speed/refine_cost.md
"""

from __future__ import annotations

import concurrent.futures as cf
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from filmplan import plan, random_scene
from filmplan.scene import TimeSettings

sys.path.insert(0, str(Path(__file__).parent))
from coverage_losses import CONFIGS, arguments  # noqa: E402

SETTINGS = ("off", "repair")
FALLBACKS = ("held", "dash", "escape")


def shot(config: tuple[int, int, float, int], seed: int, duration: float) -> dict[str, dict]:
    """Per setting, one shot's figures."""
    m, n, density, size = config
    scene = random_scene(m, n, density, size=size, seed=seed, time=TimeSettings(duration=duration))
    out = {}
    for setting in SETTINGS if seed % 2 == 0 else SETTINGS[::-1]:
        p = plan(replace(scene, planner=replace(scene.planner, refine=setting)))
        records = [rp.trajectory for rp in p.execution.replans if rp.trajectory is not None]
        sources = p.metrics["trajectory_sources"]
        out[setting] = {
            "coverage": p.metrics["coverage"],
            "collisions": p.metrics["collisions"],
            "solves": sum(r.refine_solves for r in records),
            "refined": sources.get("refined", 0),
            "fallback": sum(sources.get(s, 0) for s in FALLBACKS),
            "total": [rp.timing["total"] for rp in p.execution.replans],
            "refine": sum(rp.timing.get("refine", 0.0) for rp in p.execution.replans),
        }
    return out


def warm_up() -> None:
    """Plan a short 2 x 2 shot, so that loading compiled code is not timed."""
    plan(random_scene(2, 2, 0.1, size=12, seed=0, time=TimeSettings(duration=2.0)))


def main() -> None:
    ap = arguments(__doc__)
    ap.add_argument("--seeds-20", type=int, default=6, help="seeds of the 20 x 20 row")
    args = ap.parse_args()
    configs = [*CONFIGS, (20, 20, 0.15, 48)]
    jobs = [(c, s) for c in configs for s in range(args.seeds if c[0] < 20 else args.seeds_20)]
    with cf.ProcessPoolExecutor(args.workers, initializer=warm_up) as pool:
        results = list(
            pool.map(
                shot,
                [c for c, _ in jobs],
                [s for _, s in jobs],
                [args.duration] * len(jobs),
            )
        )
    head = (
        "| drones / actors / density / map | refine | shots | coverage | worst seed "
        "| collisions | Ipopt solves | refined flights | held, dash or escape "
        "| re-plan median [ms] | re-plan p95 [ms] | repair share of re-plan time |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for c in configs:
        runs = [(s, r) for (cc, s), r in zip(jobs, results, strict=True) if cc == c]
        for setting in SETTINGS:
            rows = [(s, r[setting]) for s, r in runs]
            seed, worst = min(rows, key=lambda sr: (sr[1]["coverage"], sr[0]))
            total = np.array([t for _, r in rows for t in r["total"]])
            lines.append(
                f"| {c[0]} / {c[1]} / {c[2]:.0%} / {c[3]} | {setting} | {len(rows)} "
                f"| {np.mean([r['coverage'] for _, r in rows]):.4f} "
                f"| {seed}: {worst['coverage']:.4f} "
                f"| {sum(r['collisions'] for _, r in rows)} "
                f"| {sum(r['solves'] for _, r in rows)} "
                f"| {sum(r['refined'] for _, r in rows)} "
                f"| {sum(r['fallback'] for _, r in rows)} "
                f"| {np.median(total) * 1e3:.0f} | {np.percentile(total, 95) * 1e3:.0f} "
                f"| {sum(r['refine'] for _, r in rows) / total.sum():.2f} |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(
            "# The Ipopt repair's cost\n\n"
            f"Made by `python benchmarks/refine_cost.py --seeds {args.seeds} --seeds-20 "
            f"{args.seeds_20} --duration {args.duration:g} --out {args.out}` "
            f"({args.duration:g} s shots, seeds from 0).\n\n"
            + (__doc__ or "").split("\n\n")[0].replace("\n", " ")
            + "\n\n"
            + text
        )


if __name__ == "__main__":
    main()
