"""How many cameras the re-aim pass (``planner.reaim: flown``) skips: those that could
film no (actor, sample) pair nobody films before the next re-plan, whatever their yaw
(:func:`filmplan.smooth.stage.could_film_more`), on the scenes of ``coverage_losses.py``.

Usage::

    python benchmarks/reaim_skips.py --seeds 20
"""

from __future__ import annotations

import concurrent.futures as cf
import sys
from pathlib import Path

import filmplan.smooth.stage as stage
from filmplan import plan, random_scene
from filmplan.scene import TimeSettings

sys.path.insert(0, str(Path(__file__).parent))
from coverage_losses import CONFIGS, arguments  # noqa: E402


def count(config: tuple[int, int, float, int], seed: int, duration: float) -> tuple[int, int]:
    """(cameras aimed again, cameras asked about) over one shot's re-plans."""
    m, n, density, size = config
    real, asked = stage.could_film_more, []

    def spy(*args):
        asked.append(real(*args))
        return asked[-1]

    stage.could_film_more = spy
    try:
        plan(
            random_scene(m, n, density, size=size, seed=seed, time=TimeSettings(duration=duration))
        )
    finally:
        stage.could_film_more = real
    return sum(asked), len(asked)


def main() -> None:
    args = arguments(__doc__).parse_args()
    lines = [
        "| drones / actors / density | cameras asked (drone re-plans) | aimed again | skipped |",
        "|---|---|---|---|",
    ]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        for c in CONFIGS:
            runs = list(
                pool.map(count, [c] * args.seeds, range(args.seeds), [args.duration] * args.seeds)
            )
            aimed, asked = sum(a for a, _ in runs), sum(b for _, b in runs)
            lines.append(
                f"| {c[0]} / {c[1]} / {c[2]:.0%} | {asked} | {aimed} "
                f"| {1 - aimed / max(asked, 1):.2f} |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(
            f"# Cameras the re-aim skips\n\nMade by `python benchmarks/reaim_skips.py --seeds "
            f"{args.seeds} --duration {args.duration:g} --out {args.out}`.\n\n"
            + (__doc__ or "").split("\n\n")[0].replace("\n", " ")
            + "\n\n"
            + text
        )


if __name__ == "__main__":
    main()
