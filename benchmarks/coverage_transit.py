"""Where the scenes of groups lose coverage against the bound, second by second: what the
plan films, what its positions allow, what its routes' cells allow, what routes on the
grid could allow at best, and the bound.

Scenes: those of ``coverage_families.py`` (``crossing``, ``splitting``, ``merging``;
(m, n) = (6, 6) and (8, 6); seeds ``0..S-1``; 20 s shots), one table per density,
planned with the defaults of the day. Per (actor, sample) pair, at the step times
(every ``time.dt``):

- ``plan``: covered (the coverage rule);
- ``all round``: some drone, where the plan flew it, films the actor with a camera that
  films every direction (range and sight line only);
- ``route cells``: the same from the centres of the cells the routes had the drones in;
- ``grid reach``: some drone could be, by then, in a cell whose centre films the actor
  all round, moving one cell a step on the 4-connected grid from its start cell through
  free cells (the route search's move set; actors and other drones ignored): what routes
  that move that way can reach. It is not a bound on ``plan``: flights leave the cell
  centres and cut corners, and each re-plan's routes start from where the flight is. In
  the first seconds it exceeds ``bound``: a route's first move is a whole cell at full
  speed, from rest;
- ``bound``: the reach-limited bound (``coverage_bound``: straight-line reach from rest).

``grid reach`` below ``bound`` is what routes of one 4-connected cell a step cannot get
to in time (the grid's staircase against the straight line, and cell centres against
any point); ``route cells`` below ``grid reach`` is what this planner's routes leave
(one drone per place and time, one actor a drone, and the horizon's choices), and
``plan`` below ``route cells`` what the flight and the yaws lose.

Usage::

    python benchmarks/coverage_transit.py --seeds 12 --out results/quality/coverage_transit.md
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import itertools
import sys
from pathlib import Path

import numpy as np

from filmplan import plan
from filmplan.bound import coverage_bound
from filmplan.metrics import coverage_mask
from filmplan.smooth.aim import filmable

sys.path.insert(0, str(Path(__file__).parent))
from coverage_families import DENSITIES, FAMILIES, SIZES, scene_of  # noqa: E402

BUCKETS = ((0.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, 10.0), (10.0, np.inf))
COLUMNS = ("plan", "all round", "route cells", "grid reach", "bound")


def run(job: tuple[str, float, tuple[int, int], int]) -> np.ndarray:
    """``(len(BUCKETS), len(COLUMNS) + 1)``: per bucket the pairs counted in each column,
    and all pairs."""
    scene = scene_of(job)
    m, n = job[2]
    p = plan(scene)
    grid, cam, dt = scene.grid, scene.camera, scene.time.dt
    t = p.actors[0, :, 0]
    at_steps = np.flatnonzero(np.abs(t / dt - np.rint(t / dt)) < 1e-6)
    k = np.rint(t[at_steps] / dt).astype(int)
    actors = p.actors[:, at_steps, 1:3]  # (n, S, 2)
    centres = grid.centers()
    cells = centres[p.execution.routes[:, k]]  # (m, S, 2)
    flown = p.drones[:, at_steps, 1:3]
    starts = [grid.vertex(*grid.cell_of(float(x), float(y))) for x, y in scene.drones.starts]
    steps_to = grid.distance_maps(starts).min(axis=0)  # (n_vertices,)
    free = np.flatnonzero(~grid.blocked.ravel())
    reach = np.zeros((n, len(k)), dtype=bool)
    for s, step in enumerate(k):
        there = centres[free[steps_to[free] <= step]]
        if len(there):
            where = np.broadcast_to(actors[:, s, None, :], (n, len(there), 2))
            reach[:, s] = filmable(grid, cam, there, where).any(axis=1)

    def all_round(xy: np.ndarray) -> np.ndarray:
        """``(n, S)``: some drone at ``xy`` (``(m, S, 2)``) films the actor all round."""
        return np.any([filmable(grid, cam, xy[d], actors) for d in range(m)], axis=0)

    masks: dict[str, np.ndarray] = {
        "plan": coverage_mask(grid, cam, p.drones, p.actors)[:, at_steps],
        "all round": all_round(flown),
        "route cells": all_round(cells),
        "grid reach": reach,
        "bound": coverage_bound(grid, cam, scene.drones, p.actors)[:, at_steps],
    }
    times = t[at_steps]
    out = np.zeros((len(BUCKETS), len(COLUMNS) + 1), dtype=np.int64)
    for b, (lo, hi) in enumerate(BUCKETS):
        span = (times >= lo) & (times < hi)
        out[b, :-1] = [masks[c][:, span].sum() for c in COLUMNS]
        out[b, -1] = span.sum() * n
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    jobs = list(itertools.product(FAMILIES, DENSITIES, SIZES, range(args.seeds)))
    with cf.ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, jobs))
    lines = []
    for density in DENSITIES:
        total = np.sum([r for j, r in zip(jobs, results, strict=True) if j[1] == density], axis=0)
        lines += [
            f"**{density:.0%} obstacles** ({len(FAMILIES) * len(SIZES) * args.seeds} scenes)",
            "",
            "| time [s] | " + " | ".join(COLUMNS) + " | plan / bound | grid reach / bound |",
            "|---|" + "---|" * (len(COLUMNS) + 2),
        ]
        rows = [*(total[b] for b in range(len(BUCKETS))), total.sum(axis=0)]
        labels = [f"{lo:g}-{hi:g}" if np.isfinite(hi) else f"{lo:g}-20" for lo, hi in BUCKETS]
        for label, row in zip([*labels, "whole shot"], rows, strict=True):
            share = row[:-1] / row[-1]
            lines.append(
                f"| {label} | "
                + " | ".join(f"{x:.3f}" for x in share)
                + f" | {row[0] / row[4]:.3f} | {row[3] / row[4]:.3f} |"
            )
        lines.append("")
    text = "\n".join(lines)
    print(text)
    if args.out:
        cmd = f"python benchmarks/coverage_transit.py --seeds {args.seeds} --out {args.out}"
        args.out.write_text(
            "# Where the scenes of groups lose coverage, second by second\n\n"
            f"Made by `{cmd}`. Shares of the (actor, step) pairs; the columns are those of"
            " the benchmark's notes:\n\n"
            + (__doc__ or "").split("\n\n")[2]
            + "\n\n"
            + (__doc__ or "").split("\n\n")[3].replace("\n", " ")
            + "\n\n"
            + text
        )


if __name__ == "__main__":
    main()
