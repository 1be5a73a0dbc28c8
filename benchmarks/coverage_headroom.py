"""What the cameras' yaws lose and what the drones' positions lose: coverage at the
positions the plan flew, with three ways of pointing the cameras, on the scenes of
``coverage_losses.py``.

Per (actor, 10 Hz sample) pair, with the drones where the plan has them:

- ``plan``: the plan's own yaws (its coverage);
- ``one yaw, greedy``: at each sample on its own (no yaw-rate limit), one yaw per drone
  chosen greedily, the drone and frame that film the most actors not yet filmed first
  (each frame edged on, or centred on, an actor it can film); greedy, so a lower
  estimate of the best single yaw's coverage and sometimes below the plan's;
- ``all round``: cameras that film every direction at once (range and sight line
  only): what the positions allow whatever the yaws;
- ``bound``: the reach-limited bound (``metrics.coverage_bound``).

``plan`` below ``one yaw`` is coverage the aim could add where the drones are; ``all
round`` below ``bound`` is coverage only other positions could add. Each is split into
the shot's first 6 s (the drones' flight from their starts) and the rest.

A second table follows the first seconds bucket by bucket, with the assignment bound
(``bound.assignment_bound``: each drone at one point with one yaw) beside the coverage
bound. A third says, of the pairs of the first 6 s that are coverable but that no drone
films even all round, which drones could have filmed them (``bound.coverable_by``, each
drone alone): some such drone films no actor at all then (*idle*; of those, how often
it is the drone the actor is assigned to), or every such drone films another actor then
(*busy*).

Usage::

    python benchmarks/coverage_headroom.py --seeds 10 --out results/quality/coverage_headroom.md
"""

from __future__ import annotations

import concurrent.futures as cf
import sys
from pathlib import Path

import numpy as np

from filmplan import plan, random_scene
from filmplan.bound import assignment_bound, coverable_by, coverage_bound
from filmplan.grid import wrap_angle
from filmplan.metrics import coverage_mask
from filmplan.scene import Scene, TimeSettings
from filmplan.smooth.aim import filmable

sys.path.insert(0, str(Path(__file__).parent))
from coverage_losses import CONFIGS, arguments  # noqa: E402

COLUMNS = ("plan", "one yaw, greedy", "all round", "bound")
EARLY_S = 6.0
#: The buckets [s] of the second table, and its columns.
BUCKETS = ((0.0, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, 10.0), (10.0, np.inf))
BUCKET_COLUMNS = ("plan", "all round", "bound", "assignment bound")
#: The third table's columns: lost pairs of the first 6 s by who could have filmed them.
WHO = ("idle", "idle, its own drone", "busy")


def greedy_one_yaw(scene: Scene, can: np.ndarray, bearing: np.ndarray) -> np.ndarray:
    """``(n, T)``: the pairs filmed with one greedily chosen yaw per drone and sample.

    ``can`` ``(m, n, T)``: the drone could film the actor with some yaw (range, sight
    line); ``bearing`` ``(m, n, T)`` [rad] from the drone to the actor."""
    m, n, T = can.shape
    half = scene.camera.half_fov
    out = np.zeros((n, T), dtype=bool)
    for k in range(T):
        frames = []
        for d in range(m):
            idx = np.flatnonzero(can[d, :, k])
            b = bearing[d, idx, k]
            # A frame that films the most of a set has an edge on, or a centre at, one
            # of its actors.
            centres = np.concatenate([b + half - 1e-9, b])
            inside = np.abs(wrap_angle(b[None, :] - centres[:, None])) <= half
            frames.append([frozenset(idx[row].tolist()) for row in inside])
        filmed: set[int] = set()
        free = set(range(m))
        while free:
            gain, d_best, f_best = max(
                ((len(f - filmed), d, f) for d in sorted(free) for f in frames[d]),
                key=lambda g: g[0],
                default=(0, -1, frozenset()),
            )
            if gain == 0:
                break
            free.discard(d_best)
            filmed |= f_best
        out[sorted(filmed), k] = True
    return out


