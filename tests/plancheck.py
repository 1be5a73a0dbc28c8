"""Independent re-computation of a plan's metrics from ``plan.json`` alone.

This is the test suite's oracle for the planner's own numbers (STYLE.md: "a validator is
the oracle"). It is written from ``spec/plan.md`` and ``spec/scene.md`` only, in plain
numpy, and imports nothing from ``filmplan`` so that a bug there cannot hide here.

Conventions taken from the specs
--------------------------------
- ``map.rows[j]`` is row ``j`` (y); ``rows[j][i]`` is cell ``(i, j)``, which covers
  ``[i*s, (i+1)*s) x [j*s, (j+1)*s)`` for ``s = map.cell_size`` [m]. ``@ T O W`` are
  blocked, ``. G S`` free. Everything outside the map counts as blocked.
- Drone samples are ``[t, x, y, z, yaw]``, actor samples ``[t, x, y]``, on one common time
  grid from 0 at 10 Hz or finer. Only the horizontal position ``(x, y)`` enters any
  metric.

Choices the specs leave open (documented here so the planner can agree with them)
--------------------------------------------------------------------------------
- Line of sight is exact: the segment is tested against every blocked cell in its
  bounding box as a *half-open* square, so a segment through a cell's corner, or running
  along the cell's bottom or left edge, touches that cell. The map is convex, so the
  segment stays in it exactly when both ends do.
- Range and field-of-view tests are inclusive with a tolerance of 1e-9 (metres, radians).
- ``collisions`` counts sample times at which some drone disc *overlaps* a blocked cell
  (or reaches outside the map), another drone disc, or an actor disc. Overlap means
  centre-to-square (or centre-to-centre) distance below the radius sum by more than
  1e-9 m: discs that merely touch do not collide.
- ``min_separation`` is the raw minimum centre-to-centre distance [m] between any two
  drones over the sample times (radii are *not* subtracted); ``math.inf`` with fewer than
  two drones (the plan may then hold ``null``).
- ``coverage`` is ``nan`` for a plan without actors (no pairs to count).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "FORMAT",
    "check_structure",
    "recompute",
    "compare",
    "blocked_from_rows",
    "line_of_sight",
    "disc_hits_blocked",
    "covered",
    "dynamics",
    "reach_from_rest",
    "actor_contacts",
]

FORMAT = "filmplan.plan/1"
BLOCKED_SYMBOLS = frozenset("@TOW")
FREE_SYMBOLS = frozenset(".GS")
METRIC_KEYS = (
    "coverage",
    "agents_total_cost",
    "actors_total_cost",
    "nodes_expanded",
    "min_separation",
    "collisions",
    "planning_time_s",
)
#: Coarsest allowed sample step [s] (10 Hz).
MAX_STEP = 0.1
_TIME_TOL = 1e-6  # [s]
_GEOM_TOL = 1e-9  # [m] and [rad]
_SNAP_TOL = 1e-9  # [cells]


# --------------------------------------------------------------------------- structure
def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_structure(plan: Any) -> list[str]:
    """List the ways ``plan`` breaks the ``filmplan.plan/1`` format (empty when none).

    Parameters
    ----------
    plan : dict
        The parsed ``plan.json``.

    Returns
    -------
    list of str
        One message per problem, each naming the key, e.g.
        ``"drones[1].samples: times differ from drones[0] at sample 3"``.
    """
    if not isinstance(plan, dict):
        return [f"plan: must be a JSON object, got {type(plan).__name__}"]
    problems: list[str] = []
    for key in ("format", "scene", "map", "camera", "drones", "actors", "assignments", "metrics"):
        if key not in plan:
            problems.append(f"plan: missing key {key!r}")
    if "format" in plan and plan["format"] != FORMAT:
        problems.append(f"format: expected {FORMAT!r}, got {plan['format']!r}")
    if "scene" in plan and not isinstance(plan["scene"], str):
        problems.append("scene: must be a string")
    if "map" in plan:
        problems += _check_map(plan["map"])
    if "camera" in plan:
        problems += _check_camera(plan["camera"])
    ids: dict[str, set[str]] = {}
    times: list[tuple[str, np.ndarray]] = []
    for kind, width in (("drones", 5), ("actors", 3)):
        if kind in plan:
            found, t, p = _check_tracks(plan[kind], kind, width)
            ids[kind] = found
            times += t
            problems += p
    problems += _check_times(times, plan.get("duration"))
    if "assignments" in plan:
        problems += _check_assignments(plan["assignments"], ids.get("drones"), ids.get("actors"))
    if "metrics" in plan:
        problems += _check_metrics(plan["metrics"])
    return problems


def _check_map(m: Any) -> list[str]:
    if not isinstance(m, dict):
        return ["map: must be an object"]
    problems = []
    if not (_is_number(m.get("cell_size")) and m["cell_size"] > 0):
        problems.append(f"map.cell_size: must be a positive number, got {m.get('cell_size')!r}")
    rows = m.get("rows")
    if not (isinstance(rows, list) and rows and all(isinstance(r, str) for r in rows)):
        problems.append("map.rows: must be a non-empty list of strings")
        return problems
    if not rows[0] or any(len(r) != len(rows[0]) for r in rows):
        problems.append("map.rows: rows must be non-empty and of equal length")
    bad = {c for r in rows for c in r} - BLOCKED_SYMBOLS - FREE_SYMBOLS
    if bad:
        problems.append(f"map.rows: unknown symbols {sorted(bad)}")
    return problems


def _check_camera(c: Any) -> list[str]:
    if not isinstance(c, dict):
        return ["camera: must be an object"]
    problems = []
    for key in ("fov_deg", "min_range", "max_range"):
        if not _is_number(c.get(key)):
            problems.append(f"camera.{key}: must be a number, got {c.get(key)!r}")
    if problems:
        return problems
    if not 0 < c["fov_deg"] <= 360:
        problems.append(f"camera.fov_deg: must lie in (0, 360], got {c['fov_deg']}")
    if not 0 <= c["min_range"] < c["max_range"]:
        problems.append(
            f"camera: need 0 <= min_range < max_range, got {c['min_range']}, {c['max_range']}"
        )
    return problems


def _check_tracks(
    tracks: Any, kind: str, width: int
) -> tuple[set[str], list[tuple[str, np.ndarray]], list[str]]:
    if not isinstance(tracks, list) or not tracks:
        return set(), [], [f"{kind}: must be a non-empty list"]
    problems = []
    ids: set[str] = set()
    times = []
    for n, tr in enumerate(tracks):
        where = f"{kind}[{n}]"
        if not isinstance(tr, dict):
            problems.append(f"{where}: must be an object")
            continue
        tid = tr.get("id")
        if not isinstance(tid, str):
            problems.append(f"{where}.id: must be a string, got {tid!r}")
        elif tid in ids:
            problems.append(f"{where}.id: duplicate id {tid!r}")
        else:
            ids.add(tid)
        if not (_is_number(tr.get("radius")) and tr["radius"] > 0):
            problems.append(f"{where}.radius: must be a positive number, got {tr.get('radius')!r}")
        samples = tr.get("samples")
        if not isinstance(samples, list) or len(samples) < 2:
            problems.append(f"{where}.samples: must be a list of at least 2 samples")
            continue
        bad = next(
            (
                k
                for k, s in enumerate(samples)
                if not (isinstance(s, list) and len(s) == width and all(map(_is_number, s)))
            ),
            None,
        )
        if bad is not None:
            problems.append(
                f"{where}.samples[{bad}]: must be {width} finite numbers, got {samples[bad]!r}"
            )
            continue
        times.append((where, np.array([s[0] for s in samples], dtype=float)))
    return ids, times, problems


def _check_times(times: list[tuple[str, np.ndarray]], duration: Any) -> list[str]:
    if not times:
        return []
    ref_name, ref = times[0]
    problems = []
    if abs(ref[0]) > _TIME_TOL:
        problems.append(f"{ref_name}.samples: time grid must start at 0, starts at {ref[0]}")
    steps = np.diff(ref)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        problems.append(f"{ref_name}.samples: times must increase strictly (sample {k})")
    else:
        if steps.max() > MAX_STEP + _TIME_TOL:
            problems.append(f"{ref_name}.samples: step {steps.max():g} s is coarser than 10 Hz")
        # A regular grid; only the last step may be shorter (a duration that is not a
        # multiple of the step).
        irregular = np.abs(steps[:-1] - steps[0]) > _TIME_TOL
        if np.any(irregular) or steps[-1] > steps[0] + _TIME_TOL:
            k = int(np.argmax(irregular)) + 1 if np.any(irregular) else len(steps)
            problems.append(f"{ref_name}.samples: time grid is not regular (sample {k})")
    if _is_number(duration) and abs(ref[-1] - duration) > _TIME_TOL:
        problems.append(f"{ref_name}.samples: end at {ref[-1]} s, duration is {duration} s")
    for name, t in times[1:]:
        if t.shape != ref.shape:
            problems.append(f"{name}.samples: {t.size} sample times, {ref_name} has {ref.size}")
        elif np.any(np.abs(t - ref) > _TIME_TOL):
            k = int(np.argmax(np.abs(t - ref) > _TIME_TOL))
            problems.append(f"{name}.samples: times differ from {ref_name} at sample {k}")
    return problems


def _check_assignments(a: Any, drones: set[str] | None, actors: set[str] | None) -> list[str]:
    if not isinstance(a, list):
        return ["assignments: must be a list"]
    problems = []
    per_time: dict[float, list[str]] = {}
    for n, e in enumerate(a):
        where = f"assignments[{n}]"
        if not isinstance(e, dict):
            problems.append(f"{where}: must be an object")
            continue
        if not _is_number(e.get("t")) or e["t"] < 0:
            problems.append(f"{where}.t: must be a time >= 0, got {e.get('t')!r}")
        d = e.get("drone")
        if drones is not None and d not in drones:
            problems.append(f"{where}.drone: unknown drone {d!r}")
        act = e.get("actor", "<missing>")
        if act is not None and actors is not None and act not in actors:
            problems.append(f"{where}.actor: unknown actor {act!r}")
        vp = e.get("viewpoint")
        if act is not None and not (
            isinstance(vp, list) and len(vp) == 3 and all(map(_is_number, vp))
        ):
            problems.append(f"{where}.viewpoint: must be [x, y, z], got {vp!r}")
        if _is_number(e.get("t")) and isinstance(d, str):
            per_time.setdefault(round(float(e["t"]), 6), []).append(d)
    if drones:
        for t, ds in sorted(per_time.items()):
            if sorted(ds) != sorted(drones):
                problems.append(
                    f"assignments at t={t:g}: need one entry per drone {sorted(drones)}, "
                    f"got {sorted(ds)}"
                )
    return problems


def _check_metrics(m: Any) -> list[str]:
    if not isinstance(m, dict):
        return ["metrics: must be an object"]
    problems = []
    for key in METRIC_KEYS:
        if key not in m:
            problems.append(f"metrics: missing key {key!r}")
        elif key == "min_separation" and m[key] is None:
            pass  # fewer than two drones
        elif not _is_number(m[key]):
            problems.append(f"metrics.{key}: must be a number, got {m[key]!r}")
    if _is_number(m.get("coverage")) and not 0 <= m["coverage"] <= 1:
        problems.append(f"metrics.coverage: must lie in [0, 1], got {m['coverage']}")
    for key in ("collisions", "nodes_expanded"):
        v = m.get(key)
        if _is_number(v) and (v != int(v) or v < 0):
            problems.append(f"metrics.{key}: must be a count, got {v}")
    return problems


# --------------------------------------------------------------------------- geometry
def blocked_from_rows(rows: Sequence[str]) -> np.ndarray:
    """Boolean occupancy ``blocked[j, i]`` for cell ``(i, j)``; ``rows[0]`` is ``j = 0``."""
    return np.array([[c in BLOCKED_SYMBOLS for c in r] for r in rows], dtype=bool)


def _snap(u: float) -> float:
    """Snap a coordinate in cell units onto a grid line it lies within rounding of."""
    r = round(u)
    return float(r) if abs(u - r) < _SNAP_TOL else u


def line_of_sight(
    blocked: np.ndarray, cell_size: float, p: Sequence[float], q: Sequence[float]
) -> bool:
    """True when the segment ``p``-``q`` [m] stays in the map and touches no blocked cell.

    Each blocked cell in the segment's bounding box is tested exactly: the parameters
    ``t`` in ``[0, 1]`` with ``i <= x(t)/s < i+1`` and ``j <= y(t)/s < j+1`` form an
    interval whose ends are closed or open; the cell is touched when it is not empty.

    Parameters
    ----------
    blocked : numpy.ndarray
        ``blocked[j, i]`` for cell ``(i, j)``.
    cell_size : float
        Cell side [m].
    p, q : sequence of float
        Segment ends ``(x, y)`` [m].
    """
    h, w = blocked.shape
    u0, v0 = _snap(p[0] / cell_size), _snap(p[1] / cell_size)
    u1, v1 = _snap(q[0] / cell_size), _snap(q[1] / cell_size)
    for u, v in ((u0, v0), (u1, v1)):
        if not (0 <= u < w and 0 <= v < h):
            return False
    i_lo, i_hi = math.floor(min(u0, u1)), math.floor(max(u0, u1))
    j_lo, j_hi = math.floor(min(v0, v1)), math.floor(max(v0, v1))
    jj, ii = np.nonzero(blocked[j_lo : j_hi + 1, i_lo : i_hi + 1])
    if ii.size == 0:
        return True
    cells = ((ii + i_lo).astype(float), (jj + j_lo).astype(float))
    lo = np.zeros(ii.size)
    hi = np.ones(ii.size)
    lo_closed = np.ones(ii.size, dtype=bool)
    hi_closed = np.ones(ii.size, dtype=bool)
    empty = np.zeros(ii.size, dtype=bool)

    def tighten_lo(b: np.ndarray, closed: bool) -> None:
        nonlocal lo, lo_closed
        lo_closed = np.where(b > lo, closed, np.where(b == lo, lo_closed & closed, lo_closed))
        lo = np.maximum(lo, b)

    def tighten_hi(b: np.ndarray, closed: bool) -> None:
        nonlocal hi, hi_closed
        hi_closed = np.where(b < hi, closed, np.where(b == hi, hi_closed & closed, hi_closed))
        hi = np.minimum(hi, b)

    for a, d, c in ((u0, u1 - u0, cells[0]), (v0, v1 - v0, cells[1])):
        if d == 0.0:
            empty |= ~((c <= a) & (a < c + 1))
            continue
        t_low_edge = (c - a) / d  # coordinate == c: inside (closed side)
        t_high_edge = (c + 1 - a) / d  # coordinate == c + 1: outside (open side)
        if d > 0:
            tighten_lo(t_low_edge, True)
            tighten_hi(t_high_edge, False)
        else:
            tighten_hi(t_low_edge, True)
            tighten_lo(t_high_edge, False)
    touched = ~empty & (
        (lo < hi - _GEOM_TOL) | ((np.abs(lo - hi) <= _GEOM_TOL) & lo_closed & hi_closed)
    )
    return not bool(touched.any())


def disc_hits_blocked(
    blocked: np.ndarray, cell_size: float, xy: np.ndarray, radius: float
) -> np.ndarray:
    """For each centre in ``xy`` (shape ``(n, 2)``, [m]): does the disc of ``radius`` [m]
    overlap a blocked cell or reach outside the map?"""
    h, w = blocked.shape
    s = cell_size
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    x, y = xy[:, 0], xy[:, 1]
    r = radius - _GEOM_TOL
    hit = (x - r < 0) | (y - r < 0) | (x + r > w * s) | (y + r > h * s)
    jj, ii = np.nonzero(blocked)
    if ii.size == 0:
        return hit
    x0, y0 = ii * s, jj * s
    chunk = max(1, 1_000_000 // ii.size)  # bound the (n, cells) temporaries
    for k in range(0, xy.shape[0], chunk):
        cx, cy = x[k : k + chunk, None], y[k : k + chunk, None]
        dx = np.maximum(np.maximum(x0 - cx, 0.0), cx - (x0 + s))
        dy = np.maximum(np.maximum(y0 - cy, 0.0), cy - (y0 + s))
        hit[k : k + chunk] |= np.any(dx * dx + dy * dy < r * r, axis=1)
    return hit


# --------------------------------------------------------------------------- metrics
def _tracks(plan: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times (T,), drone samples (D, T, 5), drone radii, actor samples (A, T, 3), radii."""
    try:
        drones = [np.asarray(d["samples"], dtype=float) for d in plan["drones"]]
        actors = [np.asarray(a["samples"], dtype=float) for a in plan["actors"]]
        d_r = np.array([d["radius"] for d in plan["drones"]], dtype=float)
        a_r = np.array([a["radius"] for a in plan["actors"]], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"cannot recompute: malformed drones or actors ({exc})") from exc
    if not drones:
        raise ValueError("cannot recompute: the plan has no drones")
    t = drones[0][:, 0] if drones[0].ndim == 2 else np.empty(0)
    for name, arrs, width in (("drones", drones, 5), ("actors", actors, 3)):
        for n, a in enumerate(arrs):
            if a.ndim != 2 or a.shape[1] != width:
                raise ValueError(f"cannot recompute: {name}[{n}].samples must be rows of {width}")
            if a.shape[0] != t.size or np.any(np.abs(a[:, 0] - t) > _TIME_TOL):
                raise ValueError(f"cannot recompute: {name}[{n}] is not on drones[0]'s times")
    d = np.stack(drones)
    a = np.stack(actors) if actors else np.empty((0, t.size, 3))
    return t, d, d_r, a, a_r


