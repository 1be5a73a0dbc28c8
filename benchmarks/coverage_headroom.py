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

Usage::

    python benchmarks/coverage_headroom.py --seeds 10 --out results/quality/coverage_headroom.md
"""

from __future__ import annotations

import concurrent.futures as cf
import sys
from pathlib import Path

import numpy as np

from filmplan import plan, random_scene
from filmplan.bound import coverage_bound
from filmplan.grid import wrap_angle
from filmplan.metrics import coverage_mask
from filmplan.scene import Scene, TimeSettings
from filmplan.smooth.aim import filmable

sys.path.insert(0, str(Path(__file__).parent))
from coverage_losses import CONFIGS, arguments  # noqa: E402

COLUMNS = ("plan", "one yaw, greedy", "all round", "bound")
EARLY_S = 6.0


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
    early = p.actors[0, :, 0] < EARLY_S
    return {
        name: (int(mask[:, early].sum()), int(mask[:, ~early].sum()))
        for name, mask in masks.items()
    } | {"pairs": (int(early.sum()) * n, int((~early).sum()) * n)}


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
    lines = [
        "# Coverage headroom: the cameras' yaws against the drones' positions",
        "",
        f"Made by `python benchmarks/coverage_headroom.py --seeds {args.seeds}"
        + (f" --out {args.out}`" if args.out else "`")
        + f". {args.seeds} seeds a row, {args.duration:g} s shots, the defaults of the day;"
        " coverage at the positions the plan flew, pointed three ways (the module's notes),"
        f" in the shot's first {EARLY_S:g} s and after.",
        "",
        "| drones / actors / density | part | " + " | ".join(COLUMNS) + " |",
        "|---|---|" + "---|" * len(COLUMNS),
    ]
    for config in CONFIGS:
        rows = [r for (c, _), r in zip(jobs, results, strict=True) if c == config]
        for part, label in ((0, f"first {EARLY_S:g} s"), (1, "after")):
            pairs = sum(r["pairs"][part] for r in rows)
            shares = [sum(r[name][part] for r in rows) / pairs for name in COLUMNS]
            m, n, density, _ = config
            lines.append(
                f"| {m} / {n} / {round(100 * density)} % | {label} | "
                + " | ".join(f"{v:.3f}" for v in shares)
                + " |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