def headroom(config: tuple[int, int, float, int], seed: int, duration: float) -> dict:
    m, n, density, size = config
    scene = random_scene(m, n, density, size=size, seed=seed, time=TimeSettings(duration=duration))
    p = plan(scene)
    grid, cam = scene.grid, scene.camera
    xy, actors = p.drones[:, :, 1:3], p.actors[:, :, 1:3]
    can = np.stack([filmable(grid, cam, xy[d], actors) for d in range(len(xy))])  # (m, n, T)
    rel = actors[None] - xy[:, None]
    bearing = np.arctan2(rel[..., 1], rel[..., 0])
    masks = {
        "plan": coverage_mask(grid, cam, p.drones, p.actors),
        "one yaw, greedy": greedy_one_yaw(scene, can, bearing),
        "all round": np.asarray(can.any(axis=0)),
        "bound": coverage_bound(grid, cam, scene.drones, p.actors),
    }
    t = p.actors[0, :, 0]
    early = t < EARLY_S
    most = assignment_bound(grid, cam, scene.drones, p.actors, coverable=masks["bound"])
    buckets = [(lo <= t) & (t < hi) for lo, hi in BUCKETS]
    per_bucket = [
        {name: int(masks[name][:, b].sum()) for name in BUCKET_COLUMNS[:3]}
        | {"assignment bound": int(most[b].sum()), "pairs": int(b.sum()) * n}
        for b in buckets
    ]
    lost = masks["bound"] & ~masks["all round"] & early[None]
    able = coverable_by(grid, cam, scene.drones, p.actors, pairs=lost)  # (m, n, T)
    films_none = ~can.any(axis=1)  # (m, T)
    step = np.minimum(np.rint(t / scene.time.dt).astype(int), p.execution.targets.shape[1] - 1)
    own = p.execution.targets[:, step][:, None, :] == np.arange(n)[None, :, None]  # (m, n, T)
    idle = able & films_none[:, None, :]
    who = {
        "lost": int(lost.sum()),
        "idle": int(idle.any(axis=0).sum()),
        "idle, its own drone": int((idle & own).any(axis=0).sum()),
        "busy": int((lost & able.any(axis=0) & ~idle.any(axis=0)).sum()),
    }
    return {
        name: (int(mask[:, early].sum()), int(mask[:, ~early].sum()))
        for name, mask in masks.items()
    } | {
        "pairs": (int(early.sum()) * n, int((~early).sum()) * n),
        "buckets": per_bucket,
        "who": who,
    }


def main() -> None:
    args = arguments(__doc__).parse_args()
    jobs = [(c, s) for c in CONFIGS for s in range(args.seeds)]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        results = list(
            pool.map(
                headroom,
                [c for c, _ in jobs],
                [s for _, s in jobs],
                [args.duration] * len(jobs),
            )
        )

    def table(second: str, columns: tuple[str, ...], cells) -> list[str]:
        """A table a row per configuration and ``cells(rows)`` entry: its second column
        and its values."""
        out = [
            f"| drones / actors / density | {second} | " + " | ".join(columns) + " |",
            "|---|---|" + "---|" * len(columns),
        ]
        for config in CONFIGS:
            rows = [r for (c, _), r in zip(jobs, results, strict=True) if c == config]
            m, n, density, _ = config
            for key, values in cells(rows):
                out.append(
                    f"| {m} / {n} / {round(100 * density)} % | {key} | "
                    + " | ".join(f"{v:.3f}" for v in values)
                    + " |"
                )
        return out

    def parts(rows):
        for part, label in ((0, f"first {EARLY_S:g} s"), (1, "after")):
            pairs = sum(r["pairs"][part] for r in rows)
            yield label, [sum(r[name][part] for r in rows) / pairs for name in COLUMNS]

    def buckets(rows):
        for i, (lo, hi) in enumerate(BUCKETS):
            pairs = sum(r["buckets"][i]["pairs"] for r in rows)
            span = f"{lo:g}-{hi:g}" if np.isfinite(hi) else f"{lo:g}-"
            yield (
                span,
                [sum(r["buckets"][i][name] for r in rows) / pairs for name in BUCKET_COLUMNS],
            )

    def who(rows):
        lost = sum(r["who"]["lost"] for r in rows)
        yield str(lost), [sum(r["who"][w] for r in rows) / max(lost, 1) for w in WHO]

    lines = [
        "# Coverage headroom: the cameras' yaws against the drones' positions",
        "",
        f"Made by `python benchmarks/coverage_headroom.py --seeds {args.seeds}"
        + (f" --out {args.out}`" if args.out else "`")
        + f". {args.seeds} seeds a row, {args.duration:g} s shots, the defaults of the day;"
        " coverage at the positions the plan flew, pointed three ways (the module's notes),"
        f" in the shot's first {EARLY_S:g} s and after.",
        "",
        *table("part", COLUMNS, parts),
        "",
        "The first seconds, bucket by bucket (the assignment bound: each drone at one point"
        " with one yaw):",
        "",
        *table("seconds", BUCKET_COLUMNS, buckets),
        "",
        f"Pairs of the first {EARLY_S:g} s that are coverable but that no drone films even"
        " all round, by the drones that could have filmed them (each alone, "
        "`bound.coverable_by`): *idle*, one of them films no actor then (*its own drone*:"
        " that one is the drone assigned to the actor); *busy*, every one of them films"
        " another actor then. Shares of those pairs:",
        "",
        *table("pairs", WHO, who),
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
