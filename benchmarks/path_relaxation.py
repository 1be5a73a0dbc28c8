"""How much a bound that keeps each drone on one speed-limited path could tighten the
coverage bound, on the scenes of groups (``coverage_families.py``'s).

The coverage bound lets every drone be anywhere in its reach at every sample,
independently of the sample before. A bound that keeps each drone on one path would be
the optimum of this relaxation:

* at the *block times* (every ``--block`` seconds and the last sample) a drone is in one
  patch of a raster of the map (``--subdivision`` a side per cell); consecutive block
  patches are at most ``max_speed`` times the time between them apart (their nearest
  points), the first holds the start, each is within reach of it;
* at a sample ``delta`` seconds from its nearest block time the drone is in a patch at
  most ``max_speed delta`` from that block's and within its own reach; there, with one yaw
  bin, it films at most the actors that configuration may film
  (``filmplan.bound.assignment_bound``'s tests: range, not hidden, a direction in
  the bin's widened field of view); obstacles between samples are ignored.

Every flight obeying the speed bound is such a path, so that optimum would bound
coverage (each plan here is checked to be one: its samples' patches keep to those steps
and reaches, and every pair a drone films its patch and yaw bin may film). It is not
computed here; a lower bound on it is: the drones in turn each take the path (a dynamic
programme over the block patches) that films the most pairs no drone before it films.
So ``coverage / greedy`` is the most any bound of this relaxation could raise the ratio
to, and ``greedy / bound`` how much of the coverage bound it could at most remove.

Usage::

    python benchmarks/path_relaxation.py --seeds 4 --out results/quality/path_relaxation.md
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import itertools
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from filmplan import plan
from filmplan.bound import (
    YAW_BINS,
    _World,  # the coverage bound's patches and sight-line test
    coverage_bound,
    reach,
)
from filmplan.grid import Grid
from filmplan.metrics import coverage_mask
from filmplan.scene import FOV_TOLERANCE, Camera, Drones

sys.path.insert(0, str(Path(__file__).parent))
from coverage_families import DENSITIES, FAMILIES, SIZES, grouped, scene_of  # noqa: E402
from coverage_losses import HORIZON, _planner  # noqa: E402

#: Slack [m, rad] by which every test leans towards "may film" (as the bound's).
EPS = 1e-9


class Paths:
    """The relaxed paths over a raster of patches: what each configuration may film,
    where each drone may be, and the dynamic programme (module notes)."""

    def __init__(
        self,
        grid: Grid,
        camera: Camera,
        drones: Drones,
        actors: np.ndarray,
        coverable: np.ndarray,
        subdivision: int,
        yaw_bins: int,
        block: float,
    ):
        n, T = coverable.shape
        starts, accel = np.asarray(drones.starts, dtype=float), drones.max_accel
        world = _World(grid, subdivision, starts, camera)
        times = actors[0, :, 0]
        radius = reach(times, drones.max_speed, accel)
        H, W = world.blocked.shape
        self.shape = (H * subdivision, W * subdivision)
        j, i, u, v = np.unravel_index(np.arange(world.index.size), (H, W, subdivision, subdivision))
        raster = (j * subdivision + v) * self.shape[1] + (i * subdivision + u)
        m, P = len(starts), self.shape[0] * self.shape[1]
        near = np.empty((m, P))
        near[:, raster] = world.from_each
        # Per sample, actor, patch and yaw bin: that configuration may film the actor.
        width = 2 * np.pi / yaw_bins
        bin_mid = width * (np.arange(yaw_bins) + 0.5)
        bin_half = 0.5 * width + camera.half_fov + FOV_TOLERANCE
        self.films = np.zeros((n, T, P, yaw_bins), dtype=bool)
        for a, k in zip(*np.nonzero(coverable), strict=True):
            index, mid, half = world.visible(actors[a, k, 1:3], float(radius[k]))
            gap = np.abs((mid[:, None] - bin_mid[None] + np.pi) % (2 * np.pi) - np.pi)
            self.films[a, k, raster[index]] = gap <= half[:, None] + bin_half + EPS
        # Where each drone may be at each sample: within its own reach.
        self.inside = near[:, None, :] <= radius[None, :, None] + EPS  # (m, T, P)
        self.begin = near <= EPS  # the patches holding each start
        # Block times; per sample its block and how far [m] it may be from there.
        step = max(1, round(block / float(times[1] - times[0]))) if T > 1 else 1
        self.ticks = np.unique(np.append(np.arange(0, T, step), T - 1))
        self.owner = np.abs(times[:, None] - times[self.ticks][None]).argmin(axis=1)
        slack = 1e-3  # [m]: the samples' rounding, and floating point
        side = self.side = grid.cell_size / subdivision
        self.yaw_bins = yaw_bins
        spread = drones.max_speed * np.abs(times - times[self.ticks][self.owner]) + slack
        hops = drones.max_speed * np.diff(times[self.ticks]) + slack
        self.spread = [_footprint(float(r), side) for r in spread]
        self.hops = [_footprint(float(r), side) for r in hops]

    def best_paths(self, price: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per drone its best path's priced pairs ``(m,)`` and the pairs it films there
        ``(m, n, T)``, under the prices ``(n, T)``."""
        from scipy.ndimage import maximum_filter

        n, T, P, _ = self.films.shape
        rows, cols = self.shape
        value = np.zeros(self.films.shape[1:])
        for a in range(n):
            value += self.films[a] * price[a][:, None, None]
        bins = value.argmax(axis=-1)  # (T, P)
        gain = np.where(self.inside, value.max(axis=-1)[None], 0.0).reshape(-1, T, rows, cols)
        m, B = gain.shape[0], len(self.ticks)
        credit = np.zeros((m, B, rows, cols))
        for k in range(T):
            fp = self.spread[k]
            credit[:, self.owner[k]] += maximum_filter(
                gain[:, k], footprint=fp[None], mode="constant", cval=0.0
            )
        # The dynamic programme over the block patches, each within reach.
        reachable = self.inside[:, self.ticks].reshape(m, B, rows, cols)
        best = np.where(self.begin.reshape(m, rows, cols), credit[:, 0], -np.inf)
        layers = [best]
        for b in range(1, B):
            fp = self.hops[b - 1]
            best = maximum_filter(best, footprint=fp[None], mode="constant", cval=-np.inf)
            best = np.where(reachable[:, b], best + credit[:, b], -np.inf)
            layers.append(best)
        values = best.reshape(m, -1).max(axis=1)
        # Back along each drone's best path: its block patches, then per sample the
        # patch and yaw bin credited, and the actors that configuration may film.
        filmed = np.zeros((m, n, T))
        for d in range(m):
            at = int(np.argmax(layers[-1][d]))
            path = [at]
            for b in range(B - 1, 0, -1):
                at = _best_near(layers[b - 1][d], at, self.hops[b - 1])
                path.append(at)
            path.reverse()
            for k in range(T):
                patch = _best_near(gain[d, k], path[self.owner[k]], self.spread[k])
                if gain[d, k].reshape(-1)[patch] > 0.0:
                    filmed[d, :, k] = self.films[:, k, patch, bins[k, patch]]
        return values, filmed


