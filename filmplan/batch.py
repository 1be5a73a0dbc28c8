"""Batch experiments: a YAML grid of random scenes x methods x seeds, run in parallel and
stored losslessly and resumably.

A config (``docs/batch.md``) names scenario parameters (the arguments of
:func:`~filmplan.generate.random_scene`), seeds and methods (planner and time settings).
Every run is one ``plan(random_scene(...))``; its row -- the run's parameters, status
and every metric of :attr:`Plan.metrics <filmplan.pipeline.Plan.metrics>`, flattened -- is
appended to ``OUT/runs.jsonl`` as soon as it finishes, with one ``os.write`` on an
``O_APPEND`` descriptor and an ``fsync``. A batch killed at any moment loses at most the
runs in flight; started again it drops a torn last line, skips the runs already stored
(by ``run_id``, a hash of what the run is) and does the rest.

Runs go to local worker processes (:class:`concurrent.futures.ProcessPoolExecutor`) or to
a Dask distributed cluster; only the parent process writes the store.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import multiprocessing
import os
import sys
import threading
import time as _time
from collections.abc import Iterable, Mapping
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, fields
from itertools import product
from pathlib import Path
from typing import Any

from filmplan import __version__
from filmplan.atomic import write_text_atomic
from filmplan.errors import BackendError, FilmplanError, SceneError
from filmplan.scene import (
    Checker,
    PlannerSettings,
    Scene,
    TimeSettings,
    fmt,
    parse_planner,
    parse_time,
    read_yaml,
    type_name,
)

try:  # POSIX only; elsewhere two batches on one folder are not kept apart
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "SCHEMA",
    "SCENARIO_KEYS",
    "ROUTE_STATUSES",
    "Scenario",
    "Method",
    "Run",
    "BatchConfig",
    "BatchResult",
    "load_config",
    "parse_config",
    "run_id",
    "run_scene",
    "execute",
    "flatten",
    "read_rows",
    "RunStore",
    "run_batch",
]

log = logging.getLogger(__name__)

#: Version of the row schema; part of every ``run_id``, so a new schema re-runs everything.
SCHEMA = "filmplan.batch/1"
#: Scenario parameters, in column order, with their defaults (``None``: required).
SCENARIO_KEYS = ("drones", "actors", "density", "size", "actor_speed", "max_speed")
_SCENARIO_DEFAULTS: dict[str, Any] = {"size": 20, "actor_speed": 1.0, "max_speed": 2.0}
#: Route-search statuses of ``metrics.route_status`` (each row carries all three, 0 if unseen).
ROUTE_STATUSES = ("optimal", "fallback_lacam", "fallback_prioritized")
#: Decimals kept in rows (as in plan.json).
_DIGITS = 6
#: Cell side of the random maps [m] (random_scene's default).
_CELL = 1.0
_ERROR_CHARS = 300
#: How long to try reaching a Dask scheduler.
_DASK_TIMEOUT = "10s"


# --------------------------------------------------------------------------- values
@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    """One point of the scenario grid: the arguments of ``random_scene``.

    Parameters
    ----------
    drones, actors : int
        How many of each.
    density : float
        Obstacle density in ``[0, 1)``.
    size : int
        Map width and height [cells] (1 m cells).
    actor_speed : float
        Walking speed of the actors [m/s].
    max_speed : float
        Speed bound of the drones [m/s].
    """

    drones: int
    actors: int
    density: float
    size: int = 20
    actor_speed: float = 1.0
    max_speed: float = 2.0

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a dict in :data:`SCENARIO_KEYS` order."""
        return {k: getattr(self, k) for k in SCENARIO_KEYS}


@dataclass(frozen=True, slots=True, kw_only=True)
class Method:
    """A named planner configuration.

    Parameters
    ----------
    name : str
        The name rows and tables use.
    planner : tuple of (str, value)
        Overrides of :class:`~filmplan.scene.PlannerSettings` fields, sorted by field.
    time : tuple of (str, float)
        Overrides of :class:`~filmplan.scene.TimeSettings` fields [s], sorted by field
        (the config's top-level ``time`` and ``planner`` are merged in).
    """

    name: str
    planner: tuple[tuple[str, Any], ...] = ()
    time: tuple[tuple[str, float], ...] = ()

    def settings(self) -> tuple[PlannerSettings, TimeSettings]:
        """The effective planner and time settings (defaults plus overrides)."""
        return PlannerSettings(**dict(self.planner)), TimeSettings(**dict(self.time))

    def as_dict(self) -> dict[str, Any]:
        """``{"name", "planner", "time"}`` with the overrides as dicts."""
        return {"name": self.name, "planner": dict(self.planner), "time": dict(self.time)}


