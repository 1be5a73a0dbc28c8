"""Scenes: the `filmplan.scene/1` input format, loaded and checked before any planning.

Every rule of ``spec/scene.md`` (and each documented filmplan extension, see
``docs/scene-extensions.md``) is checked here, up front. A broken rule raises
:class:`~filmplan.errors.SceneError` with one line naming the file, the key and the rule,
e.g. ``scene.yaml: drones.starts[2] (3.5, 7.5) lies in a blocked cell``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Set
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from filmplan.errors import SceneError
from filmplan.grid import Grid

__all__ = [
    "FORMAT",
    "Camera",
    "Lattice",
    "TimeSettings",
    "Drones",
    "Actor",
    "PlannerSettings",
    "Scene",
    "load_scene",
    "parse_scene",
    "scene_to_dict",
]

FORMAT = "filmplan.scene/1"
_NAME = re.compile(r"^[a-z0-9._-]+$")
# Largest drone radius, as a fraction of the cell size, for which grid routes that are
# free of vertex and swap conflicts keep drones apart (two drones moving at right angles
# into / out of one cell come within s/sqrt(2)) and clear of blocked cells (s/2).
MAX_RADIUS_FRACTION = math.sqrt(2.0) / 4.0


def _frozen(a: Any, dtype: Any = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, slots=True, kw_only=True)
class Camera:
    """Camera model: horizontal field of view and horizontal range.

    Parameters
    ----------
    fov_deg : float
        Horizontal field of view [deg], in ``(0, 360]``.
    min_range, max_range : float
        Horizontal drone-actor distance band [m] in which an actor can be filmed.
    """

    fov_deg: float = 90.0
    min_range: float = 1.0
    max_range: float = 8.0

    @property
    def half_fov(self) -> float:
        """Half the field of view [rad]."""
        return math.radians(self.fov_deg) / 2.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Lattice:
    """The spherical lattice of candidate camera positions around an actor.

    Parameters
    ----------
    yaw_bins : int
        Number of equally spaced bearings around the actor (bearing 0 is +x).
    tilt_deg : tuple of float
        Elevation angles above the horizontal [deg].
    distances : tuple of float
        Distances from the actor along the line of sight [m].
    """

    yaw_bins: int = 16
    tilt_deg: tuple[float, ...] = (10.0, 25.0, 40.0, 55.0, 70.0, 85.0)
    distances: tuple[float, ...] = (1.5, 3.0, 4.5, 6.0, 7.5, 9.0)

    @property
    def size(self) -> int:
        """Candidates per actor and time (``yaw_bins * len(tilt) * len(distances)``)."""
        return self.yaw_bins * len(self.tilt_deg) * len(self.distances)


@dataclass(frozen=True, slots=True, kw_only=True)
class TimeSettings:
    """Discrete time and the receding horizon.

    Parameters
    ----------
    dt : float
        Seconds per discrete step [s]: a drone moves one cell or waits once per step.
    horizon : float
        Planning horizon [s], a multiple of ``dt``.
    replan_every : float
        Receding-horizon period [s], a multiple of ``dt`` and at most ``horizon``.
    duration : float
        Length of the simulated shot [s].
    """

    dt: float = 0.5
    horizon: float = 10.0
    replan_every: float = 2.0
    duration: float = 30.0

    @property
    def horizon_steps(self) -> int:
        """Horizon in steps."""
        return round(self.horizon / self.dt)

    @property
    def replan_steps(self) -> int:
        """Re-planning period in steps."""
        return round(self.replan_every / self.dt)

    @property
    def total_steps(self) -> int:
        """Steps needed to cover ``duration`` (rounded up)."""
        return math.ceil(self.duration / self.dt - 1e-9)


@dataclass(frozen=True, slots=True, kw_only=True)
class Drones:
    """The camera drones (all alike).

    Parameters
    ----------
    ids : tuple of str
        Drone names, ``d1``, ``d2``, ... unless the scene gives ``drones.ids``.
    radius : float
        Collision radius [m].
    max_speed : float
        Speed bound [m/s].
    max_accel : float
        Acceleration bound [m/s^2].
    altitude : tuple of float
        Allowed flight altitude band ``(low, high)`` [m].
    starts : numpy.ndarray
        ``(m, 2)`` start positions [m].
    """

    ids: tuple[str, ...]
    radius: float = 0.25
    max_speed: float = 2.0
    max_accel: float = 3.0
    altitude: tuple[float, float] = (2.0, 6.0)
    starts: np.ndarray = field(default_factory=lambda: _frozen(np.zeros((0, 2))))

    def __post_init__(self) -> None:
        object.__setattr__(self, "starts", _frozen(self.starts).reshape(-1, 2))

    @property
    def count(self) -> int:
        """Number of drones."""
        return len(self.ids)


@dataclass(frozen=True, slots=True, kw_only=True)
class Actor:
    """A moving actor with time-stamped waypoints, linear in between, held after the last.

    Parameters
    ----------
    id : str
        Unique name.
    radius : float
        Body radius [m].
    waypoints : numpy.ndarray
        ``(w, 3)`` rows ``[t, x, y]`` [s, m, m], strictly increasing in ``t``.

    Examples
    --------
    >>> a = Actor(id="a1", radius=0.3, waypoints=[[0, 0.0, 0.0], [10, 10.0, 0.0]])
    >>> a.position(5.0).tolist(), a.position(20.0).tolist()
    ([5.0, 0.0], [10.0, 0.0])
    """

    id: str
    radius: float = 0.3
    waypoints: np.ndarray = field(default_factory=lambda: _frozen(np.zeros((1, 3))))

    def __post_init__(self) -> None:
        object.__setattr__(self, "waypoints", _frozen(self.waypoints).reshape(-1, 3))

    def position(self, t: float) -> np.ndarray:
        """Position ``[x, y]`` [m] at time ``t`` [s]."""
        return self.positions(np.array([t]))[0]

    def positions(self, times: np.ndarray) -> np.ndarray:
        """``(len(times), 2)`` positions [m] at ``times`` [s] (held before the first and
        after the last waypoint)."""
        w = self.waypoints
        times = np.asarray(times, dtype=float)
        return np.column_stack(
            [np.interp(times, w[:, 0], w[:, 1]), np.interp(times, w[:, 0], w[:, 2])]
        )

    @property
    def max_speed(self) -> float:
        """Fastest speed [m/s] between consecutive waypoints (0 for a standing actor)."""
        w = self.waypoints
        if len(w) < 2:
            return 0.0
        return float(np.max(np.hypot(np.diff(w[:, 1]), np.diff(w[:, 2])) / np.diff(w[:, 0])))


@dataclass(frozen=True, slots=True, kw_only=True)
class PlannerSettings:
    """filmplan's own scene key ``planner`` (an extension; see docs/scene-extensions.md).

    Parameters
    ----------
    assignment : str
        ``"ilp"`` (the integer program) or ``"ring-greedy"`` (the paper's scheme).
    min_yaw_separation_deg : float
        Spare drones on one actor must differ in bearing by at least this much [deg].
    switch_penalty : float
        Cost [m] added for a drone that changes actor at a re-plan (hysteresis).
    quality_weight : float
        Cost [m] of a viewpoint of quality 0 relative to one of quality 1.
    cbs_node_limit : int
        High-level CBS expansions per re-plan before the fallback is used (deterministic).
    cbs_time_limit : float
        Wall-clock safety limit per CBS call [s].
    trajectory : str
        ``"smooth"`` (OSQP splines, certified by FCL; see :mod:`filmplan.trajectory`) or
        ``"linear"`` (straight flight between cell centres, the paper's model: not
        dynamically feasible, kept for comparison).
    refine : str
        When the casadi/Ipopt refinement runs: ``"repair"`` (only for a drone whose QP
        trajectory fails certification), ``"always"`` or ``"off"``.
    max_yaw_rate : float
        Bound on the camera's yaw rate [rad/s].
    """

    assignment: str = "ilp"
    min_yaw_separation_deg: float = 45.0
    switch_penalty: float = 3.0
    quality_weight: float = 10.0
    cbs_node_limit: int = 2000
    cbs_time_limit: float = 20.0
    trajectory: str = "smooth"
    refine: str = "repair"
    max_yaw_rate: float = 3.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Scene:
    """A whole, checked scene.

    Parameters
    ----------
    name : str
        Scene name (``[a-z0-9._-]+``).
    seed : int
        Seed of every random choice.
    grid : Grid
        The occupancy grid planned on.
    drones : Drones
    actors : tuple of Actor
    camera : Camera
    lattice : Lattice
    time : TimeSettings
    planner : PlannerSettings
    source : str
        Where the scene came from (file name for messages).
    """

    name: str
    seed: int = 0
    grid: Grid
    drones: Drones
    actors: tuple[Actor, ...]
    camera: Camera = Camera()
    lattice: Lattice = Lattice()
    time: TimeSettings = TimeSettings()
    planner: PlannerSettings = PlannerSettings()
    source: str = "<scene>"


# --------------------------------------------------------------------------- checking
class _Check:
    """Reads one scene mapping, raising a one-line SceneError at the first broken rule."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, rule: str) -> SceneError:
        return SceneError(f"{self.source}: {key} {rule}")

    def mapping(
        self, value: Any, key: str, allowed: set[str], required: Set[str] = frozenset()
    ) -> dict:
        if not isinstance(value, Mapping):
            raise self.fail(key or "scene", f"must be a mapping, got {_kind(value)}")
        for k in value:
            if k not in allowed:
                where = f"{key}.{k}" if key else str(k)
                raise self.fail(
                    where, f"is not a known key (allowed: {', '.join(sorted(allowed))})"
                )
        for k in sorted(required):
            if k not in value:
                raise self.fail(f"{key}.{k}" if key else k, "is required")
        return dict(value)

    def number(
        self,
        value: Any,
        key: str,
        *,
        positive: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
    ) -> float:
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise self.fail(key, f"must be a finite number, got {value!r}")
        value = float(value)
        if positive and value <= 0:
            raise self.fail(key, f"must be positive, got {_fmt(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be at least {_fmt(minimum)}, got {_fmt(value)}")
        if maximum is not None and value > maximum:
            raise self.fail(key, f"must be at most {_fmt(maximum)}, got {_fmt(value)}")
        return value

    def integer(self, value: Any, key: str, *, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be at least {minimum}, got {value}")
        return int(value)

    def seq(self, value: Any, key: str, *, min_len: int = 0, length: int | None = None) -> list:
        if not isinstance(value, (list, tuple)):
            raise self.fail(key, f"must be a list, got {_kind(value)}")
        if length is not None and len(value) != length:
            raise self.fail(key, f"must have {length} entries, got {len(value)}")
        if len(value) < min_len:
            raise self.fail(
                key, f"must have at least {min_len} entr{'y' if min_len == 1 else 'ies'}"
            )
        return list(value)

    def point(self, value: Any, key: str, n: int = 2) -> tuple[float, ...]:
        return tuple(
            self.number(v, f"{key}[{i}]") for i, v in enumerate(self.seq(value, key, length=n))
        )

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"must be a non-empty string, got {value!r}")
        return value


def _kind(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__


def _fmt(x: float) -> str:
    return f"{x:g}"


def load_scene(path: str | Path) -> Scene:
    """Load and check a scene file.

    Parameters
    ----------
    path : str or Path
        The YAML scene file; a MovingAI ``map.file`` is read relative to it.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        If the file cannot be read or parsed, or breaks any rule of the format.
    """
    path = Path(path)
    data, _ = read_yaml(path, "scene")
    return parse_scene(data, source=str(path), base_dir=path.parent)


def read_yaml(path: Path, kind: str) -> tuple[Any, str]:
    """The parsed YAML document in ``path`` and its text; a ``kind`` file (``scene``,
    ``config``) that cannot be read or parsed is a one-line SceneError."""
    source = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SceneError(f"{source}: cannot read {kind} file ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "YAML"
        problem = getattr(exc, "problem", None) or "not valid YAML"
        raise SceneError(f"{source}: {where} {problem}") from None
    return data, text


_TOP = {
    "format",
    "name",
    "seed",
    "map",
    "drones",
    "actors",
    "camera",
    "viewpoints",
    "time",
    "planner",
}


def parse_scene(data: Any, *, source: str = "<scene>", base_dir: str | Path | None = None) -> Scene:
    """Check a scene given as a mapping (e.g. parsed YAML) and build the :class:`Scene`.

    Parameters
    ----------
    data : mapping
        The scene document.
    source : str
        Name used in error messages.
    base_dir : str or Path, optional
        Folder that ``map.file`` is relative to (default: the working directory).

    Raises
    ------
    SceneError
        At the first broken rule, naming ``source``, the key and the rule.
    """
    c = _Check(source)
    d = c.mapping(data, "", _TOP, {"format", "name", "drones", "actors"})
    if d["format"] != FORMAT:
        raise c.fail("format", f"must be {FORMAT!r}, got {d['format']!r}")
    name = d["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise c.fail("name", f"must match [a-z0-9._-]+, got {name!r}")
    seed = c.integer(d.get("seed", 0), "seed", minimum=0)
    grid = _parse_map(c, d.get("map", {}), seed, base_dir)
    drones = _parse_drones(c, d["drones"], grid)
    actors = _parse_actors(c, d["actors"], grid)
    camera = _parse_camera(c, d.get("camera", {}))
    lattice = _parse_lattice(c, d.get("viewpoints", {}))
    time = _parse_time(c, d.get("time", {}))
    planner = _parse_planner(c, d.get("planner", {}))
    if grid.cell_size / time.dt > drones.max_speed * (1 + 1e-9):
        raise c.fail(
            "time.dt",
            f"too short: one cell ({_fmt(grid.cell_size)} m) per step of {_fmt(time.dt)} s needs "
            f"{_fmt(grid.cell_size / time.dt)} m/s, above drones.max_speed "
            f"{_fmt(drones.max_speed)} "
            "(rule: map.cell_size / time.dt <= drones.max_speed)",
        )
    if drones.radius > MAX_RADIUS_FRACTION * grid.cell_size:
        raise c.fail(
            "drones.radius",
            f"{_fmt(drones.radius)} is above {MAX_RADIUS_FRACTION:.4f} x map.cell_size "
            f"({_fmt(MAX_RADIUS_FRACTION * grid.cell_size)} m), the largest radius grid routes "
            "keep collision-free (filmplan rule)",
        )
    return Scene(
        name=name,
        seed=seed,
        grid=grid,
        drones=drones,
        actors=actors,
        camera=camera,
        lattice=lattice,
        time=time,
        planner=planner,
        source=source,
    )


def _parse_map(c: _Check, value: Any, seed: int, base_dir: str | Path | None) -> Grid:
    m = c.mapping(value, "map", {"cell_size", "rows", "file", "random"})
    cell = c.number(m.get("cell_size", 1.0), "map.cell_size", positive=True)
    sources = [k for k in ("rows", "file", "random") if k in m]
    if len(sources) != 1:
        raise c.fail("map", f"must have exactly one of rows, file, random (got {len(sources)})")
    if "rows" in m:
        rows = c.seq(m["rows"], "map.rows", min_len=1)
        for n, r in enumerate(rows):
            if not isinstance(r, str) or not r:
                raise c.fail(f"map.rows[{n}]", f"must be a non-empty string, got {r!r}")
            if len(r) != len(rows[0]):
                raise c.fail(
                    f"map.rows[{n}]", f"has length {len(r)}, not {len(rows[0])} like map.rows[0]"
                )
            bad = sorted(set(r) - {".", "G", "S", "@", "T", "O", "W"})
            if bad:
                raise c.fail(
                    f"map.rows[{n}]", f"uses unknown symbol {bad[0]!r} (known: . G S @ T O W)"
                )
        return Grid.from_rows(rows, cell)
    if "file" in m:
        f = c.string(m["file"], "map.file")
        path = Path(base_dir or ".") / f
        if not path.is_file():
            raise c.fail("map.file", f"{f!r} not found (looked for {path})")
        try:
            return Grid.from_movingai(path, cell)
        except SceneError as exc:
            raise c.fail("map.file", f"is not a valid MovingAI map: {exc}") from None
    r = c.mapping(
        m["random"], "map.random", {"width", "height", "obstacle_density"}, {"width", "height"}
    )
    width = c.integer(r["width"], "map.random.width", minimum=1)
    height = c.integer(r["height"], "map.random.height", minimum=1)
    density = c.number(r.get("obstacle_density", 0.0), "map.random.obstacle_density", minimum=0.0)
    if density >= 1.0:
        raise c.fail("map.random.obstacle_density", f"must be below 1, got {_fmt(density)}")
    return Grid.random(width, height, density, np.random.default_rng(seed), cell)


def _check_inside(c: _Check, grid: Grid, p: tuple[float, ...], key: str) -> None:
    s = grid.cell_size
    if not (0 <= p[0] < grid.width * s and 0 <= p[1] < grid.height * s):
        raise c.fail(
            key,
            f"({_fmt(p[0])}, {_fmt(p[1])}) lies outside the map "
            f"[0, {_fmt(grid.width * s)}) x [0, {_fmt(grid.height * s)})",
        )


def _parse_drones(c: _Check, value: Any, grid: Grid) -> Drones:
    d = c.mapping(
        value,
        "drones",
        {"radius", "max_speed", "max_accel", "altitude", "starts", "ids"},
        {"starts"},
    )
    radius = c.number(d.get("radius", 0.25), "drones.radius", positive=True)
    speed = c.number(d.get("max_speed", 2.0), "drones.max_speed", positive=True)
    accel = c.number(d.get("max_accel", 3.0), "drones.max_accel", positive=True)
    lo, hi = c.point(d.get("altitude", [2.0, 6.0]), "drones.altitude")
    if lo < 0 or lo >= hi:
        raise c.fail(
            "drones.altitude",
            f"must be [low, high] with 0 <= low < high, got [{_fmt(lo)}, {_fmt(hi)}]",
        )
    starts = c.seq(d["starts"], "drones.starts", min_len=1)
    seen: dict[tuple[int, int], int] = {}
    pts = []
    for n, s in enumerate(starts):
        key = f"drones.starts[{n}]"
        p = c.point(s, key)
        _check_inside(c, grid, p, key)
        cell = grid.cell_of(*p)
        if grid.blocked[cell[1], cell[0]]:
            raise c.fail(key, f"({_fmt(p[0])}, {_fmt(p[1])}) lies in a blocked cell")
        if cell in seen:
            raise c.fail(
                key,
                f"({_fmt(p[0])}, {_fmt(p[1])}) is in the same cell as drones.starts[{seen[cell]}]",
            )
        seen[cell] = n
        pts.append(p)
    if "ids" in d:
        ids = c.seq(d["ids"], "drones.ids", length=len(pts))
        ids = [c.string(x, f"drones.ids[{n}]") for n, x in enumerate(ids)]
        if len(set(ids)) != len(ids):
            raise c.fail("drones.ids", "must be unique")
    else:
        ids = [f"d{n + 1}" for n in range(len(pts))]
    return Drones(
        ids=tuple(ids),
        radius=radius,
        max_speed=speed,
        max_accel=accel,
        altitude=(lo, hi),
        starts=np.array(pts),
    )


def _parse_actors(c: _Check, value: Any, grid: Grid) -> tuple[Actor, ...]:
    items = c.seq(value, "actors", min_len=1)
    actors: list[Actor] = []
    ids: set[str] = set()
    for n, item in enumerate(items):
        key = f"actors[{n}]"
        a = c.mapping(item, key, {"id", "radius", "waypoints"}, {"id", "waypoints"})
        aid = a["id"]
        if not isinstance(aid, str) or not aid:
            raise c.fail(f"{key}.id", f"must be a non-empty string, got {aid!r}")
        if aid in ids:
            raise c.fail(f"{key}.id", f"{aid!r} is not unique")
        ids.add(aid)
        radius = c.number(a.get("radius", 0.3), f"{key}.radius", positive=True)
        wps = c.seq(a["waypoints"], f"{key}.waypoints", min_len=1)
        rows: list[tuple[float, ...]] = []
        for w, wp in enumerate(wps):
            wkey = f"{key}.waypoints[{w}]"
            t, x, y = c.point(wp, wkey, 3)
            if t < 0:
                raise c.fail(wkey, f"time {_fmt(t)} is negative")
            if rows and t <= rows[-1][0]:
                raise c.fail(
                    wkey,
                    f"time {_fmt(t)} is not after the previous waypoint's {_fmt(rows[-1][0])} "
                    "(times must strictly increase)",
                )
            _check_inside(c, grid, (x, y), wkey)
            rows.append((t, x, y))
        actors.append(Actor(id=aid, radius=radius, waypoints=np.array(rows)))
    return tuple(actors)


def _parse_camera(c: _Check, value: Any) -> Camera:
    m = c.mapping(value, "camera", {"fov_deg", "min_range", "max_range"})
    fov = c.number(m.get("fov_deg", 90.0), "camera.fov_deg", positive=True, maximum=360.0)
    lo = c.number(m.get("min_range", 1.0), "camera.min_range", minimum=0.0)
    hi = c.number(m.get("max_range", 8.0), "camera.max_range", positive=True)
    if lo >= hi:
        raise c.fail("camera.min_range", f"{_fmt(lo)} must be below camera.max_range {_fmt(hi)}")
    return Camera(fov_deg=fov, min_range=lo, max_range=hi)


def _parse_lattice(c: _Check, value: Any) -> Lattice:
    m = c.mapping(value, "viewpoints", {"yaw_bins", "tilt_deg", "distances"})
    bins = c.integer(m.get("yaw_bins", 16), "viewpoints.yaw_bins", minimum=1)
    tilts = c.seq(m.get("tilt_deg", list(Lattice().tilt_deg)), "viewpoints.tilt_deg", min_len=1)
    tilts = [
        c.number(t, f"viewpoints.tilt_deg[{n}]", minimum=0.0, maximum=90.0)
        for n, t in enumerate(tilts)
    ]
    dists = c.seq(m.get("distances", list(Lattice().distances)), "viewpoints.distances", min_len=1)
    dists = [c.number(x, f"viewpoints.distances[{n}]", positive=True) for n, x in enumerate(dists)]
    return Lattice(yaw_bins=bins, tilt_deg=tuple(tilts), distances=tuple(dists))


def _parse_time(c: _Check, value: Any) -> TimeSettings:
    m = c.mapping(value, "time", {"dt", "horizon", "replan_every", "duration"})
    dt = c.number(m.get("dt", 0.5), "time.dt", positive=True)
    horizon = c.number(m.get("horizon", 10.0), "time.horizon", positive=True)
    every = c.number(m.get("replan_every", 2.0), "time.replan_every", positive=True)
    duration = c.number(m.get("duration", 30.0), "time.duration", positive=True)
    for key, v in (("time.horizon", horizon), ("time.replan_every", every)):
        if abs(v / dt - round(v / dt)) > 1e-6:
            raise c.fail(
                key,
                f"{_fmt(v)} must be a whole number of time.dt steps ({_fmt(dt)} s) (filmplan rule)",
            )
    if every > horizon + 1e-9:
        raise c.fail(
            "time.replan_every",
            f"{_fmt(every)} must not exceed time.horizon {_fmt(horizon)} (filmplan rule)",
        )
    return TimeSettings(dt=dt, horizon=horizon, replan_every=every, duration=duration)


def _parse_planner(c: _Check, value: Any) -> PlannerSettings:
    keys = {
        "assignment",
        "min_yaw_separation_deg",
        "switch_penalty",
        "quality_weight",
        "cbs_node_limit",
        "cbs_time_limit",
        "trajectory",
        "refine",
        "max_yaw_rate",
    }
    m = c.mapping(value, "planner", keys)
    choices = {
        "assignment": ("ilp", "ring-greedy"),
        "trajectory": ("smooth", "linear"),
        "refine": ("repair", "always", "off"),
    }
    for key, allowed in choices.items():
        got = m.get(key, allowed[0])
        if got not in allowed:
            names = " or ".join(repr(a) for a in allowed)
            raise c.fail(f"planner.{key}", f"must be {names}, got {got!r}")
    method = m.get("assignment", "ilp")
    return PlannerSettings(
        assignment=method,
        min_yaw_separation_deg=c.number(
            m.get("min_yaw_separation_deg", 45.0),
            "planner.min_yaw_separation_deg",
            minimum=0.0,
            maximum=180.0,
        ),
        switch_penalty=c.number(
            m.get("switch_penalty", 3.0), "planner.switch_penalty", minimum=0.0
        ),
        quality_weight=c.number(
            m.get("quality_weight", 10.0), "planner.quality_weight", minimum=0.0
        ),
        cbs_node_limit=c.integer(
            m.get("cbs_node_limit", 2000), "planner.cbs_node_limit", minimum=1
        ),
        cbs_time_limit=c.number(
            m.get("cbs_time_limit", 20.0), "planner.cbs_time_limit", positive=True
        ),
        trajectory=m.get("trajectory", "smooth"),
        refine=m.get("refine", "repair"),
        max_yaw_rate=c.number(m.get("max_yaw_rate", 3.0), "planner.max_yaw_rate", positive=True),
    )


def scene_to_dict(scene: Scene) -> dict:
    """The scene as a `filmplan.scene/1` mapping (the map written as ``rows``).

    ``parse_scene(scene_to_dict(s))`` gives back an equal scene.
    """
    p = scene.planner
    return {
        "format": FORMAT,
        "name": scene.name,
        "seed": scene.seed,
        "map": {"cell_size": scene.grid.cell_size, "rows": list(scene.grid.to_rows())},
        "drones": {
            "ids": list(scene.drones.ids),
            "radius": scene.drones.radius,
            "max_speed": scene.drones.max_speed,
            "max_accel": scene.drones.max_accel,
            "altitude": list(scene.drones.altitude),
            "starts": scene.drones.starts.tolist(),
        },
        "actors": [
            {"id": a.id, "radius": a.radius, "waypoints": a.waypoints.tolist()}
            for a in scene.actors
        ],
        "camera": {
            "fov_deg": scene.camera.fov_deg,
            "min_range": scene.camera.min_range,
            "max_range": scene.camera.max_range,
        },
        "viewpoints": {
            "yaw_bins": scene.lattice.yaw_bins,
            "tilt_deg": list(scene.lattice.tilt_deg),
            "distances": list(scene.lattice.distances),
        },
        "time": {
            "dt": scene.time.dt,
            "horizon": scene.time.horizon,
            "replan_every": scene.time.replan_every,
            "duration": scene.time.duration,
        },
        "planner": {
            "assignment": p.assignment,
            "min_yaw_separation_deg": p.min_yaw_separation_deg,
            "switch_penalty": p.switch_penalty,
            "quality_weight": p.quality_weight,
            "cbs_node_limit": p.cbs_node_limit,
            "cbs_time_limit": p.cbs_time_limit,
            "trajectory": p.trajectory,
            "refine": p.refine,
            "max_yaw_rate": p.max_yaw_rate,
        },
    }
