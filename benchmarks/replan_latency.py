"""Per re-plan time of every stage at three sizes, this tree against another commit's.

Sizes: 10 drones x 10 actors on a 32 x 32 map, 20 x 20 on 48 x 48 and 50 x 50 on
64 x 64, all at 15 % obstacles (``filmplan.generate.random_scene``, seeds ``0..S-1``,
shots of ``--duration`` s). Every re-plan's ``Replan.timing`` is collected: the stages
viewpoints, assignment, obstacles (the actors' space-time blocks), routes and, with
smoothing, trajectory (the flight stage; its QP, refinement and certification parts
``qp``, ``refine``, ``fcl`` are inside it), and total; the actors' tracks come from
their waypoints, so observing and predicting take no time yet. Prints (and with
``--out`` writes, with the command) the median and 95th percentile per size and stage.

With ``--against REF`` the same shots are also planned by commit ``REF`` (checked out
with ``git worktree`` into a temporary folder), shot by shot in turn with this tree,
each shot in a subprocess with its tree first on the path (which first plans a short
2 x 2 shot, untimed, so that loading compiled code is not counted), and the table gives each
median's ratio this / REF: ratios from one run on one machine, not absolute times, are
what compare. A size the
reference cannot set up or plan is marked so. With ``--profile DIR`` one shot per size
is also profiled with pyinstrument (text call trees in ``DIR``).

Usage::

    python benchmarks/replan_latency.py --against HEAD~1 --seeds 3 \\
        --out results/speed/replan_latency.md --profile results/profiles/replan
    python benchmarks/replan_latency.py --horizon 6 --seeds 3  # another time.horizon
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: (drones, actors, map side [cells]) at 15 % obstacles.
SIZES = ((10, 10, 32), (20, 20, 48), (50, 50, 64))
DENSITY = 0.15
STAGES = ("viewpoints", "assignment", "obstacles", "routes", "trajectory", "qp", "fcl", "total")


def _scene(
    drones: int, actors: int, side: int, seed: int, duration: float, horizon: float | None = None
):
    """The scene of a size and seed; ``horizon`` None: the scene format's default."""
    from filmplan.generate import random_scene

    scene = random_scene(drones, actors, DENSITY, size=side, seed=seed)
    time = replace(scene.time, duration=duration)
    return replace(scene, time=time if horizon is None else replace(time, horizon=horizon))


def _key(drones: int, actors: int, side: int) -> str:
    return f"{drones} x {actors} on {side} x {side}"


def measure_one(
    size: tuple[int, int, int], seed: int, duration: float, horizon: float | None = None
) -> dict:
    """``{stage: [seconds per re-plan]}`` of one shot, or ``{"error": why}``."""
    from filmplan.pipeline import plan

    times: dict[str, list[float]] = {}
    try:
        # A short shot first, untimed: a process's first plan loads (or, once per
        # machine, compiles) the compiled route search; that is not a re-plan's latency.
        plan(_scene(2, 2, 16, 0, 1.0))
        for rp in plan(_scene(*size, seed, duration, horizon)).execution.replans:
            for stage, seconds in rp.timing.items():
                times.setdefault(stage, []).append(float(seconds))
    except Exception as exc:  # the reference may not set up or plan a size
        return {"error": f"{type(exc).__name__}: {exc}"[:120]}
    return times


def _run(
    tree: Path, size: tuple[int, int, int], seed: int, args: argparse.Namespace, tmp: Path
) -> dict:
    """:func:`measure_one` in a subprocess with ``tree`` first on the path."""
    out = tmp / "shot.json"
    cmd = [sys.executable, __file__, "--json-out", str(out), "--duration", str(args.duration)]
    if args.horizon is not None:
        cmd += ["--horizon", str(args.horizon)]
    cmd += ["--sizes", "x".join(map(str, size)), "--seed", str(seed)]
    subprocess.run(cmd, check=True, env=dict(os.environ, PYTHONPATH=str(tree)), cwd=tree)
    return json.loads(out.read_text())


def measure(args: argparse.Namespace, sizes: list) -> tuple[dict, dict | None]:
    """Every shot of this tree (and of ``args.against``'s, shot by shot in turn, so a
    change of the machine's load hits both alike): ``{size: {stage: [seconds]}}``."""
    with tempfile.TemporaryDirectory() as tmp:
        ref_tree = Path(tmp) / "ref"
        if args.against:
            subprocess.run(
                [
                    "git",
                    "-C",
                    str(ROOT),
                    "worktree",
                    "add",
                    "--detach",
                    "-q",
                    str(ref_tree),
                    args.against,
                ],
                check=True,
            )
        try:
            this: dict = {}
            ref: dict | None = {} if args.against else None
            for size in sizes:
                for seed in range(args.seeds):
                    pairs = [(this, ROOT)] + ([(ref, ref_tree)] if ref is not None else [])
                    for into, tree in pairs:
                        shot = _run(tree, size, seed, args, Path(tmp))
                        have = into.setdefault(_key(*size), {})
                        if "error" in shot or "error" in have:
                            into[_key(*size)] = shot if "error" in shot else have
                            continue
                        for stage, v in shot.items():
                            have.setdefault(stage, []).extend(v)
            return this, ref
        finally:
            if args.against:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(ref_tree)],
                    check=True,
                )


