"""Smoothed flights against the paper's straight-line flight, on the same scenes.

For every configuration and seed, plans the scene twice (``planner.trajectory: smooth``
and ``linear``) and prints a Markdown table of means: coverage, collisions, the FCL
certificate, speed and acceleration re-checked *independently from the samples by
finite differences* (as a reader of plan.json would), and per-drone stage times per
10 s horizon. Three more rows per configuration split the smoothed flights' gap to
straight-line flight into what the routes lose and what flying them loses:

- ``tracked linear`` bounds what any flyable flight along the straight-line model's
  routes can film: those routes' positions followed as closely as the drone's speed and
  acceleration bounds allow (least squares, OSQP), ignoring obstacles and the other
  drones, the camera exactly on the filmed actor (the nearest one for a drone without a
  task, as in straight-line flight);
- ``smooth routes``: the smoothed plan's own routes (the cells its re-plans chose, from
  where the drones flew) flown straight with that camera;
- ``tracked smooth routes``: those routes followed by the same bounded tracker.

Usage::

    python benchmarks/trajectory_compare.py --seeds 10 --out results/trajectories/compare.md
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import osqp
import scipy.sparse as sp

from filmplan.generate import random_scene
from filmplan.metrics import coverage_mask
from filmplan.pipeline import Plan, plan
from filmplan.simulate import sample
from filmplan.smooth.aim import camera_yaw

sys.path.insert(0, str(Path(__file__).resolve().parent))
#: The paper's Table 1 rows (drones, actors, density, our map size).
from table1_quick import CONFIGS  # noqa: E402

#: Rows per configuration: the two flights, and what their routes film (see above).
MODES = ("smooth", "smooth routes", "tracked smooth routes", "linear", "tracked linear")


def fd_dynamics(drones: np.ndarray) -> tuple[float, float]:
    """Max speed and acceleration of ``(m, T, 5)`` samples by finite differences."""
    t = drones[0, :, 0]
    h = np.diff(t)
    p = drones[:, :, 1:4]
    v = np.diff(p, axis=1) / h[None, :, None]
    a = np.diff(v, axis=1) / (0.5 * (h[1:] + h[:-1]))[None, :, None]
    return float(np.linalg.norm(v, axis=2).max()), float(np.linalg.norm(a, axis=2).max())


def bounded_track(ref: np.ndarray, h: float, speed: float, accel: float) -> np.ndarray:
    """The ``(T, 2)`` path from rest at ``ref[0]`` closest (least squares) to the ``(T, 2)``
    positions ``ref`` sampled ``h`` apart, with finite-difference speed and acceleration
    inside the octagon inscribed in the discs of radii ``speed`` and ``accel``.

    Not the loop's QP (:func:`filmplan.smooth.track.track_reference`) on purpose: this is
    an upper bound for any flyable flight, so it is a relaxation of it (pure least
    squares on the samples, no jerk cost, the full bounds, no obstacles) and the loop's
    QP, with its jerk term and its shares of the bounds, would understate it."""
    T = ref.shape[0]
    d1 = sp.diags([-np.ones(T - 1), np.ones(T - 1)], [0, 1], shape=(T - 1, T)) / h
    d2 = sp.diags([np.ones(T - 2), -2 * np.ones(T - 2), np.ones(T - 2)], [0, 1, 2], (T - 2, T))
    rows, bounds = [], []
    for D, bound in ((d1, speed), (d2 / h**2, accel)):
        for angle in (np.arange(4) + 0.5) * np.pi / 4:
            rows.append(sp.hstack([np.cos(angle) * D, np.sin(angle) * D]))
            bounds.append(np.full(D.shape[0], bound * np.cos(np.pi / 8)))
    # At rest at the start: the first two samples at ref[0].
    rows.append(sp.csr_matrix((np.ones(4), ([0, 1, 2, 3], [0, 1, T, T + 1])), shape=(4, 2 * T)))
    start = np.repeat(ref[0], 2)
    A = sp.vstack(rows).tocsc()
    hi = np.concatenate(bounds + [start])
    lo = np.concatenate([-b for b in bounds] + [start])
    solver = osqp.OSQP()
    solver.setup(
        sp.identity(2 * T, format="csc"), -ref.T.ravel(), A, lo, hi,
        verbose=False, eps_abs=1e-5, eps_rel=1e-5, max_iter=400000, polishing=True,
    )  # fmt: skip
    x = solver.solve(raise_error=True).x
    return np.stack([x[:T], x[T:]], axis=1)


def tracked_coverage(p: Plan, straight: np.ndarray) -> float:
    """Coverage of ``straight``, the ``(m, T, 5)`` straight-line samples of plan ``p``'s
    routes, followed by :func:`bounded_track` with the straight-line camera."""
    sc, ex = p.scene, p.execution
    drones = straight.copy()
    h = float(p.times[1] - p.times[0])
    step = np.minimum((p.times / sc.time.dt + 1e-9).astype(int), ex.targets.shape[1] - 1)
    for d in range(drones.shape[0]):
        drones[d, :, 1:3] = bounded_track(
            straight[d, :, 1:3], h, sc.drones.max_speed, sc.drones.max_accel
        )
        drones[d, :, 4] = camera_yaw(drones[d, :, 1:3], ex.targets[d, step], p.actors[:, :, 1:3])
    return float(coverage_mask(sc.grid, sc.camera, drones, p.actors).mean())


def run(seeds: int, duration: float, configs: list) -> list[dict]:
    rows = []
    for drones, actors, density, size in configs:
        for seed in range(seeds):
            base = random_scene(drones, actors, density, size=size, seed=seed)
            base = replace(base, time=replace(base.time, duration=duration))
            for mode in ("smooth", "linear"):
                sc = replace(base, planner=replace(base.planner, trajectory=mode))
                t = time.perf_counter()
                p = plan(sc)
                wall = time.perf_counter() - t
                m = p.metrics
                vmax, amax = fd_dynamics(p.drones)
                per = {}
                for stage in ("qp", "fcl", "trajectory"):
                    if stage in m["timing"]:
                        per[stage] = m["timing"][stage]["median"] / drones
                rows.append(
                    {
                        "config": (drones, actors, density, size),
                        "seed": seed,
                        "mode": mode,
                        "coverage": m["coverage"],
                        "collisions": m["collisions"],
                        "certified": m["certificate"]["ok"],
                        "speed_over": vmax > sc.drones.max_speed + 1e-6,
                        "accel_over": amax > sc.drones.max_accel + 1e-6,
                        "vmax": vmax,
                        "amax": amax,
                        "sources": m.get("trajectory_sources", {}),
                        "wall": wall,
                        **{f"t_{k}": v for k, v in per.items()},
                    }
                )
                # What the routes film flown straight (for linear flight: its own
                # samples) and followed by the best bounded tracker.
                straight = (
                    p.drones
                    if mode == "linear"
                    else sample(sc, replace(p.execution, flights=None))[1]
                )
                tracked = tracked_coverage(p, straight)
                if mode == "smooth":
                    own = coverage_mask(sc.grid, sc.camera, straight, p.actors).mean()
                    derived = {"smooth routes": own, "tracked smooth routes": tracked}
                else:
                    derived = {"tracked linear": tracked}
                for name, cov in derived.items():
                    rows.append(
                        {
                            "config": (drones, actors, density, size),
                            "seed": seed,
                            "mode": name,
                            "coverage": float(cov),
                        }
                    )
                print(
                    f"  {drones}/{actors}/{density:.0%} seed {seed} {mode}: coverage "
                    f"{m['coverage']:.3f} collisions {m['collisions']} a_max {amax:.2f}",
                    file=sys.stderr,
                )
    return rows


def table(rows: list[dict]) -> str:
    lines = [
        "| drones/actors/density | mode | coverage | − linear, per seed [points] "
        "| collisions | certified | speed viol. | accel viol. | max a (FD) [m/s²] "
        "| held flights | QP / drone [ms] | FCL / drone [ms] | stage / drone [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    configs = sorted({r["config"] for r in rows}, key=lambda c: (c[0] * c[1], c))
    for c in configs:
        linear = {
            r["seed"]: r["coverage"] for r in rows if r["config"] == c and r["mode"] == "linear"
        }
        for mode in MODES:
            rs = [r for r in rows if r["config"] == c and r["mode"] == mode]
            if not rs:
                continue

            def ms(key: str, rs: list = rs) -> str:
                vals = [r[key] for r in rs if key in r]
                return f"{1e3 * np.median(vals):.1f}" if vals else "-"

            gap = [100 * (r["coverage"] - linear[r["seed"]]) for r in rs if r["seed"] in linear]
            cells = [
                f"{c[0]}/{c[1]}/{c[2]:.0%}",
                mode,
                f"{np.mean([r['coverage'] for r in rs]):.3f}",
                f"{np.mean(gap):+.1f} ± {np.std(gap):.1f}" if mode != "linear" and gap else "-",
            ]
            if mode not in ("smooth", "linear"):
                cells += ["-"] * 9
            else:
                held = sum(r["sources"].get("held", 0) for r in rs)
                flights = sum(
                    sum(v for k, v in r["sources"].items() if k != "uncertified") for r in rs
                )
                cells += [
                    f"{sum(r['collisions'] for r in rs)}",
                    f"{sum(r['certified'] for r in rs)}/{len(rs)}",
                    f"{sum(r['speed_over'] for r in rs)}",
                    f"{sum(r['accel_over'] for r in rs)}",
                    f"{max(r['amax'] for r in rs):.2f}",
                    f"{held}/{flights}" if mode == "smooth" else "-",
                    ms("t_qp"),
                    ms("t_fcl"),
                    ms("t_trajectory"),
                ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--configs", type=str, default="all", help="comma list of row numbers")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    configs = (
        CONFIGS if args.configs == "all" else [CONFIGS[int(i)] for i in args.configs.split(",")]
    )
    rows = run(args.seeds, args.duration, configs)
    text = table(rows)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        cmd = "python benchmarks/trajectory_compare.py " + " ".join(argv or sys.argv[1:])
        args.out.write_text(f"<!-- {cmd} -->\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