def covered(plan: dict) -> np.ndarray:
    """Boolean ``(n_actors, n_times)``: is actor ``a`` covered at sample ``k`` (scene.md)?"""
    _, d, _, a, _ = _tracks(plan)
    cam = plan["camera"]
    blocked = blocked_from_rows(plan["map"]["rows"])
    s = float(plan["map"]["cell_size"])
    half_fov = math.radians(cam["fov_deg"]) / 2
    rel = a[None, :, :, 1:3] - d[:, None, :, 1:3]  # (D, A, T, 2): drone -> actor
    dist = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0])
    off = (bearing - d[:, None, :, 4] + math.pi) % (2 * math.pi) - math.pi
    candidate = (
        (dist >= cam["min_range"] - _GEOM_TOL)
        & (dist <= cam["max_range"] + _GEOM_TOL)
        & (np.abs(off) <= half_fov + _GEOM_TOL)
    )
    out = np.zeros(a.shape[:2], dtype=bool)
    for di, ai, k in zip(*np.nonzero(candidate), strict=True):
        if not out[ai, k] and line_of_sight(blocked, s, d[di, k, 1:3], a[ai, k, 1:3]):
            out[ai, k] = True
    return out


def _path_length(xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def recompute(plan: dict) -> dict[str, float | int]:
    """Recompute a plan's metrics from its samples, map and camera alone.

    Parameters
    ----------
    plan : dict
        The parsed ``plan.json``; ``metrics`` is not read.

    Returns
    -------
    dict
        ``coverage`` (fraction of covered (actor, sample time) pairs), ``agents_total_cost``
        and ``actors_total_cost`` (summed horizontal path lengths [m]), ``min_separation``
        (minimum drone centre distance [m], ``inf`` for one drone) and ``collisions``
        (number of sample times with any drone collision).

    Raises
    ------
    ValueError
        When the samples are too malformed to compute anything (see :func:`check_structure`).
    """
    t, d, d_r, a, a_r = _tracks(plan)
    blocked = blocked_from_rows(plan["map"]["rows"])
    s = float(plan["map"]["cell_size"])
    cov = covered(plan)
    coverage = float(cov.mean()) if cov.size else math.nan

    hit = np.zeros(t.size, dtype=bool)
    for n in range(d.shape[0]):
        hit |= disc_hits_blocked(blocked, s, d[n, :, 1:3], float(d_r[n]))
    min_sep = math.inf
    for m in range(d.shape[0]):
        for n in range(m + 1, d.shape[0]):
            sep = np.hypot(*(d[m, :, 1:3] - d[n, :, 1:3]).T)
            min_sep = min(min_sep, float(sep.min()))
            hit |= sep < d_r[m] + d_r[n] - _GEOM_TOL
        for n in range(a.shape[0]):
            gap = np.hypot(*(d[m, :, 1:3] - a[n, :, 1:3]).T)
            hit |= gap < d_r[m] + a_r[n] - _GEOM_TOL
    return {
        "coverage": coverage,
        "agents_total_cost": sum(_path_length(x[:, 1:3]) for x in d),
        "actors_total_cost": sum(_path_length(x[:, 1:3]) for x in a),
        "min_separation": min_sep,
        "collisions": int(hit.sum()),
    }


def compare(plan: dict) -> list[str]:
    """Mismatches between ``plan["metrics"]`` and :func:`recompute` (empty when they agree).

    Tolerances: coverage 0.02 absolute; costs 2 % relative; collisions exactly;
    min_separation ``1e-6 + 1 %`` (``null`` or ``inf`` accepted for fewer than two drones).
    """
    reported = plan.get("metrics")
    if not isinstance(reported, dict):
        return ["metrics: missing"]
    ours = recompute(plan)
    problems = []

    def mismatch(key: str, why: str) -> None:
        problems.append(
            f"metrics.{key} = {reported.get(key)!r} but plancheck recomputes {ours[key]!r} ({why})"
        )

    for key in ours:
        if key not in reported:
            problems.append(f"metrics: missing key {key!r}")
    cov = reported.get("coverage")
    if math.isnan(ours["coverage"]):
        cov_ok = cov is None or (isinstance(cov, float) and math.isnan(cov))
    else:
        cov_ok = _is_number(cov) and abs(cov - ours["coverage"]) <= 0.02
    if "coverage" in reported and not cov_ok:
        mismatch("coverage", "tolerance 0.02 absolute")
    for key in ("agents_total_cost", "actors_total_cost"):
        v = reported.get(key)
        if key in reported and not (
            _is_number(v) and abs(v - ours[key]) <= 0.02 * abs(ours[key]) + 1e-9
        ):
            mismatch(key, "tolerance 2 % relative")
    if "collisions" in reported and reported["collisions"] != ours["collisions"]:
        mismatch("collisions", "must be equal")
    sep = reported.get("min_separation")
    if "min_separation" in reported:
        if math.isinf(ours["min_separation"]):
            ok = sep is None or (isinstance(sep, float) and math.isinf(sep))
        else:
            ok = _is_number(sep) and abs(sep - ours["min_separation"]) <= (
                1e-6 + 0.01 * ours["min_separation"]
            )
        if not ok:
            mismatch("min_separation", "tolerance 1e-6 + 1 %")
    return problems


# --------------------------------------------------------------------------- dynamics
#: plan.json rounds samples to 6 decimals (1 um, 1 us): at most this off [m] and [s].
ROUNDING = 5e-7


def dynamics(plan: dict, *, rel_tol: float = 1e-6) -> dict[str, Any]:
    """Speed and acceleration of every drone by finite differences of its samples.

    The 3D position ``(x, y, z)`` is differenced (the bounds are 3D norms): velocity
    ``v_k = (p_{k+1} - p_k) / (t_{k+1} - t_k)`` per interval and acceleration
    ``a_k = 2 (v_{k+1} - v_k) / (t_{k+2} - t_k)`` per interior sample (the divided
    difference, right for unequal steps too). For a C1 flight each component of ``v_k``
    is the mean of the velocity over its interval and of ``a_k`` a weighted mean of the
    acceleration over ``[t_k, t_{k+2}]``, so neither exceeds the flight's true maximum:
    a violation here is a real one (or rounding).

    A sample counts as a violation when its norm exceeds the drone's bound by more
    than ``rel_tol`` times the bound plus what rounding the samples to 6 decimals
    (``r = ROUNDING`` in positions and times) can add: ``(sqrt(3) + |v|) 2 r / h`` for
    a speed over a step ``h``, and ``(sqrt(3) + max|v|) 8 r / (h_min (t_{k+2} - t_k)) +
    |a| 2 r / (t_{k+2} - t_k)`` for an acceleration. At 10 Hz and 2 m/s that is 6e-5 m/s
    and 8e-4 m/s^2: second differences amplify rounding by ``1 / h^2``, so a relative
    tolerance of 1e-6 alone would count rounding noise as violations.

    Parameters
    ----------
    plan : dict
        The parsed ``plan.json``; every drone needs ``max_speed``, ``max_accel`` and
        ``samples``.
    rel_tol : float
        Relative tolerance on the bounds.

    Returns
    -------
    dict
        ``max_speed`` [m/s], ``max_accel`` [m/s^2], ``speed_violations`` and
        ``accel_violations`` (counts of intervals and of interior samples) over all
        drones, and ``per_drone``: the same four per drone id.
    """
    per: dict[str, dict[str, float | int]] = {}
    for d in plan["drones"]:
        x = np.asarray(d["samples"], dtype=float)
        t, p = x[:, 0], x[:, 1:4]
        h = np.diff(t)
        v = np.diff(p, axis=0) / h[:, None]
        speed = np.linalg.norm(v, axis=1)
        h2 = t[2:] - t[:-2]
        a = 2.0 * np.diff(v, axis=0) / h2[:, None]
        accel = np.linalg.norm(a, axis=1)
        r = ROUNDING
        v_tol = (math.sqrt(3.0) + speed) * 2.0 * r / h
        # Rounded positions move each v by 2 r / h, so a by 8 r / (h_min h2) per component;
        # rounded times move each v by |v| 2 r / h and h2 by 2 r.
        hk = np.minimum(h[:-1], h[1:])
        fast = np.maximum(speed[:-1], speed[1:])
        a_tol = (math.sqrt(3.0) + fast) * 8.0 * r / (hk * h2) + accel * 2.0 * r / h2
        vmax, amax = float(d["max_speed"]), float(d["max_accel"])
        per[d["id"]] = {
            "max_speed": float(speed.max()) if speed.size else 0.0,
            "max_accel": float(accel.max()) if accel.size else 0.0,
            "speed_violations": int(np.sum(speed > vmax * (1.0 + rel_tol) + v_tol)),
            "accel_violations": int(np.sum(accel > amax * (1.0 + rel_tol) + a_tol)),
        }
    rows = list(per.values())
    return {
        "max_speed": max((r_["max_speed"] for r_ in rows), default=0.0),
        "max_accel": max((r_["max_accel"] for r_ in rows), default=0.0),
        "speed_violations": sum(int(r_["speed_violations"]) for r_ in rows),
        "accel_violations": sum(int(r_["accel_violations"]) for r_ in rows),
        "per_drone": per,
    }


# --------------------------------------------------------------------------- avoidability
def reach_from_rest(t: np.ndarray, max_speed: float, max_accel: float) -> np.ndarray:
    """How far [m] a point at rest at time 0 can be at times ``t`` [s] (``t >= 0``).

    With ``|v| <= max_speed`` and ``|a| <= max_accel`` the fastest way to any distance
    is straight, at full acceleration until the speed bound, then at full speed; every
    point closer is reached too (by going slower), so the set of positions a point at
    rest can be at, at time ``t``, is exactly the disc of this radius around it.
    """
    t = np.asarray(t, dtype=float)
    t_full = max_speed / max_accel
    return np.where(
        t <= t_full,
        0.5 * max_accel * t * t,
        max_speed * t - max_speed * max_speed / (2.0 * max_accel),
    )


def actor_contacts(plan: dict) -> list[dict[str, Any]]:
    """Every drone-actor contact of a plan, each classified as avoidable or not.

    A contact is a maximal run of consecutive sample times at which the drone's disc
    overlaps the actor's (the ``collisions`` rule). It is *unavoidable* only when at one
    of its sample times ``t`` the disc of every position the drone could have reached
    from its start lies inside the actor's disc grown by the drone's radius: the drone
    is at rest at its first sample (docs/formats/plan.md), so that disc is centred on
    the start with radius :func:`reach_from_rest` (its ``max_speed`` and ``max_accel``;
    obstacles and the other drones ignored, which only make more positions
    unreachable), and it lies
    inside when ``|actor(t) - start| + reach(t)`` is below the radius sum by more than
    the contact tolerance. Then every flight within the bounds overlaps the actor at
    ``t``. Any other contact is a planner failure: the rule never blames the scene for
    a contact that some flight could have avoided, though it may blame the planner for
    one no flight could (a disc that sweeps over every way out without ever covering
    the whole reachable disc at one time).

    Parameters
    ----------
    plan : dict
        The parsed ``plan.json``; every drone needs ``max_speed`` and ``max_accel``.

    Returns
    -------
    list of dict
        One per contact, in drone then actor then time order: ``drone`` and ``actor``
        (ids), ``t_start`` and ``t_end`` [s] (first and last overlapping sample),
        ``depth`` (the deepest overlap [m]), ``unavoidable`` (bool) and ``doomed_at``
        (the first sample time [s] of the contact at which no flight could be clear,
        None when there is none).
    """
    t, d, d_r, a, a_r = _tracks(plan)
    out: list[dict[str, Any]] = []
    for n, dr in enumerate(plan["drones"]):
        start = d[n, 0, 1:3]
        reach = reach_from_rest(t - t[0], float(dr["max_speed"]), float(dr["max_accel"]))
        for k, ac in enumerate(plan["actors"]):
            need = d_r[n] + a_r[k]
            gap = np.hypot(*(d[n, :, 1:3] - a[k, :, 1:3]).T)
            hit = gap < need - _GEOM_TOL
            doomed = np.hypot(*(a[k, :, 1:3] - start).T) + reach < need - _GEOM_TOL
            edges = np.flatnonzero(np.diff(np.concatenate([[0], hit.astype(int), [0]])))
            for i0, i1 in zip(edges[::2], edges[1::2], strict=True):
                when = np.flatnonzero(doomed[i0:i1])
                out.append(
                    {
                        "drone": dr["id"],
                        "actor": ac["id"],
                        "t_start": float(t[i0]),
                        "t_end": float(t[i1 - 1]),
                        "depth": float(need - gap[i0:i1].min()),
                        "unavoidable": bool(when.size),
                        "doomed_at": float(t[i0 + when[0]]) if when.size else None,
                    }
                )
    return out
