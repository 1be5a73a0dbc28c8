"""Scenes: the ``filmplan.scene/1`` input format, loaded and checked before any planning.

Every rule of ``docs/formats/scene.md`` (and each documented filmplan extension, see
``docs/scene-extensions.md``) is checked here, up front. A broken rule raises
:class:`~filmplan.errors.SceneError` with one line naming the file, the key and the rule,
e.g. ``scene.yaml: drones.starts[2] (3.5, 7.5) lies in a blocked cell``.
"""

from __future__ import annotations

import math
import os
import re
import reprlib
from collections.abc import Mapping, Set
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from filmplan.errors import SceneError
from filmplan.grid import Grid
from filmplan.limits import Limits, check_limits, estimate_map, estimate_scene

__all__ = [
    "FORMAT",
    "Camera",
    "Lattice",
    "TimeSettings",
    "Drones",
    "Actor",
    "PlannerSettings",
    "Limits",
    "Scene",
    "MAX_FILE_BYTES",
    "MAX_DEPTH",
    "MAX_NODES",
    "MAX_STEPS",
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
#: Largest scene (or batch config) file read [bytes], 8 MiB: a larger map belongs in a
#: MovingAI ``map.file`` (PyYAML reads map rows at about 1.5 MB/s, numbers at about
#: 100,000 nodes/s, so reading is bounded at seconds).
MAX_FILE_BYTES = 8 * 2**20
#: Deepest nesting a YAML document may use, in levels below its root (a scene needs 4:
#: ``actors[0].waypoints[0][0]``); deeper documents are refused before they are read on.
MAX_DEPTH = 16
#: Most YAML nodes a document may hold, counted with every alias expanded: bounds the
#: work of reading it and refuses alias bombs ("billion laughs") before any expansion.
MAX_NODES = 500_000
#: Most steps of ``time.dt`` a shot or a horizon may have (far beyond any limit of
#: ``docs/limits.md``: it keeps step counts exact integers).
MAX_STEPS = 10**12
#: Longest integer literal read [characters]: PyYAML's base-60 integers (``1:30:00``)
#: cost quadratic time in their length.
_MAX_INT_CHARS = 100


def _frozen(a: Any, dtype: Any = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


#: Rounding [rad] of the bearings allowed at the edge of a camera's field of view (the one
#: tolerance of the coverage rule, for the metrics and the planner alike).
FOV_TOLERANCE = 1e-9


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
        ``"smooth"`` (OSQP splines, certified by FCL; see :mod:`filmplan.smooth`) or
        ``"linear"`` (straight flight between cell centres, the paper's model: not
        dynamically feasible, kept for comparison).
    refine : str
        When the casadi/Ipopt refinement runs: ``"off"`` (never: the default, for
        measured latency, ``docs/trajectories.md``), ``"repair"`` (only for a drone every
        QP attempt of which fails) or ``"always"`` (first, for every drone).
    max_yaw_rate : float
        Bound on the camera's yaw rate [rad/s].
    yaw : str
        Where a camera looks (smooth flight): ``"needed"`` (at each moment at the actor
        that most needs it among those it can film, its own first; see
        :mod:`filmplan.smooth.aim`) or ``"assigned"`` (always at its own actor).
    view_cost : str
        What a viewpoint costs a drone in the integer program: ``"window"`` (the steps of
        the horizon it would not film the actor from it, :func:`filmplan.assign.missed_steps`;
        the quality then scored over every step of the horizon), ``"intercept"`` (the
        steps until it can be on the viewpoint as it moves with its actor,
        :func:`filmplan.assign.intercept_steps`) or ``"distance"`` (the steps to the
        viewpoint's cell at planning time, the paper's cost).
    frame : str
        How a camera frames its actor (smooth flight): ``"group"`` (turned by up to
        35 deg off the actor to hold first the most other actors nobody films there, then
        as ``"clear"``; :func:`filmplan.smooth.aim.clear_frame`), ``"clear"`` (turned by
        up to 20 deg to keep other drones out of the shot) or ``"centred"`` (the actor in
        the middle).
    reaim : str
        With ``yaw: "needed"``: ``"flown"`` (once every drone has its flight, each
        camera's yaw is chosen again on the positions it will fly, against what every
        other camera films, and kept where together they film more;
        :meth:`filmplan.smooth.stage.FlightStage._reaim`) or ``"planned"`` (the yaw as
        chosen while each flight was planned, against the drones planned before it).
    approach : str
        How an assigned drone reaches its viewpoint: ``"film"`` (its goal track starts at
        the drone and is the walk to the viewpoint's track that films its actor at the
        most steps; :func:`filmplan.approach.approach_tracks`), ``"share"`` (as ``film``,
        and where it cannot film its actor the walk counts the actors no other drone
        films, falling behind its way for them where it pays: ``share_lag``) or
        ``"direct"`` (the goal track is the viewpoint's track, reached by the shortest
        route).
    share_lag : int
        With ``approach: "share"``, the steps by which a drone's second walk may end
        farther from its viewpoint's track than the nearest it can be, each step behind
        costing a quarter of a step that films nothing (0: it may not;
        :func:`filmplan.approach.approach_track`).
    share_value : float
        With ``approach: "share"``, what a step of a drone's second walk filming an
        actor no other drone films is worth, as a share of a step filming its own
        actor (0 to 1; 0.5 is stop 34's walk).
    """

    assignment: str = "ilp"
    min_yaw_separation_deg: float = 45.0
    switch_penalty: float = 3.0
    quality_weight: float = 10.0
    cbs_node_limit: int = 2000
    cbs_time_limit: float = 20.0
    trajectory: str = "smooth"
    refine: str = "off"
    max_yaw_rate: float = 3.0
    yaw: str = "needed"
    view_cost: str = "intercept"
    frame: str = "group"
    reaim: str = "flown"
    approach: str = "share"
    share_lag: int = 8
    share_value: float = 0.75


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
    limits : Limits
        The resource limits the scene was checked against at load (``planner.limits``,
        see ``docs/limits.md``); defaults when the scene gives none.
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
    limits: Limits = Limits()
    source: str = "<scene>"


# --------------------------------------------------------------------------- checking
class Checker:
    """Reads one scene mapping, raising a one-line SceneError at the first broken rule."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, rule: str) -> SceneError:
        return SceneError(f"{self.source}: {key} {rule}")

    def mapping(
        self, value: Any, key: str, allowed: set[str], required: Set[str] = frozenset()
    ) -> dict:
        if not isinstance(value, Mapping):
            raise self.fail(key or "scene", f"must be a mapping, got {type_name(value)}")
        for k in value:
            if k not in allowed:
                where = f"{key}.{_key_text(k)}" if key else _key_text(k)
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
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a finite number, got {_show(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range
            raise self.fail(key, f"must be a finite number, got {_show(value)}") from None
        if not math.isfinite(value):
            raise self.fail(key, f"must be a finite number, got {_show(value)}")
        if positive and value <= 0:
            raise self.fail(key, f"must be positive, got {fmt(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be at least {fmt(minimum)}, got {fmt(value)}")
        if maximum is not None and value > maximum:
            raise self.fail(key, f"must be at most {fmt(maximum)}, got {fmt(value)}")
        return value

    def integer(self, value: Any, key: str, *, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {_show(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be at least {minimum}, got {_show(value)}")
        return int(value)

    def seq(self, value: Any, key: str, *, min_len: int = 0, length: int | None = None) -> list:
        if not isinstance(value, (list, tuple)):
            raise self.fail(key, f"must be a list, got {type_name(value)}")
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
            raise self.fail(key, f"must be a non-empty string, got {_show(value)}")
        return value


def type_name(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__


def fmt(x: float) -> str:
    return f"{x:g}"


class _Short(reprlib.Repr):
    """``repr`` cut short, for values quoted in one-line messages."""

    def __init__(self) -> None:
        super().__init__()
        self.maxstring = self.maxother = 60
        self.maxlist = self.maxtuple = self.maxdict = self.maxset = self.maxfrozenset = 6
        self.maxlevel = 3

    def repr_int(self, x: int, level: int) -> str:
        # repr() itself refuses integers of more than 4300 digits.
        return repr(x) if x.bit_length() <= 200 else f"<an integer of {x.bit_length()} bits>"


_SHORT = _Short()
_PLAIN_KEY = re.compile(r"[A-Za-z0-9_-]{1,60}")


def _show(value: Any) -> str:
    """A short one-line ``repr`` of ``value`` for error messages."""
    return _SHORT.repr(value)


def _key_text(key: Any) -> str:
    """A mapping key as written in a message: plain names as they are, others quoted."""
    return key if isinstance(key, str) and _PLAIN_KEY.fullmatch(key) else _show(key)


def load_scene(path: str | Path, *, limits: Mapping[str, float | None] | None = None) -> Scene:
    """Load and check a scene file.

    Parameters
    ----------
    path : str or Path
        The YAML scene file (UTF-8, at most :data:`MAX_FILE_BYTES`); a MovingAI
        ``map.file`` is read relative to its folder and must lie inside it.
    limits : mapping, optional
        Overrides of the scene's ``planner.limits``, field by field (see
        :class:`~filmplan.limits.Limits`), e.g. ``{"max_memory_gb": 32}``; a value of
        None lifts that limit.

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
    return parse_scene(data, source=str(path), base_dir=path.parent, limits=limits)


def read_yaml(path: Path, kind: str) -> tuple[Any, str]:
    """The parsed YAML document in ``path`` and its text.

    A ``kind`` file (``scene``, ``config``) that cannot be read, is larger than
    :data:`MAX_FILE_BYTES`, is not UTF-8 (or UTF-16 with a byte-order mark), is not valid
    YAML, gives a key twice in one mapping, nests deeper than :data:`MAX_DEPTH` or holds
    more than :data:`MAX_NODES` nodes with its aliases expanded is a one-line SceneError
    naming the file, the key (or line) and the rule.
    """
    source = str(path)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise SceneError(f"{source}: cannot read {kind} file ({exc.strerror or exc})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise SceneError(
            f"{source}: file is larger than {MAX_FILE_BYTES // 2**20} MiB, the most filmplan "
            f"reads as a {kind} file (filmplan rule; a large map belongs in a MovingAI map.file)"
        )
    text = _decode(raw, source)
    return yaml_document(text, source), text


def _decode(raw: bytes, source: str) -> str:
    """``raw`` as text: UTF-16 with its byte-order mark, else UTF-8 (YAML's encodings)."""
    encoding = "utf-16" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else "utf-8"
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise SceneError(
            f"{source}: line {line} is not {encoding.upper()} text (byte {exc.start} is "
            f"0x{raw[exc.start]:02x}; filmplan reads YAML files as UTF-8)"
        ) from None


def yaml_document(text: str, source: str = "<scene>") -> Any:
    r"""The one YAML document in ``text``, read with filmplan's load rules.

    PyYAML's safe loader, plus: a key given twice in one mapping is refused (PyYAML
    would keep the last one silently), and so are documents nested deeper than
    :data:`MAX_DEPTH`, holding more than :data:`MAX_NODES` nodes with every alias
    expanded (checked as they are read, so an alias bomb is refused before it is
    expanded), recursive aliases and integer literals over 100 characters.

    Parameters
    ----------
    text : str
        The YAML text.
    source : str
        Name used in error messages.

    Raises
    ------
    SceneError
        One line: ``<source>: <key or line> <rule>``.

    Examples
    --------
    >>> yaml_document("a: 1\nb: [2, 3]")
    {'a': 1, 'b': [2, 3]}
    >>> yaml_document("a: 1\na: 2", "s.yaml")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    filmplan.errors.SceneError: s.yaml: a is given twice (lines 1 and 2): YAML would keep...
    """
    loader = None
    try:
        loader = _SceneLoader(text)  # checks the characters already
        return loader.get_single_data()
    except _Refused as exc:
        raise SceneError(f"{source}: {exc.key} {exc.rule}") from None
    except yaml.reader.ReaderError as exc:
        line = text[: exc.position].count("\n") + 1
        raise SceneError(
            f"{source}: line {line} holds character #x{exc.character:04x}, which YAML does "
            f"not allow ({exc.reason})"
        ) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        problem = " ".join(str(exc.problem or "not valid YAML").split())
        if mark is None:
            raise SceneError(f"{source}: scene is not valid YAML ({problem})") from None
        raise SceneError(f"{source}: line {mark.line + 1} {problem}") from None
    except yaml.YAMLError as exc:
        why = " ".join(str(exc).split())[:100]
        raise SceneError(f"{source}: scene is not valid YAML ({why})") from None
    finally:
        if loader is not None:
            loader.dispose()


_MERGE_TAG = "tag:yaml.org,2002:merge"


class _Refused(yaml.YAMLError):
    """A load rule broken while reading YAML; ``key`` and ``rule`` make the message."""

    def __init__(self, key: str, rule: str) -> None:
        super().__init__(f"{key} {rule}")
        self.key, self.rule = key or "scene", rule


class _SceneLoader(yaml.SafeLoader):
    """PyYAML's safe loader with filmplan's load rules (see :func:`yaml_document`).

    Composition is watched node by node: each node's path (``drones.starts[2]``) is
    recorded for messages, the nesting depth and the count of nodes read are bounded, and
    the size of every collection with its aliases expanded is added up from its children
    as soon as it is complete (shared nodes are counted each time they are used, but
    never walked again), so a bomb is refused at the first collection that is too big.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._stack: list[str] = []
        self._read = 0
        self._sizes: dict[int, int] = {}
        self._paths: dict[int, str] = {}

    def _child_path(self, index: Any) -> str:
        if not self._stack:
            return ""
        base = self._stack[-1]
        if isinstance(index, int):
            return f"{base}[{index}]"
        if isinstance(index, yaml.ScalarNode):
            key = _key_text(index.value)
            return f"{base}.{key}" if base else key
        return base  # a key, or the value of a key that is itself a collection

    def compose_node(self, parent: Any, index: Any) -> Any:
        path = self._child_path(index)
        line = self.peek_event().start_mark.line + 1
        self._read += 1
        if self._read > MAX_NODES:
            raise _Refused(
                path,
                f"(line {line}) makes the document longer than {MAX_NODES} YAML nodes "
                "(filmplan rule)",
            )
        if self.check_event(yaml.AliasEvent):
            node = super().compose_node(parent, index)
            if id(node) not in self._sizes:
                raise _Refused(
                    path,
                    f"(line {line}) is an alias of a collection that contains it "
                    "(filmplan rule: no recursive aliases)",
                )
            return node
        if len(self._stack) > MAX_DEPTH:
            raise _Refused(
                path, f"(line {line}) is nested deeper than {MAX_DEPTH} levels (filmplan rule)"
            )
        self._stack.append(path)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._stack.pop()
        if isinstance(node, yaml.SequenceNode):
            size = 1 + sum(self._sizes[id(c)] for c in node.value)
        elif isinstance(node, yaml.MappingNode):
            size = 1 + sum(self._sizes[id(k)] + self._sizes[id(v)] for k, v in node.value)
        else:
            size = 1
        if size > MAX_NODES:
            raise _Refused(
                path,
                f"(line {line}) expands to {size} YAML nodes with its aliases, more than "
                f"{MAX_NODES} (filmplan rule against alias bombs)",
            )
        self._sizes[id(node)] = size
        self._paths[id(node)] = path
        return node

    def construct_object(self, node: Any, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except yaml.YAMLError:
            raise
        except Exception as exc:  # a scalar PyYAML cannot convert (e.g. 2001-13-45)
            kind = str(node.tag).rsplit(":", 1)[-1]
            why = " ".join(str(exc).split())[:100]
            raise _Refused(
                self._paths.get(id(node), ""),
                f"(line {node.start_mark.line + 1}) {_show(node.value)} cannot be read as "
                f"{kind} ({why})",
            ) from None

    def construct_yaml_int(self, node: Any) -> Any:
        if isinstance(node.value, str) and len(node.value) > _MAX_INT_CHARS:
            raise _Refused(
                self._paths.get(id(node), ""),
                f"(line {node.start_mark.line + 1}) is an integer literal of "
                f"{len(node.value)} characters, more than {_MAX_INT_CHARS} (filmplan rule)",
            )
        return super().construct_yaml_int(node)

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue  # keys merged in with << may be overridden; that is their use
                key = self.construct_object(key_node)
                line = key_node.start_mark.line + 1
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: PyYAML refuses it below
                    continue
                if first is not None:
                    where = self._paths.get(id(node), "")
                    name = f"{where}.{_key_text(key)}" if where else _key_text(key)
                    lines = f"lines {first} and {line}" if first != line else f"line {line}"
                    raise _Refused(
                        name,
                        f"is given twice ({lines}): YAML would keep only the last, so a "
                        "typo would go unseen (filmplan rule: each key once per mapping)",
                    )
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


_SceneLoader.add_constructor("tag:yaml.org,2002:int", _SceneLoader.construct_yaml_int)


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


def parse_scene(
    data: Any,
    *,
    source: str = "<scene>",
    base_dir: str | Path | None = None,
    limits: Mapping[str, float | None] | None = None,
) -> Scene:
    """Check a scene given as a mapping (e.g. parsed YAML) and build the :class:`Scene`.

    Parameters
    ----------
    data : mapping
        The scene document.
    source : str
        Name used in error messages.
    base_dir : str or Path, optional
        Folder that ``map.file`` is relative to, and must lie inside (default: the working
        directory).
    limits : mapping, optional
        Overrides of the scene's ``planner.limits``, field by field (see
        :class:`~filmplan.limits.Limits`); a value of None lifts that limit.

    Raises
    ------
    SceneError
        At the first broken rule, naming ``source``, the key and the rule; also when the
        estimated planning time or peak memory is above the limits (``docs/limits.md``).
    """
    c = Checker(source)
    d = c.mapping(data, "", _TOP, {"format", "name", "drones", "actors"})
    if d["format"] != FORMAT:
        raise c.fail("format", f"must be {FORMAT!r}, got {_show(d['format'])}")
    name = d["name"]
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise c.fail("name", f"must match [a-z0-9._-]+, got {_show(name)}")
    seed = c.integer(d.get("seed", 0), "seed", minimum=0)
    # The planner (with its limits) first: the map's size is checked before it is built.
    planner = parse_planner(c, d.get("planner", {}))
    scene_limits = _parse_limits(c, d.get("planner", {}))
    active = _override(c, scene_limits, limits)
    grid = _parse_map(c, d.get("map", {}), seed, base_dir, active)
    drones = _parse_drones(c, d["drones"], grid)
    actors = _parse_actors(c, d["actors"], grid)
    camera = _parse_camera(c, d.get("camera", {}))
    lattice = _parse_lattice(c, d.get("viewpoints", {}))
    time = parse_time(c, d.get("time", {}))
    if grid.cell_size / time.dt > drones.max_speed * (1 + 1e-9):
        raise c.fail(
            "time.dt",
            f"too short: one cell ({fmt(grid.cell_size)} m) per step of {fmt(time.dt)} s needs "
            f"{fmt(grid.cell_size / time.dt)} m/s, above drones.max_speed "
            f"{fmt(drones.max_speed)} "
            "(rule: map.cell_size / time.dt <= drones.max_speed)",
        )
    if drones.radius > MAX_RADIUS_FRACTION * grid.cell_size:
        raise c.fail(
            "drones.radius",
            f"{fmt(drones.radius)} is above {MAX_RADIUS_FRACTION:.4f} x map.cell_size "
            f"({fmt(MAX_RADIUS_FRACTION * grid.cell_size)} m), the largest radius grid routes "
            "keep collision-free (filmplan rule)",
        )
    scene = Scene(
        name=name,
        seed=seed,
        grid=grid,
        drones=drones,
        actors=actors,
        camera=camera,
        lattice=lattice,
        time=time,
        planner=planner,
        limits=scene_limits,
        source=source,
    )
    if active.max_time_s is not None and planner.cbs_time_limit > active.max_time_s:
        raise c.fail(
            "planner.cbs_time_limit",
            f"{fmt(planner.cbs_time_limit)} s is above planner.limits.max_time_s "
            f"{fmt(active.max_time_s)} s: one route search could outlast the whole budget "
            "(filmplan rule; see docs/limits.md)",
        )
    broken = check_limits(estimate_scene(scene), active)
    if broken is not None:
        raise c.fail(*broken)
    _check_clear_of_actors(c, drones, actors)
    return scene


def _parse_limits(c: Checker, planner: Any) -> Limits:
    """``planner.limits``: a mapping of :class:`Limits` fields (None lifts one), or false."""
    value = planner.get("limits", {}) if isinstance(planner, Mapping) else {}
    if value is False:
        return Limits(max_memory_gb=None, max_time_s=None)
    names = {f.name for f in fields(Limits)}
    m = c.mapping(value, "planner.limits", names)
    given = {
        k: None if v is None else c.number(v, f"planner.limits.{k}", positive=True)
        for k, v in sorted(m.items())
    }
    return replace(Limits(), **given)


def _override(c: Checker, limits: Limits, overrides: Mapping[str, float | None] | None) -> Limits:
    """``limits`` with the caller's overrides (e.g. the command line's) applied."""
    if not overrides:
        return limits
    names = {f.name for f in fields(Limits)}
    for k, v in overrides.items():
        if k not in names:
            raise SceneError(f"unknown limit {k!r}; known: {', '.join(sorted(names))}")
        if v is not None and not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v)):
            raise SceneError(f"limit {k} must be a positive number or None, got {v!r}")
    return replace(limits, **overrides)


def _check_clear_of_actors(c: Checker, drones: Drones, actors: tuple[Actor, ...]) -> None:
    """No drone starts inside an actor (discs touching at t = 0): a plan cannot start in a
    collision."""
    first: tuple[int, int, float] | None = None  # (drone, actor, gap)
    for k, a in enumerate(actors):
        gap = np.hypot(*(drones.starts - a.position(0.0)).T)
        hit = np.flatnonzero(gap < drones.radius + a.radius)
        if hit.size and (first is None or hit[0] < first[0]):
            first = (int(hit[0]), k, float(gap[hit[0]]))
    if first is None:
        return
    d, k, gap = first
    x, y = drones.starts[d]
    raise c.fail(
        f"drones.starts[{d}]",
        f"({fmt(x)}, {fmt(y)}) is {gap:.3g} m from actor {_show(actors[k].id)} "
        f"(actors[{k}]) at t = 0, closer than drones.radius + actors[{k}].radius = "
        f"{fmt(drones.radius + actors[k].radius)} m: a plan cannot start in a collision "
        "(filmplan rule)",
    )


def _parse_map(
    c: Checker, value: Any, seed: int, base_dir: str | Path | None, limits: Limits
) -> Grid:
    m = c.mapping(value, "map", {"cell_size", "rows", "file", "random"})
    cell = c.number(m.get("cell_size", 1.0), "map.cell_size", positive=True)
    sources = [k for k in ("rows", "file", "random") if k in m]
    if len(sources) != 1:
        raise c.fail("map", f"must have exactly one of rows, file, random (got {len(sources)})")
    if "rows" in m:
        rows = c.seq(m["rows"], "map.rows", min_len=1)
        for n, r in enumerate(rows):
            if not isinstance(r, str) or not r:
                raise c.fail(f"map.rows[{n}]", f"must be a non-empty string, got {_show(r)}")
            if len(r) != len(rows[0]):
                raise c.fail(
                    f"map.rows[{n}]", f"has length {len(r)}, not {len(rows[0])} like map.rows[0]"
                )
            bad = sorted(set(r) - {".", "G", "S", "@", "T", "O", "W"})
            if bad:
                raise c.fail(
                    f"map.rows[{n}]", f"uses unknown symbol {bad[0]!r} (known: . G S @ T O W)"
                )
        _check_map_size(c, "map.rows", len(rows[0]), len(rows), limits)
        return Grid.from_rows(rows, cell)
    if "file" in m:
        path = _map_file(c, m["file"], base_dir)
        try:
            width, height = Grid.movingai_size(path)
            _check_map_size(c, "map.file", width, height, limits)
            return Grid.from_movingai(path, cell, max_cells=None)
        except SceneError as exc:
            raise c.fail("map.file", f"is not a valid MovingAI map: {exc}") from None
    r = c.mapping(
        m["random"], "map.random", {"width", "height", "obstacle_density"}, {"width", "height"}
    )
    width = c.integer(r["width"], "map.random.width", minimum=1)
    height = c.integer(r["height"], "map.random.height", minimum=1)
    density = c.number(r.get("obstacle_density", 0.0), "map.random.obstacle_density", minimum=0.0)
    if density >= 1.0:
        raise c.fail("map.random.obstacle_density", f"must be below 1, got {fmt(density)}")
    _check_map_size(c, "map.random", width, height, limits)
    return Grid.random(width, height, density, np.random.default_rng(seed), cell)


def _check_map_size(c: Checker, key: str, width: int, height: int, limits: Limits) -> None:
    """Refuse a map whose grid alone is above the limits, before it is built."""
    broken = check_limits(estimate_map(width, height), limits, what=f"{key} ({width} x {height})")
    if broken is not None:
        raise c.fail(*broken)


def _map_file(c: Checker, value: Any, base_dir: str | Path | None) -> Path:
    """The ``map.file`` path: relative, inside the scene's folder, a regular file."""
    f = c.string(value, "map.file")
    shown = _show(f)
    if "\0" in f:
        raise c.fail("map.file", f"{shown} holds a NUL character")
    base = Path(base_dir) if base_dir is not None else Path(".")
    norm = os.path.normpath(f)
    if os.path.isabs(f) or norm == os.pardir or norm.startswith(os.pardir + os.sep):
        raise c.fail(
            "map.file",
            f"{shown} lies outside the scene's folder {_show(str(base))} (filmplan rule: a "
            "scene reads only files in its own folder and below, by relative paths)",
        )
    path = base / norm
    if path.is_dir():
        raise c.fail("map.file", f"{shown} is a folder, not a MovingAI .map file ({path})")
    if not path.exists():
        raise c.fail("map.file", f"{shown} not found (looked for {_show(str(path))})")
    if not path.is_file():
        raise c.fail("map.file", f"{shown} is not a regular file ({_show(str(path))})")
    return path


def _check_inside(c: Checker, grid: Grid, p: tuple[float, ...], key: str) -> None:
    s = grid.cell_size
    if not (0 <= p[0] < grid.width * s and 0 <= p[1] < grid.height * s):
        raise c.fail(
            key,
            f"({fmt(p[0])}, {fmt(p[1])}) lies outside the map "
            f"[0, {fmt(grid.width * s)}) x [0, {fmt(grid.height * s)})",
        )


def _parse_drones(c: Checker, value: Any, grid: Grid) -> Drones:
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
            f"must be [low, high] with 0 <= low < high, got [{fmt(lo)}, {fmt(hi)}]",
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
            raise c.fail(key, f"({fmt(p[0])}, {fmt(p[1])}) lies in a blocked cell")
        if cell in seen:
            raise c.fail(
                key,
                f"({fmt(p[0])}, {fmt(p[1])}) is in the same cell as drones.starts[{seen[cell]}]",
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


def _parse_actors(c: Checker, value: Any, grid: Grid) -> tuple[Actor, ...]:
    items = c.seq(value, "actors", min_len=1)
    actors: list[Actor] = []
    ids: set[str] = set()
    for n, item in enumerate(items):
        key = f"actors[{n}]"
        a = c.mapping(item, key, {"id", "radius", "waypoints"}, {"id", "waypoints"})
        aid = a["id"]
        if not isinstance(aid, str) or not aid:
            raise c.fail(f"{key}.id", f"must be a non-empty string, got {_show(aid)}")
        if aid in ids:
            raise c.fail(f"{key}.id", f"{_show(aid)} is not unique")
        ids.add(aid)
        radius = c.number(a.get("radius", 0.3), f"{key}.radius", positive=True)
        wps = c.seq(a["waypoints"], f"{key}.waypoints", min_len=1)
        rows: list[tuple[float, ...]] = []
        for w, wp in enumerate(wps):
            wkey = f"{key}.waypoints[{w}]"
            t, x, y = c.point(wp, wkey, 3)
            if t < 0:
                raise c.fail(wkey, f"time {fmt(t)} is negative")
            if rows and t <= rows[-1][0]:
                raise c.fail(
                    wkey,
                    f"time {fmt(t)} is not after the previous waypoint's {fmt(rows[-1][0])} "
                    "(times must strictly increase)",
                )
            _check_inside(c, grid, (x, y), wkey)
            rows.append((t, x, y))
        actors.append(Actor(id=aid, radius=radius, waypoints=np.array(rows)))
    return tuple(actors)


def _parse_camera(c: Checker, value: Any) -> Camera:
    m = c.mapping(value, "camera", {"fov_deg", "min_range", "max_range"})
    fov = c.number(m.get("fov_deg", 90.0), "camera.fov_deg", positive=True, maximum=360.0)
    lo = c.number(m.get("min_range", 1.0), "camera.min_range", minimum=0.0)
    hi = c.number(m.get("max_range", 8.0), "camera.max_range", positive=True)
    if lo >= hi:
        raise c.fail(
            "camera.min_range",
            f"{fmt(lo)} must be below camera.max_range {fmt(hi)}",
        )
    return Camera(fov_deg=fov, min_range=lo, max_range=hi)


def _parse_lattice(c: Checker, value: Any) -> Lattice:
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


def parse_time(c: Checker, value: Any) -> TimeSettings:
    m = c.mapping(value, "time", {"dt", "horizon", "replan_every", "duration"})
    dt = c.number(m.get("dt", 0.5), "time.dt", positive=True)
    horizon = c.number(m.get("horizon", 10.0), "time.horizon", positive=True)
    every = c.number(m.get("replan_every", 2.0), "time.replan_every", positive=True)
    duration = c.number(m.get("duration", 30.0), "time.duration", positive=True)
    for key, v in (("time.duration", duration), ("time.horizon", horizon)):
        if v / dt > MAX_STEPS:
            raise c.fail(
                key,
                f"{fmt(v)} is {v / dt:.3g} steps of time.dt ({fmt(dt)} s), more than "
                f"{MAX_STEPS:.0e} (filmplan rule)",
            )
    for key, v in (("time.horizon", horizon), ("time.replan_every", every)):
        if abs(v / dt - round(v / dt)) > 1e-6:
            raise c.fail(
                key,
                f"{fmt(v)} must be a whole number of time.dt steps ({fmt(dt)} s) (filmplan rule)",
            )
        if round(v / dt) < 1:
            raise c.fail(
                key,
                f"{fmt(v)} must be at least one time.dt step ({fmt(dt)} s) (filmplan rule)",
            )
    if every > horizon + 1e-9:
        raise c.fail(
            "time.replan_every",
            f"{fmt(every)} must not exceed time.horizon {fmt(horizon)} (filmplan rule)",
        )
    return TimeSettings(dt=dt, horizon=horizon, replan_every=every, duration=duration)


def parse_planner(c: Checker, value: Any) -> PlannerSettings:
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
        "yaw",
        "view_cost",
        "frame",
        "reaim",
        "approach",
        "share_lag",
        "share_value",
        "limits",  # read by _parse_limits
    }
    m = c.mapping(value, "planner", keys)
    choices = {
        "assignment": ("ilp", "ring-greedy"),
        "trajectory": ("smooth", "linear"),
        "refine": ("repair", "always", "off"),
        "yaw": ("needed", "assigned"),
        "view_cost": ("window", "intercept", "distance"),
        "frame": ("group", "clear", "centred"),
        "reaim": ("flown", "planned"),
        "approach": ("share", "film", "direct"),
    }
    default = PlannerSettings()
    for key, allowed in choices.items():
        got = m.get(key, getattr(default, key))
        if got not in allowed:
            names = " or ".join(repr(a) for a in allowed)
            raise c.fail(f"planner.{key}", f"must be {names}, got {_show(got)}")
    method = m.get("assignment", default.assignment)
    return PlannerSettings(
        assignment=method,
        min_yaw_separation_deg=c.number(
            m.get("min_yaw_separation_deg", default.min_yaw_separation_deg),
            "planner.min_yaw_separation_deg",
            minimum=0.0,
            maximum=180.0,
        ),
        switch_penalty=c.number(
            m.get("switch_penalty", default.switch_penalty), "planner.switch_penalty", minimum=0.0
        ),
        quality_weight=c.number(
            m.get("quality_weight", default.quality_weight), "planner.quality_weight", minimum=0.0
        ),
        cbs_node_limit=c.integer(
            m.get("cbs_node_limit", default.cbs_node_limit), "planner.cbs_node_limit", minimum=1
        ),
        cbs_time_limit=c.number(
            m.get("cbs_time_limit", default.cbs_time_limit), "planner.cbs_time_limit", positive=True
        ),
        trajectory=m.get("trajectory", default.trajectory),
        refine=m.get("refine", default.refine),
        max_yaw_rate=c.number(
            m.get("max_yaw_rate", default.max_yaw_rate), "planner.max_yaw_rate", positive=True
        ),
        yaw=m.get("yaw", default.yaw),
        view_cost=m.get("view_cost", default.view_cost),
        frame=m.get("frame", default.frame),
        reaim=m.get("reaim", default.reaim),
        approach=m.get("approach", default.approach),
        share_lag=c.integer(m.get("share_lag", default.share_lag), "planner.share_lag", minimum=0),
        share_value=c.number(
            m.get("share_value", default.share_value),
            "planner.share_value",
            minimum=0.0,
            maximum=1.0,
        ),
    )


def scene_to_dict(scene: Scene) -> dict:
    """The scene as a ``filmplan.scene/1`` mapping (the map written as ``rows``).

    ``parse_scene(scene_to_dict(s))`` gives back an equal scene. ``planner.limits`` is
    written only when the scene's limits are not the defaults.
    """
    p = scene.planner
    doc: dict[str, Any] = {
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
            "yaw": p.yaw,
            "view_cost": p.view_cost,
            "frame": p.frame,
            "reaim": p.reaim,
            "approach": p.approach,
            "share_lag": p.share_lag,
            "share_value": p.share_value,
        },
    }
    if scene.limits != Limits():
        doc["planner"]["limits"] = {f.name: getattr(scene.limits, f.name) for f in fields(Limits)}
    return doc