def _footprint(rho: float, side: float) -> np.ndarray:
    """The offsets (in patches of ``side``) of the patches whose nearest point is within
    ``rho`` of a patch's nearest point, as a square bool array."""
    k = math.floor(rho / side) + 1
    gap = np.maximum(np.abs(np.arange(-k, k + 1)) - 1, 0) * side
    return np.hypot(gap[:, None], gap[None, :]) <= rho


def _best_near(values: np.ndarray, at: int, fp: np.ndarray) -> int:
    """The flat index of the largest of ``values`` ``(rows, cols)`` at the offsets ``fp``
    around the flat index ``at``."""
    rows, cols = values.shape
    k = fp.shape[0] // 2
    r, c = divmod(at, cols)
    r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, rows), max(c - k, 0), min(c + k + 1, cols)
    mask = fp[r0 - r + k : r1 - r + k, c0 - c + k : c1 - c + k]
    window = np.where(mask, values[r0:r1, c0:c1], -np.inf)
    wr, wc = np.unravel_index(int(np.argmax(window)), window.shape)
    return int((r0 + wr) * cols + c0 + wc)


def greedy(paths: Paths, coverable: np.ndarray) -> int:
    """Pairs the drones' paths film together when each in turn takes the path filming
    the most pairs not yet filmed: a solution of the relaxation, so at most its
    optimum."""
    left = coverable.astype(float)
    for d in range(paths.inside.shape[0]):
        filmed = paths.best_paths(left)[1][d]
        left *= 1.0 - filmed
    return int(coverable.sum() - left.sum())