@dataclass(frozen=True, slots=True, kw_only=True)
class Run:
    """One run: a scenario, a method and a seed, with its id.

    Parameters
    ----------
    run_id : str
        :func:`run_id` of the three.
    scenario : Scenario
    method : Method
    seed : int
        Seed of the random scene (and so of everything planned on it).
    """

    run_id: str
    scenario: Scenario
    method: Method
    seed: int


@dataclass(frozen=True, slots=True, kw_only=True)
class BatchConfig:
    """A checked batch config.

    Parameters
    ----------
    name : str
        Label of the batch (the config's ``name``, else the file's stem).
    description : str
        Free text from the config (may be empty).
    scenarios : tuple of Scenario
        In config order (a ``grid`` expands in key order, last key fastest).
    methods : tuple of Method
    seeds : tuple of int
    source : str
        The config file (for messages).
    text : str
        The config file's text, copied into the output folder.
    """

    name: str
    description: str = ""
    scenarios: tuple[Scenario, ...]
    methods: tuple[Method, ...]
    seeds: tuple[int, ...]
    source: str = "<config>"
    text: str = ""

    def runs(self) -> tuple[Run, ...]:
        """Every run, scenario-major, then method, then seed."""
        return tuple(
            Run(run_id=run_id(s, m, seed), scenario=s, method=m, seed=seed)
            for s in self.scenarios
            for m in self.methods
            for seed in self.seeds
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class BatchResult:
    """What one call of :func:`run_batch` did.

    Parameters
    ----------
    total : int
        Runs in the config.
    skipped : int
        Runs already in the store, not run again.
    ran : int
        Runs finished (and stored) by this call.
    failed : int
        Of those, runs that recorded ``status: "error"``.
    pending : int
        Runs still missing after this call (``--limit``).
    wall_s : float
        Wall time of this call [s].
    store : Path
        The ``runs.jsonl`` written to.
    """

    total: int
    skipped: int
    ran: int
    failed: int
    pending: int
    wall_s: float
    store: Path


def run_id(scenario: Scenario, method: Method, seed: int) -> str:
    """The id of a run: 16 hex digits of the SHA-256 of its canonical JSON.

    The JSON holds the scenario parameters, the method (name and overrides), the seed and
    :data:`SCHEMA`, with sorted keys and no spaces; numbers are normalised by the config
    check (``0.1`` and ``0.10``, ``5`` and ``5.0`` seconds give one id).

    Examples
    --------
    >>> run_id(Scenario(drones=2, actors=2, density=0.05, size=12), Method(name="ilp"), 0)
    '9489ec8b325c6c57'
    """
    doc = {
        "schema": SCHEMA,
        "scenario": scenario.as_dict(),
        "method": method.as_dict(),
        "seed": seed,
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- config
class _Keyed(Checker):
    """The scene checker with every key prefixed (``methods[1].`` + ``planner.x``)."""

    def __init__(self, source: str, prefix: str = "") -> None:
        super().__init__(source)
        self.prefix = prefix

    def fail(self, key: str, rule: str) -> SceneError:
        return SceneError(f"{self.source}: {self.prefix}{key} {rule}")


_TOP = {"name", "description", "grid", "configurations", "seeds", "methods", "planner", "time"}


def load_config(path: str | Path) -> BatchConfig:
    """Load and check a batch config file.

    Parameters
    ----------
    path : str or Path
        The YAML config (format in ``docs/batch.md``).

    Returns
    -------
    BatchConfig

    Raises
    ------
    SceneError
        If the file cannot be read or parsed, or breaks a rule; one line naming the file,
        the key and the rule.
    """
    path = Path(path)
    data, text = read_yaml(path, "config")
    return parse_config(data, source=str(path), name=path.stem, text=text)


def parse_config(
    data: Any, *, source: str = "<config>", name: str = "batch", text: str = ""
) -> BatchConfig:
    """Check a batch config given as a mapping and build the :class:`BatchConfig`.

    Parameters
    ----------
    data : mapping
        The config document.
    source : str
        Name used in error messages.
    name : str
        Batch name when the document has no ``name``.
    text : str
        The document's text (kept for the output folder).

    Raises
    ------
    SceneError
        At the first broken rule: ``<source>: <key> <rule>``.

    Examples
    --------
    >>> cfg = parse_config({"grid": {"drones": [2, 3], "actors": 2, "density": 0.05},
    ...                     "seeds": [0, 1], "methods": [{"name": "ilp"}]})
    >>> len(cfg.runs()), cfg.scenarios[1].drones
    (4, 3)
    """
    c = _Keyed(source)
    d = c.mapping(data, "", _TOP, {"seeds", "methods"})
    forms = [k for k in ("grid", "configurations") if k in d]
    if len(forms) != 1:
        raise c.fail("grid", f"or configurations: give exactly one of the two (got {len(forms)})")
    label = c.string(d["name"], "name") if "name" in d else name
    description = d.get("description", "")
    if not isinstance(description, str):
        raise c.fail("description", f"must be a string, got {type_name(description)}")
    if "grid" in d:
        scenarios = _parse_grid(c, d["grid"])
    else:
        scenarios = _parse_configurations(c, d["configurations"])
    seeds = _parse_seeds(c, d["seeds"])
    base_planner = c.mapping(d.get("planner", {}), "planner", _PLANNER_KEYS)
    base_time = c.mapping(d.get("time", {}), "time", _TIME_KEYS)
    parse_planner(c, base_planner)
    parse_time(c, base_time)
    methods = _parse_methods(c, d["methods"], base_planner, base_time)
    for m in methods:
        dt = m.settings()[1].dt
        for s in scenarios:
            if _CELL / dt > s.max_speed * (1 + 1e-9):
                where = f"methods[{methods.index(m)}].time.dt"
                raise c.fail(
                    where,
                    f"{fmt(dt)} is too short for max_speed {fmt(s.max_speed)}: one "
                    f"{fmt(_CELL)} m cell per step needs {fmt(_CELL / dt)} m/s "
                    "(rule: cell_size / time.dt <= max_speed)",
                )
    return BatchConfig(
        name=label,
        description=description,
        scenarios=scenarios,
        methods=methods,
        seeds=seeds,
        source=source,
        text=text,
    )


_PLANNER_KEYS = {f.name for f in fields(PlannerSettings)}
_TIME_KEYS = {f.name for f in fields(TimeSettings)}


def _scenario_value(c: Checker, key: str, value: Any, where: str) -> Any:
    if key in ("drones", "actors"):
        return c.integer(value, where, minimum=1)
    if key == "size":
        return c.integer(value, where, minimum=2)
    if key == "density":
        v = c.number(value, where, minimum=0.0)
        if v >= 1.0:
            raise c.fail(where, f"must be below 1, got {fmt(v)}")
        return v
    return c.number(value, where, positive=True)


def _parse_grid(c: Checker, value: Any) -> tuple[Scenario, ...]:
    g = c.mapping(value, "grid", set(SCENARIO_KEYS), {"drones", "actors", "density"})
    axes: list[list[Any]] = []
    for key in SCENARIO_KEYS:
        raw = g.get(key, _SCENARIO_DEFAULTS.get(key))
        if isinstance(raw, (list, tuple)):
            items = c.seq(raw, f"grid.{key}", min_len=1)
            vals = [_scenario_value(c, key, v, f"grid.{key}[{n}]") for n, v in enumerate(items)]
            for n, v in enumerate(vals):
                if v in vals[:n]:
                    raise c.fail(
                        f"grid.{key}[{n}]",
                        f"{fmt(v)} repeats grid.{key}[{vals.index(v)}] (values must be unique)",
                    )
        else:
            vals = [_scenario_value(c, key, raw, f"grid.{key}")]
        axes.append(vals)
    return tuple(
        Scenario(**dict(zip(SCENARIO_KEYS, combo, strict=True))) for combo in product(*axes)
    )


def _parse_configurations(c: Checker, value: Any) -> tuple[Scenario, ...]:
    items = c.seq(value, "configurations", min_len=1)
    out: list[Scenario] = []
    for n, item in enumerate(items):
        key = f"configurations[{n}]"
        m = c.mapping(item, key, set(SCENARIO_KEYS), {"drones", "actors", "density"})
        s = Scenario(
            **{
                k: _scenario_value(c, k, m.get(k, _SCENARIO_DEFAULTS.get(k)), f"{key}.{k}")
                for k in SCENARIO_KEYS
            }
        )
        if s in out:
            raise c.fail(key, f"repeats configurations[{out.index(s)}]")
        out.append(s)
    return tuple(out)


def _parse_seeds(c: Checker, value: Any) -> tuple[int, ...]:
    if isinstance(value, Mapping):
        m = c.mapping(value, "seeds", {"start", "count"}, {"count"})
        start = c.integer(m.get("start", 0), "seeds.start", minimum=0)
        count = c.integer(m["count"], "seeds.count", minimum=1)
        return tuple(range(start, start + count))
    if not isinstance(value, (list, tuple)):
        raise c.fail(
            "seeds", f"must be a list of integers or {{start, count}}, got {type_name(value)}"
        )
    items = c.seq(value, "seeds", min_len=1)
    seeds = [c.integer(v, f"seeds[{n}]", minimum=0) for n, v in enumerate(items)]
    for n, s in enumerate(seeds):
        if s in seeds[:n]:
            raise c.fail(
                f"seeds[{n}]", f"{s} repeats seeds[{seeds.index(s)}] (seeds must be unique)"
            )
    return tuple(seeds)


def _parse_methods(
    c: Checker, value: Any, base_planner: dict, base_time: dict
) -> tuple[Method, ...]:
    items = c.seq(value, "methods", min_len=1)
    out: list[Method] = []
    for n, item in enumerate(items):
        key = f"methods[{n}]"
        m = c.mapping(item, key, {"name", "planner", "time"}, {"name"})
        name = c.string(m["name"], f"{key}.name")
        if any(o.name == name for o in out):
            raise c.fail(f"{key}.name", f"{name!r} is not unique")
        mc = _Keyed(c.source, f"{key}.")
        planner = {**base_planner, **mc.mapping(m.get("planner", {}), "planner", _PLANNER_KEYS)}
        time = {**base_time, **mc.mapping(m.get("time", {}), "time", _TIME_KEYS)}
        # The scene parser checks (and normalises) the values: one rule set for both.
        ps, ts = parse_planner(mc, planner), parse_time(mc, time)
        out.append(
            Method(
                name=name,
                planner=tuple((k, getattr(ps, k)) for k in sorted(planner)),
                time=tuple((k, getattr(ts, k)) for k in sorted(time)),
            )
        )
    return tuple(out)


# --------------------------------------------------------------------------- one run
def _clean(obj: Any) -> Any:
    """Round floats to 6 decimals, NaN and infinity to None (JSON-safe)."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return round(obj, _DIGITS) + 0.0 if math.isfinite(obj) else None
    if hasattr(obj, "item"):  # numpy scalar
        return _clean(obj.item())
    return obj


def flatten(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts to one level with dotted keys, floats rounded.

    Examples
    --------
    >>> flatten({"coverage": 0.5, "timing": {"total": {"median": 0.25}}})
    {'coverage': 0.5, 'timing.total.median': 0.25}
    """
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = _clean(value)
    return out


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= _ERROR_CHARS else text[: _ERROR_CHARS - 3] + "..."


def key_row(run: Run) -> dict[str, Any]:
    """The identifying columns of a run's row: id, scenario, method, settings, seed."""
    planner, time = run.method.settings()
    return {
        "run_id": run.run_id,
        **run.scenario.as_dict(),
        "method": run.method.name,
        **{f"planner.{f.name}": getattr(planner, f.name) for f in fields(PlannerSettings)},
        **{f"time.{f.name}": getattr(time, f.name) for f in fields(TimeSettings)},
        "seed": run.seed,
    }


def run_scene(run: Run) -> Scene:
    """The scene a run plans: its scenario's random scene with its seed and settings."""
    from filmplan.generate import random_scene

    s = run.scenario
    planner, time = run.method.settings()
    return random_scene(
        s.drones,
        s.actors,
        s.density,
        size=s.size,
        seed=run.seed,
        actor_speed=s.actor_speed,
        max_speed=s.max_speed,
        cell_size=_CELL,
        planner=planner,
        time=time,
    )


def execute(run: Run) -> dict[str, Any]:
    """Plan one run and return its row; never raises for a failing plan.

    Parameters
    ----------
    run : Run

    Returns
    -------
    dict
        :func:`key_row` plus ``status`` (``"ok"`` or ``"error"``), ``error_type`` and
        ``error`` (one line; ``None`` when ok), every metric flattened
        (``route_status.optimal``, ``certificate.ok``, ``timing.total.median``, ...; none
        for a failed run), ``filmplan_version`` and ``wall_time_s`` [s] (scene
        generation plus planning).
    """
    from filmplan.pipeline import plan

    start = _time.perf_counter()
    row = key_row(run)
    try:
        metrics = dict(plan(run_scene(run)).metrics)
    except Exception as exc:  # a failed run is a row, not the end of the batch
        row.update(status="error", error_type=type(exc).__name__, error=_one_line(exc))
    else:
        metrics["route_status"] = {
            **dict.fromkeys(ROUTE_STATUSES, 0),
            **metrics.get("route_status", {}),
        }
        row.update(status="ok", error_type=None, error=None)
        row.update(flatten(metrics))
    row["filmplan_version"] = __version__
    row["wall_time_s"] = _clean(_time.perf_counter() - start)
    return row


# --------------------------------------------------------------------------- the store
def _parse_lines(path: Path, data: bytes) -> list[dict]:
    rows = []
    for n, line in enumerate(data.split(b"\n"), start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            raise FilmplanError(f"{path}: line {n} is not valid JSON") from None
        if not isinstance(row, dict) or not isinstance(row.get("run_id"), str):
            raise FilmplanError(f"{path}: line {n} has no run_id")
        rows.append(row)
    return rows


def _last_per_id(rows: Iterable[dict]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for row in rows:
        out.pop(row["run_id"], None)  # re-insert: the dict keeps the order of last writes
        out[row["run_id"]] = row
    return out


def read_rows(path: str | Path) -> dict[str, dict]:
    """The rows of a ``runs.jsonl``, the last row per ``run_id``, without changing the file.

    A torn last line (no newline: the writer was killed mid-write) is ignored.

    Raises
    ------
    FilmplanError
        If a complete line is not a JSON row with a ``run_id``.
    """
    path = Path(path)
    data = path.read_bytes()
    return _last_per_id(_parse_lines(path, data[: data.rfind(b"\n") + 1]))


class RunStore:
    """``runs.jsonl``: append-only, one JSON object per line, one line per finished run.

    Opening takes an exclusive lock (two batches never write one folder), truncates a
    torn last line left by a killed writer and reads the rows. Each :meth:`append` is a
    single ``os.write`` of one complete line on an ``O_APPEND`` descriptor followed by
    ``fsync``: a line is on disk whole, or is torn only at the end of the file.

    Parameters
    ----------
    path : str or Path
        The file (created if missing).

    Raises
    ------
    FilmplanError
        If another process holds the lock or a complete line is not a row.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            if fcntl is not None:
                try:
                    fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise FilmplanError(
                        f"{self.path}: another filmplan batch is writing to it"
                    ) from None
            data = self.path.read_bytes()
            keep = data.rfind(b"\n") + 1
            if keep < len(data):
                log.warning("%s: dropped a torn last line (%d bytes)", self.path, len(data) - keep)
                os.ftruncate(self.fd, keep)
                os.fsync(self.fd)
            self.rows = _last_per_id(_parse_lines(self.path, data[:keep]))
        except BaseException:
            os.close(self.fd)
            raise

    def append(self, row: Mapping[str, Any]) -> None:
        """Write ``row`` as one line, durably."""
        line = (json.dumps(row, separators=(",", ":"), allow_nan=False) + "\n").encode()
        written = os.write(self.fd, line)
        while written < len(line):  # only on a full disk or a signal; rows are ~2 kB
            written += os.write(self.fd, line[written:])
        os.fsync(self.fd)
        self.rows.pop(row["run_id"], None)
        self.rows[row["run_id"]] = dict(row)

    def close(self) -> None:
        """Release the lock and the descriptor."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- execution
def _watch_parent(pid: int) -> None:
    """Worker initializer: exit when the batch process is gone (e.g. SIGKILLed)."""

    def watch() -> None:
        while True:
            _time.sleep(1.0)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pragma: no cover - pid reused by another user
                os._exit(1)

    threading.Thread(target=watch, name="filmplan-batch-watch", daemon=True).start()


def _local_executor(workers: int) -> Executor:
    # forkserver: workers do not inherit the parent's threads (tqdm's monitor, Dask's).
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else None
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context(method),
        initializer=_watch_parent,
        initargs=(os.getpid(),),
    )


def _dask_executor(address: str) -> tuple[Executor, Any]:
    try:
        from distributed import Client
    except ImportError:
        raise BackendError(
            "--scheduler needs dask.distributed, which is not installed "
            "(pip install 'filmplan[dask]')"
        ) from None
    try:
        client = Client(address, timeout=_DASK_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise BackendError(
            f"cannot reach the Dask scheduler at {address} ({_one_line(exc)})"
        ) from None
    return client.get_executor(pure=False), client


def run_batch(
    config: BatchConfig,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    executor: Executor | None = None,
    limit: int | None = None,
    retry_failed: bool = False,
    progress: bool | None = None,
) -> BatchResult:
    """Run the config's runs that ``OUT/runs.jsonl`` does not hold yet.

    Parameters
    ----------
    config : BatchConfig
    out : str or Path
        Output folder (created); the store is ``out/runs.jsonl``, the config is copied to
        ``out/config.yaml``.
    workers : int, optional
        Local worker processes (default ``os.cpu_count()``).
    scheduler : str, optional
        Address of a Dask distributed scheduler to submit to instead.
    executor : concurrent.futures.Executor, optional
        Run on this executor instead (the caller keeps and shuts it down).
    limit : int, optional
        Run at most this many of the missing runs.
    retry_failed : bool
        Also redo runs whose stored row has ``status: "error"`` (the new row is appended
        and, being last, wins).
    progress : bool, optional
        Show a tqdm bar on standard error (default: only if it is a terminal).

    Returns
    -------
    BatchResult

    Raises
    ------
    FilmplanError
        If another batch writes to ``out``, the store is corrupt, or the worker pool
        breaks (rows finished so far are kept; run again to resume).
    BackendError
        If ``scheduler`` is given and Dask is missing or the scheduler cannot be reached,
        or a worker cannot import filmplan (nothing is recorded for that run).
    """
    from tqdm import tqdm

    start = _time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = config.runs()
    with RunStore(out / "runs.jsonl") as store:
        done = {
            rid for rid, row in store.rows.items() if row.get("status") == "ok" or not retry_failed
        }
        todo = [r for r in runs if r.run_id not in done]
        skipped = len(runs) - len(todo)
        if limit is not None:
            todo = todo[:limit]
        if config.text:
            write_text_atomic(config.text, out / "config.yaml")
        log.info("%d runs: %d stored, %d to run", len(runs), skipped, len(todo))
        failed = ran = 0
        own, client = None, None
        if todo and executor is None:
            if scheduler is not None:
                own, client = _dask_executor(scheduler)
            else:
                own = _local_executor(workers or os.cpu_count() or 1)
        pool = executor or own
        bar = tqdm(
            total=skipped + len(todo),
            initial=skipped,
            unit="run",
            desc=config.name,
            file=sys.stderr,
            disable=None if progress is None else not progress,
            dynamic_ncols=True,
        )
        bar.set_postfix(failed=0)
        try:
            if todo and pool is not None:
                futures: dict[Future, Run] = {pool.submit(execute, r): r for r in todo}
                for fut in as_completed(futures):
                    r = futures[fut]
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        raise FilmplanError(
                            f"{store.path}: a worker process died; {ran} runs of this batch "
                            "are stored, run again to resume"
                        ) from None
                    except ImportError as exc:  # a broken install, not a failed run
                        raise BackendError(
                            f"a worker cannot import filmplan ({_one_line(exc)}); {ran} runs "
                            f"of this batch are stored in {store.path}"
                        ) from None
                    except Exception as exc:  # the executor, not the plan, failed this run
                        row = {
                            **key_row(r),
                            "status": "error",
                            "error_type": type(exc).__name__,
                            "error": _one_line(exc),
                            "filmplan_version": __version__,
                            "wall_time_s": None,
                        }
                    store.append(row)
                    ran += 1
                    if row["status"] != "ok":
                        failed += 1
                        log.info("run %s failed: %s", r.run_id, row["error"])
                        bar.set_postfix(failed=failed, refresh=False)
                    bar.update(1)
        finally:
            bar.close()
            if own is not None:
                # Cancel what has not started (Ctrl-C, a broken pool); stored rows stay.
                if isinstance(own, ProcessPoolExecutor):
                    own.shutdown(wait=True, cancel_futures=True)
                else:
                    own.shutdown(wait=False)
            if client is not None:
                client.close()
    pending = sum(r.run_id not in store.rows for r in runs)
    return BatchResult(
        total=len(runs),
        skipped=skipped,
        ran=ran,
        failed=failed,
        pending=pending,
        wall_s=_time.perf_counter() - start,
        store=store.path,
    )
