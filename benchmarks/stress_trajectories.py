"""Stress test of the smooth trajectories on many small random scenes.

Draws ``--n`` scene parameter sets deterministically from ``--seed`` (drones 1-6, actors
1-5, obstacle density 0-0.25, map side 10-20 cells, actor speed 0.3-2.5 m/s, drone
``max_speed`` 2-3 m/s, ``max_accel`` 2-6 m/s², shot 6-10 s), plans each with the
default smooth trajectory and re-checks the 10 Hz samples *independently* of filmplan's
own metrics:

* collisions in the plane at every sample: drone discs against blocked cells (and the
  outside of the map), against each other and against the actor discs (actors taken
  from the scene's waypoints, not from the plan's samples);
* dynamics by finite differences of the samples (3D speed and acceleration norms; a
  second divided difference is a weighted mean of the true acceleration, so it never
  over-states it): a violation is ``> bound * (1 + 1e-6)``;
* altitude band, finite values, and the first sample at the drone's start.

Every drone-actor contact is classified by ``tests/plancheck.py``'s independent rule
(:func:`plancheck.actor_contacts`): *unavoidable* when at some time of the contact the
disc of every position the drone could have reached from rest at its start lies inside
the actor's disc grown by the drone's radius, else a *planner failure*. The rule ignores
the obstacles; for each planner failure the generator's start test
(:func:`filmplan.generate.start_can_escape`, without its margin) also says whether the
drone had an explicit way out of its first encounter with the obstacles in place.

Scene families (``--family``): ``default`` as above; ``fast-actors`` the same draws with
the actors faster than the drones, ``actor_speed`` = 1.0-1.5 x ``max_speed`` (one more
draw per set, so every other parameter is the default family's). ``--starts`` picks the
generator's start rule: ``safe`` (``random_scene``'s default: drones start where they
can get out of the actors' way) or ``any`` (by distance alone); the default is ``safe``
for ``default`` and ``any`` for ``fast-actors``.

Also records filmplan's certificate, trajectory sources (held, uncertified) and the wall
time of ``plan()``. Prints a summary table and one reproduction line per faulty scene.
Usage::

    python benchmarks/stress_trajectories.py --n 1000 --workers 2 --out results/stress/stress.md
    python benchmarks/stress_trajectories.py --family fast-actors --n 300 --workers 2 \
        --out results/stress/fast_actors.md
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from filmplan.errors import FilmplanError
from filmplan.generate import random_scene, start_can_escape
from filmplan.pipeline import DIGITS, plan
from filmplan.planfile import plan_to_dict
from filmplan.scene import Scene, TimeSettings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import plancheck  # noqa: E402  (the independent plan checker of the test suite)

#: Relative tolerance of the dynamics checks (the brief's).
REL_TOL = 1e-6
#: Samples are rounded to 10^-DIGITS m; the worst rounding error of a divided difference.
ROUND = 0.5 * 10.0**-DIGITS
#: How far the first sample may lie from the drone's start [m]: the QP meets its initial
#: state to OSQP's tolerance (a few um), far below anything that matters.
START_TOL = 1e-4


FAMILIES = ("default", "fast-actors")
#: Actor speed of the fast-actors family, as shares of the drones' max_speed.
FAST_ACTORS = (1.0, 1.5)


def draw(master: int, index: int, family: str = "default", starts: str = "safe") -> dict:
    """The ``index``-th parameter set of the run seeded ``master`` (independent of ``--n``)."""
    rng = np.random.default_rng([master, index])
    p = {
        "index": index,
        "drones": int(rng.integers(1, 7)),
        "actors": int(rng.integers(1, 6)),
        "density": round(float(rng.uniform(0.0, 0.25)), 3),
        "size": int(rng.integers(10, 21)),
        "seed": int(rng.integers(0, 2**31 - 1)),
        "actor_speed": round(float(rng.uniform(0.3, 2.5)), 2),
        "max_speed": round(float(rng.uniform(2.0, 3.0)), 2),
        "max_accel": round(float(rng.uniform(2.0, 6.0)), 2),
        "duration": round(float(rng.uniform(6.0, 10.0)), 1),
    }
    if family == "fast-actors":
        p["actor_speed"] = round(float(rng.uniform(*FAST_ACTORS)) * p["max_speed"], 2)
    p["safe_starts"] = starts == "safe"
    return p


def build(p: dict) -> Scene:
    """The scene of parameter set ``p`` (raises filmplan's errors when it cannot be built)."""
    return random_scene(
        p["drones"],
        p["actors"],
        p["density"],
        size=p["size"],
        seed=p["seed"],
        actor_speed=p["actor_speed"],
        max_speed=p["max_speed"],
        max_accel=p["max_accel"],
        time=TimeSettings(duration=p["duration"]),
        safe_starts=p["safe_starts"],
    )


def repro(p: dict) -> str:
    """A Python line that rebuilds and plans the scene of ``p``."""
    return (
        "from filmplan import plan; "
        "from filmplan.generate import random_scene; from filmplan.scene import TimeSettings; "
        f"s = random_scene({p['drones']}, {p['actors']}, {p['density']}, size={p['size']}, "
        f"seed={p['seed']}, actor_speed={p['actor_speed']}, max_speed={p['max_speed']}, "
        f"max_accel={p['max_accel']}, time=TimeSettings(duration={p['duration']}), "
        f"safe_starts={p['safe_starts']}); p = plan(s)"
    )


def obstacle_clearance(
    blocked: np.ndarray, cell: float, xy: np.ndarray, radius: float
) -> np.ndarray:
    """Per point ``(N, 2)``: distance from the disc's edge to the nearest blocked cell or
    the outside of the map [m] (negative: overlap)."""
    h, w = blocked.shape
    x, y = xy[:, 0], xy[:, 1]
    # Outside of the map: distance of the centre to the map's border.
    out = np.minimum.reduce([x, w * cell - x, y, h * cell - y])
    best = out - radius
    jj, ii = np.nonzero(blocked)
    if ii.size:
        x0, x1 = ii[None] * cell, (ii[None] + 1) * cell
        y0, y1 = jj[None] * cell, (jj[None] + 1) * cell
        px, py = x[:, None], y[:, None]
        dx = np.maximum(np.maximum(x0 - px, px - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - py, py - y1), 0.0)
        d = np.hypot(dx, dy)
        # Centre inside a blocked cell: as deep as the distance to the cell's border.
        depth = np.minimum(np.minimum(px - x0, x1 - px), np.minimum(py - y0, y1 - py))
        d = np.where((dx == 0) & (dy == 0), -depth, d)
        best = np.minimum(best, d.min(axis=1) - radius)
    return best


def check(scene: Scene, drones: np.ndarray) -> dict:
    """Independent checks of the ``(m, T, 5)`` samples ``[t, x, y, z, yaw]``."""
    g, dr = scene.grid, scene.drones
    m, T = drones.shape[:2]
    t = drones[0, :, 0]
    r = dr.radius
    out: dict = {"finite": bool(np.isfinite(drones).all())}
    xy = drones[:, :, 1:3]
    obs = obstacle_clearance(g.blocked, g.cell_size, xy.reshape(-1, 2), r).reshape(m, T)
    out["obstacle_hits"] = int((obs < 0).sum())
    out["min_obstacle_clearance"] = float(obs.min())
    dd = []
    for a in range(m):
        for b in range(a + 1, m):
            dd.append(np.hypot(*(xy[a] - xy[b]).T) - 2 * r)
    dd_arr = np.array(dd) if dd else np.full((1, T), np.inf)
    out["drone_hits"] = int((dd_arr < 0).sum())
    out["min_drone_clearance"] = float(dd_arr.min())
    da = []
    for actor in scene.actors:
        q = actor.positions(t)
        da.append(np.hypot(*(xy - q[None]).transpose(2, 0, 1)) - (r + actor.radius))
    da_arr = np.array(da)
    out["actor_hits"] = int((da_arr < 0).sum())
    out["min_actor_clearance"] = float(da_arr.min())
    out["collision"] = out["obstacle_hits"] + out["drone_hits"] + out["actor_hits"] > 0
    h = np.diff(t)
    p = drones[:, :, 1:4]
    v = np.diff(p, axis=1) / h[None, :, None]
    acc = np.diff(v, axis=1) / (0.5 * (h[1:] + h[:-1]))[None, :, None]
    speed, accel = np.linalg.norm(v, axis=2), np.linalg.norm(acc, axis=2)
    vmax, amax = float(speed.max(initial=0.0)), float(accel.max(initial=0.0))
    out["vmax"], out["amax"] = vmax, amax
    out["speed_over"] = vmax > dr.max_speed * (1 + REL_TOL)
    out["accel_over"] = amax > dr.max_accel * (1 + REL_TOL)
    # What rounding to DIGITS decimals alone can add (3 components): beyond it, a real one.
    hmin = float(h.min()) if h.size else 1.0
    v_noise = math.sqrt(3) * 2 * ROUND / hmin
    a_noise = math.sqrt(3) * 4 * ROUND / hmin**2
    out["speed_over_real"] = vmax > dr.max_speed * (1 + REL_TOL) + v_noise
    out["accel_over_real"] = amax > dr.max_accel * (1 + REL_TOL) + a_noise
    z = drones[:, :, 3]
    lo, hi = dr.altitude
    out["altitude_out"] = int(((z < lo - 1e-6) | (z > hi + 1e-6)).sum())
    start_err = np.hypot(*(drones[:, 0, 1:3] - dr.starts).T)
    out["start_off"] = float(start_err.max())
    times_ok = T >= 2 and abs(t[0]) < 1e-9 and abs(t[-1] - scene.time.duration) < 1e-6
    out["times_ok"] = bool(times_ok and np.all(h > 0))
    out["other"] = (
        not out["finite"]
        or out["altitude_out"] > 0
        or out["start_off"] > START_TOL
        or not out["times_ok"]
    )
    return out


def run_one(master: int, index: int, family: str = "default", starts: str = "safe") -> dict:
    """Build, plan and check one scene (in a worker process)."""
    p = draw(master, index, family, starts)
    rec: dict = {"params": p}
    try:
        scene = build(p)
    except FilmplanError as exc:
        rec["skipped"] = f"{type(exc).__name__}: {exc}"
        return rec
    t0 = time.perf_counter()
    try:
        pl = plan(scene)
    except Exception as exc:  # a crash of the planner is a finding, not a stop
        rec["error"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=-3)
        rec["wall"] = time.perf_counter() - t0
        return rec
    rec["wall"] = time.perf_counter() - t0
    rec["check"] = check(scene, pl.drones)
    rec["contacts"] = plancheck.actor_contacts(plan_to_dict(pl))
    if any(not k["unavoidable"] for k in rec["contacts"]):
        # Did the drone have a way out of its first encounter, obstacles included (the
        # generator's start test without its margin)?
        times = np.linspace(0.0, scene.time.duration, math.ceil(scene.time.duration / 0.01) + 1)
        actor_xy = np.stack([a.positions(times) for a in scene.actors])
        radii = np.array([a.radius for a in scene.actors])
        dr = scene.drones
        for k in rec["contacts"]:
            if not k["unavoidable"]:
                start = dr.starts[list(dr.ids).index(k["drone"])]
                k["start_escape"] = start_can_escape(
                    scene.grid, start, times, actor_xy, radii, dr.radius, dr.max_speed,
                    dr.max_accel, margin=0.0,
                )  # fmt: skip
    m = pl.metrics
    src = m.get("trajectory_sources", {})
    rec["filmplan"] = {
        "certificate_ok": bool(m["certificate"]["ok"]),
        "collisions": int(m["collisions"]),
        "speed_violations": int(m["dynamics"]["speed_violations"]),
        "accel_violations": int(m["dynamics"]["accel_violations"]),
        "held": int(src.get("held", 0)),
        "escape": int(src.get("escape", 0)),
        "dash": int(src.get("dash", 0)),
        "uncertified": int(src.get("uncertified", 0)),
        "flights": int(sum(v for k, v in src.items() if k != "uncertified")),
        "sources": src,
        "route_status": m.get("route_status", {}),
    }
    return rec


def faults(rec: dict) -> list[str]:
    """What is wrong with one planned scene (empty: nothing)."""
    if "error" in rec:
        return [f"plan() raised {rec['error']}"]
    c, f = rec["check"], rec["filmplan"]
    out = []
    if c["collision"]:
        out.append(
            f"collision (obstacle {c['obstacle_hits']}, drone {c['drone_hits']}, actor "
            f"{c['actor_hits']} disc-samples; min clearance obstacle "
            f"{c['min_obstacle_clearance']:.4f} drone {c['min_drone_clearance']:.4f} actor "
            f"{c['min_actor_clearance']:.4f} m)"
        )
    p = rec["params"]
    if c["speed_over"]:
        tag = "" if c["speed_over_real"] else " (within sample rounding)"
        out.append(f"speed {c['vmax']:.6f} > {p['max_speed']} m/s{tag}")
    if c["accel_over"]:
        tag = "" if c["accel_over_real"] else " (within sample rounding)"
        out.append(f"accel {c['amax']:.6f} > {p['max_accel']} m/s²{tag}")
    if c["other"]:
        out.append(
            f"other: finite {c['finite']}, altitude out {c['altitude_out']}, start off "
            f"{c['start_off']:.2e} m, times ok {c['times_ok']}"
        )
    if f["uncertified"]:
        out.append(f"{f['uncertified']} uncertified flights")
    if not f["certificate_ok"]:
        out.append("filmplan certificate not ok")
    if f["collisions"] and not c["collision"]:
        out.append(f"filmplan counts {f['collisions']} collision samples, the re-check none")
    if c["collision"] and not f["collisions"]:
        out.append("filmplan's metrics count no collision")
    for k in rec["contacts"]:
        if k["unavoidable"]:
            kind = f"unavoidable (doomed at {k['doomed_at']:g} s)"
        else:
            found = "an" if k["start_escape"] else "no"
            kind = f"PLANNER FAILURE ({found} escape from the start by the start test)"
        out.append(
            f"{k['drone']}-{k['actor']} contact {k['t_start']:g}-{k['t_end']:g} s, "
            f"{k['depth']:.3f} m deep: {kind}"
        )
    return out


def summary(recs: list[dict]) -> str:
    planned = [r for r in recs if "check" in r]
    skipped = [r for r in recs if "skipped" in r]
    errors = [r for r in recs if "error" in r]
    walls = np.array([r["wall"] for r in planned]) if planned else np.zeros(1)

    def count(pred) -> int:
        return sum(1 for r in planned if pred(r))

    held = sum(r["filmplan"]["held"] for r in planned)
    flights = sum(r["filmplan"]["flights"] for r in planned)
    rows = [
        ("parameter sets drawn", f"{len(recs)}"),
        ("scenes planned", f"{len(planned)}"),
        ("skipped (random_scene cannot build)", f"{len(skipped)}"),
        ("plan() raised", f"{len(errors)}"),
        ("with any collision (re-check)", f"{count(lambda r: r['check']['collision'])}"),
        (
            "  obstacle / drone-drone / drone-actor",
            "{} / {} / {}".format(
                count(lambda r: r["check"]["obstacle_hits"] > 0),
                count(lambda r: r["check"]["drone_hits"] > 0),
                count(lambda r: r["check"]["actor_hits"] > 0),
            ),
        ),
        ("with any speed violation (FD)", f"{count(lambda r: r['check']['speed_over'])}"),
        ("  beyond sample rounding", f"{count(lambda r: r['check']['speed_over_real'])}"),
        ("with any accel violation (FD)", f"{count(lambda r: r['check']['accel_over'])}"),
        ("  beyond sample rounding", f"{count(lambda r: r['check']['accel_over_real'])}"),
        (
            "other sample faults (altitude, NaN, start, times)",
            f"{count(lambda r: r['check']['other'])}",
        ),
        (
            "drone-actor contacts: unavoidable / planner failure (plancheck)",
            "{} / {}".format(
                sum(k["unavoidable"] for r in planned for k in r["contacts"]),
                sum(not k["unavoidable"] for r in planned for k in r["contacts"]),
            ),
        ),
        (
            "  planner failures whose drone had an escape from its start (start test)",
            f"{sum(k.get('start_escape', False) for r in planned for k in r['contacts'])}",
        ),
        (
            "  scenes with a planner-failure contact",
            f"{count(lambda r: any(not k['unavoidable'] for k in r['contacts']))}",
        ),
        ("filmplan certificate not ok", f"{count(lambda r: not r['filmplan']['certificate_ok'])}"),
        ("with uncertified flights", f"{count(lambda r: r['filmplan']['uncertified'] > 0)}"),
        ("with held flights", f"{count(lambda r: r['filmplan']['held'] > 0)}"),
        ("held flights total / flights", f"{held} / {flights}"),
        ("escape flights total", f"{sum(r['filmplan'].get('escape', 0) for r in planned)}"),
        ("dash flights total", f"{sum(r['filmplan'].get('dash', 0) for r in planned)}"),
        (
            "max FD speed / max_speed",
            f"{max((r['check']['vmax'] / r['params']['max_speed'] for r in planned), default=0):.4f}",  # noqa: E501
        ),
        (
            "max FD accel / max_accel",
            f"{max((r['check']['amax'] / r['params']['max_accel'] for r in planned), default=0):.4f}",  # noqa: E501
        ),
        (
            "max first-sample offset from the start [m]",
            f"{max((r['check']['start_off'] for r in planned), default=0):.2e}",
        ),
        (
            "wall per scene median / p95 / max [s]",
            f"{np.median(walls):.2f} / {np.percentile(walls, 95):.2f} / {walls.max():.2f}",
        ),
        (
            "slowest scenes [s]",
            ", ".join(
                f"#{r['params']['index']} {r['wall']:.1f}"
                for r in sorted(planned, key=lambda r: -r["wall"])[:3]
            ),
        ),
    ]
    lines = ["| | scenes |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    reasons: dict[str, int] = {}
    for r in skipped:
        key = r["skipped"].split(" ", 1)[0] + " " + _reason(r["skipped"])
        reasons[key] = reasons.get(key, 0) + 1
    if reasons:
        lines += ["", "Skipped draws by reason:", ""]
        lines += [f"- {n} x {k}" for k, n in sorted(reasons.items(), key=lambda kv: -kv[1])]
    bad = [(r, faults(r)) for r in recs if "skipped" not in r]
    bad = [(r, f) for r, f in bad if f]
    lines += ["", f"Faulty scenes: {len(bad)}", ""]
    for r, f in sorted(bad, key=lambda rf: rf[0]["params"]["index"]):
        p = r["params"]
        desc = ", ".join(f"{k}={v}" for k, v in p.items())
        lines.append(f"- **#{p['index']}** ({desc}): " + "; ".join(f))
        if "filmplan" in r:
            lines.append(
                f"  - sources {r['filmplan']['sources']}, routes {r['filmplan']['route_status']}"
            )
        lines.append(f'  - `python -c "{repro(p)}"`')
        if "traceback" in r:
            tb = r["traceback"].strip().splitlines()
            lines.append("  - traceback tail: `" + " | ".join(x.strip() for x in tb[-4:]) + "`")
    return "\n".join(lines)


def _reason(msg: str) -> str:
    """The skip message with its numbers dropped, so equal reasons group."""
    text = msg.split(": ", 1)[-1]
    return "".join("N" if ch.isdigit() else ch for ch in text).replace("NN", "N").replace("NN", "N")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="parameter sets to draw")
    ap.add_argument("--seed", type=int, default=0, help="master seed of the draws")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", type=int, nargs="*", help="run just these draw indices")
    ap.add_argument("--family", choices=FAMILIES, default="default", help="scene family")
    ap.add_argument(
        "--starts",
        choices=("safe", "any"),
        help="drone starts: safe (random_scene's default) or any; default by family",
    )
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    starts = args.starts or ("any" if args.family == "fast-actors" else "safe")
    indices = args.only if args.only else list(range(args.n))
    recs: list[dict] = []
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futs = [pool.submit(run_one, args.seed, i, args.family, starts) for i in indices]
        for done, fut in enumerate(as_completed(futs), 1):
            rec = fut.result()
            recs.append(rec)
            if "skipped" not in rec and faults(rec):
                print(f"  #{rec['params']['index']}: " + "; ".join(faults(rec)), file=sys.stderr)
            if done % 25 == 0 or done == len(futs):
                print(f"[{done}/{len(futs)}] {time.perf_counter() - start:.0f} s", file=sys.stderr)
    text = f"Family `{args.family}`, drone starts `{starts}`.\n\n" + summary(recs)
    text += f"\n\nTotal run time {time.perf_counter() - start:.0f} s with {args.workers} workers."
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        cmd = "python benchmarks/stress_trajectories.py " + " ".join(
            sys.argv[1:] if argv is None else argv
        )
        args.out.write_text(f"<!-- {cmd} -->\n\n`{cmd}`\n\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
