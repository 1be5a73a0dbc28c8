"""Every tracking-QP call of the trajectory stage, timed one by one.

``benchmarks/trajectory_timing.py`` reports the stage per drone and re-plan (every attempt
and repair included); this script times each OSQP call (setup/update + solve) on the same
10-, 20- and 50-drone scenes and prints the distribution, split into the first call of a
drone (cold: factorisation) and the warm-started ones. Usage::

    python benchmarks/qp_calls.py --seeds 3 --duration 8
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import filmplan.smooth.stage as stage
from filmplan.generate import random_scene
from filmplan.pipeline import plan
from filmplan.scene import TimeSettings

sys.path.insert(0, str(Path(__file__).resolve().parent))
#: The scenes of trajectory_timing.py.
from trajectory_timing import CONFIGS  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seeds-50", type=int, default=1)
    ap.add_argument("--duration", type=float, default=8.0)
    args = ap.parse_args(argv)
    calls: list[tuple[bool, float, int, str]] = []
    original = stage.track_reference

    def timed(*a, **k):  # noqa: ANN002, ANN003
        cold = k["workspace"].solver is None
        res = original(*a, **k)
        calls.append((cold, res.setup_time_s + res.solve_time_s, res.iterations, res.status))
        return res

    stage.track_reference = timed
    print(
        "| drones | calls | cold median [ms] | warm median / p95 [ms] | iterations median "
        "| solved |"
    )
    print("|---|---|---|---|---|---|")
    for drones, actors, density, size in CONFIGS:
        calls.clear()
        for seed in range(args.seeds_50 if drones >= 50 else args.seeds):
            sc = random_scene(
                drones,
                actors,
                density,
                size=size,
                seed=seed,
                time=TimeSettings(duration=args.duration),
            )
            plan(sc)
        cold = [t for c, t, _, _ in calls if c]
        warm = [t for c, t, _, _ in calls if not c]
        print(
            f"| {drones} | {len(calls)} | {1e3 * np.median(cold):.1f} | "
            f"{1e3 * np.median(warm):.1f} / {1e3 * np.percentile(warm, 95):.1f} | "
            f"{np.median([i for _, _, i, _ in calls]):.0f} | "
            f"{sum(s == 'solved' for *_, s in calls)}/{len(calls)} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
