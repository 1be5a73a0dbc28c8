"""Each filming-quality item of the planner switched off alone, on the scenes of
``coverage_losses.py``: coverage, its ratio to the bound, drones in the shot, hand-overs
and the route lag, per configuration.

The variants are ``planner:`` settings over the defaults (docs/formats/scene.md):

- ``all on``: the defaults;
- ``aim off`` (``yaw: assigned``): each camera on its own actor, never on the actor that
  most needs it;
- ``window on`` (``view_cost: window``): a viewpoint costs the steps of the horizon the
  drone would not film from it, not only the steps until it catches it;
- ``catch off`` (``view_cost: distance``): the steps to the viewpoint's cell now (the
  paper's cost);
- ``hysteresis off`` (``switch_penalty: 0``): nothing holds a drone on its actor;
- ``group frame off`` (``frame: clear``): the frame turned only to keep other drones
  out of the shot, not to hold the actors nobody films;
- ``frame off`` (``frame: centred``): the actor in the middle of the shot, other drones
  and other actors or not;
- ``reaim off`` (``reaim: planned``): each camera's yaw as chosen while its flight was
  planned, not chosen again on the flown positions against every other camera;
- ``lag off`` (``share_lag: 0``): the second, sharing walk ends as near its viewpoint's
  track as the drone can be, never behind it to film the actors no other drone films;
- ``share off`` (``approach: film``): the walk counts the drone's own actor only, not
  the actors no other drone films;
- ``approach off`` (``approach: direct``): the drone's goal track is its viewpoint's,
  reached by the shortest route, not the walk that films on its way.

Usage::

    python benchmarks/coverage_ablation.py --seeds 20 --out results/quality/coverage_ablation.md
"""

from __future__ import annotations

import concurrent.futures as cf
import sys
from dataclasses import replace
from pathlib import Path

from filmplan.scene import PlannerSettings

sys.path.insert(0, str(Path(__file__).parent))
from coverage_losses import CONFIGS, arguments, losses, shot_columns  # noqa: E402

VARIANTS: tuple[tuple[str, dict], ...] = (
    ("all on", {}),
    ("aim off", {"yaw": "assigned"}),
    ("window on", {"view_cost": "window"}),
    ("catch off", {"view_cost": "distance"}),
    ("hysteresis off", {"switch_penalty": 0.0}),
    ("group frame off", {"frame": "clear"}),
    ("frame off", {"frame": "centred"}),
    ("reaim off", {"reaim": "planned"}),
    ("lag off", {"share_lag": 0}),
    ("share off", {"approach": "film"}),
    ("approach off", {"approach": "direct"}),
)


def main() -> None:
    args = arguments(__doc__).parse_args()
    jobs = [(v, c, s) for v in range(len(VARIANTS)) for c in CONFIGS for s in range(args.seeds)]
    planners = [replace(PlannerSettings(), **changes) for _, changes in VARIANTS]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        results = list(
            pool.map(
                losses,
                [c for _, c, _ in jobs],
                [s for _, _, s in jobs],
                [args.duration] * len(jobs),
                [planners[v] for v, _, _ in jobs],
            )
        )
    head = (
        "| drones / actors / density | variant | coverage | coverage / bound | collisions "
        "| drone in the shot | hand-overs per actor-minute "
        "| uncovered around a hand-over, median [s] (hand-overs) | route lag, median [m] |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for c in CONFIGS:
        for v, (name, _) in enumerate(VARIANTS):
            rows = [r for (vv, cc, _), r in zip(jobs, results, strict=True) if (vv, cc) == (v, c)]
            pairs = sum(r["pairs"] for r in rows)
            cov, able = sum(r["covered"] for r in rows), sum(r["coverable"] for r in rows)
            lines.append(
                f"| {c[0]} / {c[1]} / {c[2]:.0%} | {name} | {cov / pairs:.3f} "
                f"| {cov / max(able, 1):.3f} | {sum(r['collisions'] for r in rows)} "
                + shot_columns(rows)
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        cmd = f"python benchmarks/coverage_ablation.py --seeds {args.seeds} --out {args.out}"
        with open(args.out, "w") as f:
            f.write(
                "# Filming quality: each item switched off alone\n\n"
                f"Made by `{cmd}` ({args.seeds} seeds a row, {args.duration:g} s shots, "
                "`random_scene` with seeds 0 and up, the configurations of "
                "`coverage_losses.py`).\n\n"
                + (__doc__ or "").split("\n\n")[1].replace("\n", " ")
                + "\n\n"
                + "\n".join(
                    f"- `{name}`: " + (", ".join(f"{k}: {v}" for k, v in ch.items()) or "defaults")
                    for name, ch in VARIANTS
                )
                + "\n\n"
                + text
            )


if __name__ == "__main__":
    main()