def profile(directory: Path, duration: float, sizes=SIZES) -> None:
    """One pyinstrument call tree per size (seed 0) into ``directory``."""
    from pyinstrument import Profiler

    from filmplan.pipeline import plan

    directory.mkdir(parents=True, exist_ok=True)
    plan(_scene(2, 2, 16, 0, 1.0))  # untimed, as in measure_one: compiled code loaded
    for drones, actors, side in sizes:
        scene = _scene(drones, actors, side, 0, duration)
        profiler = Profiler(interval=0.001)
        profiler.start()
        plan(scene)
        profiler.stop()
        # Paths relative to the repository: the call tree names no folder of this machine.
        text = profiler.output_text(unicode=False, color=False).replace(f"{ROOT}/", "")
        name = directory / f"replan_{drones}x{actors}_{side}.txt"
        name.write_text(
            f"python benchmarks/replan_latency.py --profile {directory} "
            f"(one {duration:g} s shot, seed 0)\n\n{text}"
        )


def table(this: dict, ref: dict | None, ref_name: str | None) -> str:
    head = "| size | stage | re-plans | median [ms] | p95 [ms] |"
    rule = "|---|---|---|---|---|"
    if ref is not None:
        head += f" {ref_name} median [ms] | ratio this / {ref_name} |"
        rule += "---|---|"
    lines = [head, rule]
    for size, stages in this.items():
        if "error" in stages:
            lines.append(f"| {size} | not planned: {stages['error']} |")
            continue
        other = (ref or {}).get(size, {})
        for stage in STAGES:
            if stage not in stages:
                continue
            v = 1e3 * np.array(stages[stage])
            row = (
                f"| {size} | {stage} | {v.size} | {np.median(v):.1f} | {np.percentile(v, 95):.1f} |"
            )
            if ref is not None:
                if "error" in other:
                    row += f" not planned ({other['error']}) | - |"
                elif stage in other:
                    w = 1e3 * np.median(other[stage])
                    row += f" {w:.1f} | {np.median(v) / w:.2f} |" if w > 0 else f" {w:.1f} | - |"
                else:
                    row += " - | - |"
            lines.append(row)
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="scenes per size")
    ap.add_argument("--duration", type=float, default=20.0, help="shot length [s]")
    ap.add_argument("--horizon", type=float, help="time.horizon [s] (default: the format's)")
    ap.add_argument("--against", metavar="REF", help="also measure this commit; give ratios")
    ap.add_argument("--out", help="write the table here (Markdown)")
    ap.add_argument("--profile", metavar="DIR", help="pyinstrument call trees per size here")
    ap.add_argument(
        "--sizes",
        nargs="+",
        default=[f"{d}x{a}x{s}" for d, a, s in SIZES],
        help="DRONESxACTORSxSIDE each (default: %(default)s)",
    )
    ap.add_argument("--json-out", help=argparse.SUPPRESS)  # one shot, in a subprocess
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    try:
        sizes = [tuple(int(x) for x in s.split("x")) for s in args.sizes]
        assert all(len(s) == 3 for s in sizes)
    except (ValueError, AssertionError):
        ap.error(f"--sizes takes DRONESxACTORSxSIDE, got {args.sizes}")
    if args.json_out:
        shot = measure_one(sizes[0], args.seed, args.duration, args.horizon)
        Path(args.json_out).write_text(json.dumps(shot))
        return
    this, ref = measure(args, sizes)
    text = table(this, ref, args.against)
    print(text)
    if args.out:
        command = shlex.join(["python", "benchmarks/replan_latency.py", *sys.argv[1:]])
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(
            f"# Re-plan latency per stage\n\nMade by `{command}` ({DENSITY:.0%} obstacles, "
            f"{args.seeds} scenes per size, {args.duration:g} s shots"
            + ("" if args.horizon is None else f", {args.horizon:g} s horizon")
            + f").\n\n{text}\n"
        )
    if args.profile:
        profile(Path(args.profile), args.duration, sizes)


if __name__ == "__main__":
    main()
