"""Whether a drone run over in a stress scene had a way out, the obstacles in place.

plancheck's rule (``tests/plancheck.py``, ``actor_contacts``) ignores the obstacles: it
calls a contact a planner failure when some flight within the bounds from the drone's
start stays out of the actor's disc, walls or not. For each drone-actor contact of the
given draws of ``benchmarks/stress_trajectories.py`` this re-plans the scene and flies,
from the drone's start at rest and at its full bounds (not the planner's shares of
them), with the map's obstacles in place:

* straight moves from rest to rest (:func:`filmplan.generate.rest_to_rest`) in 64
  directions, 0.5-4 m long, the square around the drone's disc on free cells only;
* the shortest 4-connected routes to every cell at most 8 moves away (the start test's
  grid escapes), each flown time-optimally along its cell centres without stopping at
  the turns (:func:`filmplan.smooth.retime.retime` at the full bounds: staircases
  pulled straight through free boxes, turns at the speed of an arc 0.25 m inside the
  corner), then held at rest;

each leaving at once or later, up to the contact's start in steps of 0.1 s. It prints
the best clearance [mm] to every actor's disc (grown by the drone's radius) of each
kind, until the contact's actor is out of reach of where the escape ends (as in
the start test; at most 2 s after the contact). Negative: no escape of that kind.
Usage::

    python benchmarks/contact_escapes.py --family fast-actors 103 153 169 206 249 283
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import plancheck  # noqa: E402
import stress_trajectories as stress  # noqa: E402

from filmplan import plan  # noqa: E402
from filmplan.generate import _clear_run, _grid_escapes, rest_to_rest  # noqa: E402
from filmplan.planfile import plan_to_dict  # noqa: E402
from filmplan.scene import Scene  # noqa: E402
from filmplan.smooth.retime import retime  # noqa: E402

DIRECTIONS = 64
LENGTHS = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0)
CORNER_DEVIATION = 0.25


def best_escapes(scene: Scene, drone: int, actor: int, t_start: float, t_contact: float) -> dict:
    """The best straight and grid escape of ``drone`` from its start: clearance [m] and
    what it is (direction in degrees and length; the grid route's corners)."""
    dr, grid = scene.drones, scene.grid
    xy = np.asarray(dr.starts[drone], dtype=float)
    times = np.arange(0.0, min(scene.time.duration, t_contact + 2.0) + 1e-9, 0.01)
    actor_xy = np.stack([a.positions(times) for a in scene.actors])
    need = np.array([a.radius for a in scene.actors])[:, None] + dr.radius
    to_start = np.linalg.norm(actor_xy[actor] - xy, axis=-1)

    gone_by = {}
    delays = [round(d / 0.01) for d in np.arange(0.0, t_start + 1e-9, 0.1)]

    def clearance(q: np.ndarray, reach: float) -> float:
        """The best clearance of ``q`` (at ``times``) flown at once or later."""
        if reach not in gone_by:
            gone = (to_start >= need[actor, 0] + reach) & (times > t_contact)
            gone_by[reach] = int(np.argmax(gone)) if gone.any() else len(times) - 1
        end = gone_by[reach]
        best = -math.inf
        for k in delays:
            late = np.concatenate([np.repeat(q[:1], k, axis=0), q[: len(q) - k]])
            gap = np.linalg.norm(actor_xy[:, : end + 1] - late[None, : end + 1], axis=-1)
            best = max(best, float((gap - need).min()))
        return best

    straight: tuple[float, object] = (-math.inf, None)
    for angle in 2.0 * math.pi * np.arange(DIRECTIONS) / DIRECTIONS:
        e = np.array([math.cos(angle), math.sin(angle)])
        room = _clear_run(grid, xy, e, dr.radius, max(LENGTHS))
        for length in LENGTHS:
            if room < length - 1e-9:
                continue
            q = xy + rest_to_rest(length, dr.max_speed, dr.max_accel, times)[:, None] * e
            c = clearance(q, length)
            if c > straight[0]:
                straight = (c, f"{math.degrees(angle):.1f} deg, {length} m")
    routed: tuple[float, object] = (-math.inf, None)
    for corners in _grid_escapes(grid, xy, dr.radius):
        pts = [corners[0]]
        for a, b in zip(corners[:-1], corners[1:], strict=True):
            n = max(1, round(float(np.abs(b - a).sum()) / grid.cell_size))
            pts += [a + (b - a) * k / n for k in range(1, n + 1)]
        path = np.array(pts)
        cells = [grid.cell_of(float(x), float(y)) for x, y in path]

        def free(i: int, j: int, cells: list = cells) -> bool:
            (i0, j0), (i1, j1) = cells[i], cells[j]
            rows = slice(min(j0, j1), max(j0, j1) + 1)
            return not grid.blocked[rows, min(i0, i1) : max(i0, i1) + 1].any()

        # Steps far shorter than any move: the route's schedule never holds it back.
        q, _ = retime(
            path,
            1e-4 * np.arange(len(path)),
            times,
            speed=dr.max_speed,
            accel=dr.max_accel,
            corner_deviation=CORNER_DEVIATION,
            shortcut=free,
        )
        c = clearance(q, float(np.linalg.norm(path[-1] - xy)))
        if c > routed[0]:
            routed = (c, " -> ".join(f"({x:g}, {y:g})" for x, y in corners))
    return {"straight": straight, "grid": routed}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("indices", type=int, nargs="+", help="draw indices")
    ap.add_argument("--family", choices=stress.FAMILIES, default="fast-actors")
    ap.add_argument("--starts", choices=("safe", "any"), default=None)
    ap.add_argument("--seed", type=int, default=0, help="master seed of the draws")
    args = ap.parse_args()
    starts = args.starts or ("any" if args.family == "fast-actors" else "safe")
    for index in args.indices:
        scene = stress.build(stress.draw(args.seed, index, args.family, starts))
        doc = plan_to_dict(plan(scene))
        drones, actors = list(scene.drones.ids), [a.id for a in scene.actors]
        for k in plancheck.actor_contacts(doc):
            best = best_escapes(
                scene,
                drones.index(k["drone"]),
                actors.index(k["actor"]),
                k["t_start"],
                k["t_end"],
            )
            kind = "unavoidable" if k["unavoidable"] else "planner failure"
            (cs, ws), (cg, wg) = best["straight"], best["grid"]
            print(
                f"#{index} {k['drone']}-{k['actor']} {k['t_start']:.1f}-{k['t_end']:.1f} s, "
                f"{1000 * k['depth']:.0f} mm deep, {kind}: best straight escape "
                f"{1000 * cs:+.0f} mm ({ws}); best grid escape {1000 * cg:+.0f} mm ({wg})",
                flush=True,
            )


if __name__ == "__main__":
    main()