def check(paths: Paths, drones: np.ndarray, filmed: np.ndarray) -> None:
    """Assert that each drone's samples ``(m, T, 5)`` are a path of the relaxation and
    that every pair it films (``filmed`` ``(m, n, T)``) its configuration there may film:
    the premise that makes the relaxation's optimum a bound, held on this plan."""
    rows, cols = paths.shape
    xy = drones[:, :, 1:3] / paths.side
    at = np.clip(np.floor(xy[..., 1]), 0, rows - 1) * cols + np.clip(
        np.floor(xy[..., 0]), 0, cols - 1
    )
    at = at.astype(np.int64)  # (m, T) the patch of each sample
    width = 2 * np.pi / paths.yaw_bins
    yaw_bin = np.floor((drones[:, :, 4] % (2 * np.pi)) / width).astype(np.int64) % paths.yaw_bins

    def near(a: np.ndarray, b: np.ndarray, fp: np.ndarray) -> np.ndarray:
        k = fp.shape[0] // 2
        dr, dc = a // cols - b // cols, a % cols - b % cols
        ok = (np.abs(dr) <= k) & (np.abs(dc) <= k)
        return ok & fp[np.clip(dr + k, 0, 2 * k), np.clip(dc + k, 0, 2 * k)]

    for d in range(len(drones)):
        ticks = at[d, paths.ticks]
        assert paths.begin[d, ticks[0]], d
        for b in range(1, len(ticks)):
            assert near(ticks[b : b + 1], ticks[b - 1 : b], paths.hops[b - 1])[0], (d, b)
        for k in range(drones.shape[1]):
            assert paths.inside[d, k, at[d, k]], (d, k)
            assert near(at[d, k : k + 1], ticks[paths.owner[k]][None], paths.spread[k])[0], (d, k)
            for a in np.flatnonzero(filmed[d, :, k]):
                assert paths.films[a, k, at[d, k], yaw_bin[d, k]], (d, a, k)


def run(job: tuple, subdivision: int, block: float) -> dict:
    scene = scene_of(job, _planner([]))
    scene = replace(scene, time=replace(scene.time, horizon=HORIZON))
    p = plan(scene)
    grid, camera, drones = scene.grid, scene.camera, scene.drones
    covered = int(coverage_mask(grid, camera, p.drones, p.actors).sum())
    bound = coverage_bound(grid, camera, drones, p.actors)
    paths = Paths(grid, camera, drones, p.actors, bound, subdivision, YAW_BINS, block)
    by_drone = np.stack(
        [coverage_mask(grid, camera, p.drones[d : d + 1], p.actors) for d in range(len(p.drones))]
    )
    check(paths, p.drones, by_drone)
    return {"covered": covered, "bound": int(bound.sum()), "greedy": greedy(paths, bound)}


def _row(label: str, rows: list[dict]) -> str:
    cov = np.array([r["covered"] for r in rows], dtype=float)
    bound = np.array([r["bound"] for r in rows], dtype=float)
    best = np.array([r["greedy"] for r in rows], dtype=float)
    return (
        f"| {label} | {len(rows)} | {np.median(cov / bound):.3f} | {np.median(cov / best):.3f} "
        f"| {np.median(best / bound):.3f} | {np.min(best / bound):.3f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--subdivision", type=int, default=2)
    ap.add_argument("--block", type=float, default=1.0, help="seconds between block times")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    jobs = list(itertools.product(FAMILIES, DENSITIES, SIZES, range(args.seeds)))
    with cf.ProcessPoolExecutor(args.workers) as pool:
        n = len(jobs)
        results = list(pool.map(run, jobs, [args.subdivision] * n, [args.block] * n))
    lines = [
        "| scenes | runs | coverage / bound (median) | coverage / greedy (median) "
        "| greedy / bound: median | least |",
        "|---|---|---|---|---|---|",
        *grouped(jobs, results, _row),
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        cmd = (
            f"python benchmarks/path_relaxation.py --seeds {args.seeds} "
            f"--subdivision {args.subdivision} --block {args.block:g}"
        )
        Path(args.out).write_text(
            "# How much a path-keeping bound could tighten the coverage bound\n\n"
            f"Made by `{cmd} --out {args.out}`.\n\n"
            + (__doc__ or "").split("\n", 2)[2].split("Usage::")[0].lstrip("\n")
            + text
        )


if __name__ == "__main__":
    main()
