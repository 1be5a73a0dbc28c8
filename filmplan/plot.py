"""Pictures of a plan in the style of the seed paper's results figure.

Everything is drawn from a plan dict alone (the parsed ``plan.json``, docs/formats/plan.md), so a
plan can be looked at without the scene file or the planner. As in the paper: obstacles
are grey squares, actors are stars, drones are circles of their radius with a
translucent pie sector for the camera's field of view, and the traced paths show where
drones (solid) and actors (dashed) have been.

matplotlib is imported only inside the functions (as shapely's ``plotting.py`` does) and
only through :class:`matplotlib.figure.Figure` and the Agg canvas: no pyplot, no
``matplotlib.use``, no rcParams changes, so nothing leaks into the caller's session.

References
----------
The figure style follows the results figure ("Square shapes represent obstacles, stars
represent actors, circles represent drone/agent positions, and the pie circle represents
the viewing space") of the seed paper.
"""

from __future__ import annotations

import math
import os
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from filmplan.errors import SceneError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_plan", "plot_snapshots", "plot_mapf_benchmark"]

_BLOCKED = frozenset("@TOW")
OBSTACLE_COLOUR = "0.55"
ACTOR_COLOUR = "gold"
ACTOR_TRACE_COLOUR = "0.3"
_DPI = 100
_FORMATS = frozenset({"png", "pdf", "svg"})


# --------------------------------------------------------------------------- reading
@dataclass(frozen=True, slots=True, kw_only=True)
class _Track:
    id: str
    radius: float
    t: np.ndarray  # (n,) [s]
    xy: np.ndarray  # (n, 2) [m]
    yaw: np.ndarray | None  # (n,) [rad], unwrapped; None for actors

    def at(self, t: float) -> tuple[np.ndarray, float]:
        """Position [m] and yaw [rad] at time ``t`` [s], linear between samples."""
        xy = np.array([np.interp(t, self.t, self.xy[:, 0]), np.interp(t, self.t, self.xy[:, 1])])
        yaw = float(np.interp(t, self.t, self.yaw)) if self.yaw is not None else 0.0
        return xy, yaw

    def trace(self, t: float, since: float | None = None) -> np.ndarray:
        """The sampled path up to time ``t`` [s], ending at the position at ``t``; from
        time ``since`` [s] when given (then starting at the position at ``since``)."""
        keep = self.t < t
        if since is None:
            return np.vstack([self.xy[keep], self.at(t)[0]])
        keep &= self.t > since
        return np.vstack([self.at(since)[0], self.xy[keep], self.at(t)[0]])


@dataclass(frozen=True, slots=True, kw_only=True)
class _Plan:
    scene: str
    blocked: np.ndarray  # blocked[j, i] is cell (i, j)
    cell_size: float
    fov_deg: float
    max_range: float
    drones: tuple[_Track, ...]
    actors: tuple[_Track, ...]
    assignments: tuple[tuple[float, str, str | None], ...]  # (t, drone, actor), sorted
    coverage: float | None

    @property
    def t_end(self) -> float:
        return float(max(tr.t[-1] for tr in self.drones + self.actors))

    def assigned(self, drone: str, t: float) -> str | None:
        """Actor that ``drone`` films at time ``t`` [s]: its latest assignment at or before."""
        actor = None
        for ta, d, a in self.assignments:
            if ta > t + 1e-9:
                break
            if d == drone:
                actor = a
        return actor


def read_plan_doc(plan: Any) -> _Plan:
    """Check the keys the pictures need and turn them into arrays."""
    if not isinstance(plan, dict):
        raise SceneError(f"plan: must be a dict (parsed plan.json), got {type(plan).__name__}")

    def need(obj: Any, key: str, where: str) -> Any:
        if not isinstance(obj, dict) or key not in obj:
            raise SceneError(f"plan: {where}{key} is missing")
        return obj[key]

    m = need(plan, "map", "")
    rows = need(m, "rows", "map.")
    if not (isinstance(rows, list) and rows and all(isinstance(r, str) for r in rows)) or any(
        len(r) != len(rows[0]) for r in rows
    ):
        raise SceneError("plan: map.rows must be a non-empty list of equal-length strings")
    cell_size = float(need(m, "cell_size", "map."))
    if not cell_size > 0:
        raise SceneError(f"plan: map.cell_size must be positive, got {cell_size}")
    cam = need(plan, "camera", "")
    fov = float(need(cam, "fov_deg", "camera."))
    max_range = float(need(cam, "max_range", "camera."))

    def tracks(kind: str, width: int) -> tuple[_Track, ...]:
        out = []
        for n, tr in enumerate(need(plan, kind, "")):
            where = f"{kind}[{n}]."
            s = np.asarray(need(tr, "samples", where), dtype=float)
            if s.ndim != 2 or s.shape[0] < 1 or s.shape[1] != width:
                row = "t, x, y, z, yaw" if width == 5 else "t, x, y"
                raise SceneError(f"plan: {where}samples must be a list of [{row}]")
            out.append(
                _Track(
                    id=str(need(tr, "id", where)),
                    radius=float(tr.get("radius", 0.0)),
                    t=s[:, 0],
                    xy=s[:, 1:3],
                    yaw=np.unwrap(s[:, 4]) if width == 5 else None,
                )
            )
        return tuple(out)

    drones, actors = tracks("drones", 5), tracks("actors", 3)
    if not drones + actors:
        raise SceneError("plan: has neither drones nor actors to draw")
    assignments = sorted(
        (float(a["t"]), str(a["drone"]), None if a.get("actor") is None else str(a["actor"]))
        for a in plan.get("assignments") or ()
        if isinstance(a, dict) and "t" in a and "drone" in a
    )
    cov = (plan.get("metrics") or {}).get("coverage")
    return _Plan(
        scene=str(plan.get("scene", "plan")),
        blocked=np.array([[c in _BLOCKED for c in r] for r in rows], dtype=bool),
        cell_size=cell_size,
        fov_deg=fov,
        max_range=max_range,
        drones=drones,
        actors=actors,
        assignments=tuple(assignments),
        coverage=None if cov is None else float(cov),
    )


# --------------------------------------------------------------------------- drawing
def palette(n: int, name: str) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps[name]
    k = getattr(cmap, "N", 256)
    if n <= k < 256:
        return [cmap(i) for i in range(n)]
    return [colormaps["hsv"](i / max(n, 1)) for i in range(n)]


def _legend_handles() -> list[Any]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    return [
        Patch(facecolor=OBSTACLE_COLOUR, edgecolor="0.3", label="obstacle"),
        Line2D([], [], ls="none", marker="*", ms=11, mfc=ACTOR_COLOUR, mec="black", label="actor"),
        Line2D([], [], ls="none", marker="o", ms=8, mfc="tab:blue", mec="black", label="drone"),
        Patch(facecolor="tab:blue", alpha=0.2, edgecolor="tab:blue", label="field of view"),
        Line2D([], [], color="0.2", lw=1.5, label="drone path"),
        Line2D([], [], color=ACTOR_TRACE_COLOUR, lw=1.2, ls="--", label="actor path"),
        Line2D([], [], ls="none", marker="^", ms=6, mfc="none", mec="0.2", label="start"),
        Line2D([], [], color="0.2", lw=0.8, ls=":", label="assignment"),
    ]


def draw_frame(
    ax: Axes, p: _Plan, t: float, *, labels: bool = True, trail: float | None = None
) -> None:
    """Draw plan ``p`` at time ``t`` [s] into ``ax``.

    ``trail`` [s]: draw only the last ``trail`` seconds of each trace, and no start
    markers (an animation frame); default the whole trace from the start.
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Rectangle, Wedge

    s = p.cell_size
    h, w = p.blocked.shape
    ax.set_xlim(0, w * s)
    ax.set_ylim(0, h * s)
    ax.set_aspect("equal")
    if max(w, h) <= 64:  # faint cell grid, as on the paper's grid maps
        ax.set_xticks(np.arange(w + 1) * s, minor=True)
        ax.set_yticks(np.arange(h + 1) * s, minor=True)
        ax.grid(True, which="minor", color="0.92", lw=0.5)
        ax.tick_params(which="minor", length=0)
        ax.set_axisbelow(True)
    squares = [Rectangle((i * s, j * s), s, s) for j, i in np.argwhere(p.blocked)]
    ax.add_collection(
        PatchCollection(squares, facecolor=OBSTACLE_COLOUR, edgecolor="0.3", lw=0.5, zorder=1)
    )
    ax.add_patch(Rectangle((0, 0), w * s, h * s, fill=False, ec="black", lw=1.0, zorder=7))

    # Actors share one look (gold stars, grey dashed traces) so every colour on the
    # picture belongs to a drone: its disc, its wedge, its trace and its assignment line.
    name_them = labels and len(p.drones) + len(p.actors) <= 16
    # Marker sizes follow the cell size on paper, so a 32 x 32 panel is not all stars.
    box = ax.get_position()
    fig_w, fig_h = ax.get_figure(root=True).get_size_inches()  # type: ignore[union-attr]
    pt_per_m = 72.0 * min(box.width * fig_w / (w * s), box.height * fig_h / (h * s))
    star = float(np.clip(1.6 * s * pt_per_m, 7.0, 14.0))
    since = None if trail is None else max(t - trail, 0.0)
    for a in p.actors:
        tr = a.trace(t, since)
        ax.plot(tr[:, 0], tr[:, 1], ls="--", lw=1.2, color=ACTOR_TRACE_COLOUR, zorder=3)
        if trail is None:
            ax.plot(
                *a.xy[0], ls="none", marker="^", ms=6, mfc="none", mec=ACTOR_TRACE_COLOUR, zorder=4
            )
        xy, _ = a.at(t)
        ax.plot(
            *xy, ls="none", marker="*", ms=star, mfc=ACTOR_COLOUR, mec="black", mew=0.7, zorder=6
        )
        if name_them:
            ax.annotate(
                a.id,
                (float(xy[0]), float(xy[1])),
                xytext=(5, 5),
                textcoords="offset points",
                fontsize=7,
                zorder=8,
            )

    positions = {a.id: a.at(t)[0] for a in p.actors}
    for d, c in zip(p.drones, palette(len(p.drones), "tab10"), strict=True):
        at, yaw = d.at(t)
        pos = (float(at[0]), float(at[1]))
        yaw_deg = math.degrees(yaw)
        ax.add_patch(
            Wedge(
                pos,
                p.max_range,
                yaw_deg - p.fov_deg / 2,
                yaw_deg + p.fov_deg / 2,
                fc=c,
                ec=c,
                alpha=0.18,
                lw=0.8,
                zorder=2,
            )
        )
        tr = d.trace(t, since)
        ax.plot(tr[:, 0], tr[:, 1], ls="-", lw=1.5, color=c, zorder=3)
        if trail is None:
            ax.plot(*d.xy[0], ls="none", marker="^", ms=6, mfc="none", mec=c, zorder=4)
        actor = p.assigned(d.id, t)
        if actor in positions:
            seg = np.vstack([pos, positions[actor]])
            ax.plot(seg[:, 0], seg[:, 1], ls=":", lw=0.8, color=c, zorder=3)
        ax.add_patch(Circle(pos, d.radius, fc=c, ec="black", lw=0.8, zorder=5))
        if 2 * d.radius * pt_per_m < 5.0:  # too small to see at its true size
            ax.plot(*pos, ls="none", marker="o", ms=5.0, mfc=c, mec="black", mew=0.6, zorder=5)
        if name_them:
            ax.annotate(
                d.id,
                pos,
                xytext=(5, -10),
                textcoords="offset points",
                fontsize=7,
                color="0.15",
                zorder=8,
            )


def plan_title(p: _Plan) -> str:
    cov = "n/a" if p.coverage is None else f"{p.coverage:.1%}"
    return f"{p.scene} — coverage {cov}"


def _check_time(p: _Plan, t: float) -> float:
    t = float(t)
    if not -1e-9 <= t <= p.t_end + 1e-9:
        raise ValueError(f"t = {t:g} s lies outside the plan's time range [0, {p.t_end:g}] s")
    return min(max(t, 0.0), p.t_end)


def new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: float) -> None:
    """Write ``fig`` atomically: a temp file in the same folder, then rename."""
    path = Path(path)
    fmt = path.suffix[1:].lower()
    fmt = fmt if fmt in _FORMATS else "png"
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "xb") as fh:
            fig.savefig(fh, format=fmt, dpi=dpi)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def map_inches(p: _Plan, longest: float) -> tuple[float, float]:
    h, w = p.blocked.shape
    return (longest, longest * h / w) if w >= h else (longest * w / h, longest)


# --------------------------------------------------------------------------- public
def plot_plan(
    plan: dict,
    path: str | Path | None = None,
    *,
    t: float | None = None,
    ax: Axes | None = None,
    dpi: float = _DPI,
) -> Figure:
    """Draw a plan: obstacles, actors, drones with their field of view, and the traces.

    Parameters
    ----------
    plan : dict
        The parsed ``plan.json`` (docs/formats/plan.md).
    path : str or Path, optional
        Where to write the picture (PNG unless the suffix is ``.pdf`` or ``.svg``),
        atomically. Nothing is written when omitted.
    t : float, optional
        Time [s] to show: positions at ``t`` (linear between samples) and traces up to
        ``t``. Default: the final time, with the full traces.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes (their title, labels and legend are set; the rest of the
        caller's figure is left alone). Default: a new figure with its own Agg canvas.
    dpi : float
        Resolution of the written file [dots per inch].

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into (``ax.figure`` when ``ax`` is given).

    Raises
    ------
    SceneError
        When ``plan`` lacks a key the picture needs.
    ValueError
        When ``t`` lies outside the plan's time range.

    Examples
    --------
    >>> plan = {"scene": "demo", "map": {"cell_size": 1.0, "rows": ["..", ".@"]},
    ...         "camera": {"fov_deg": 90, "min_range": 0.5, "max_range": 2.0},
    ...         "drones": [{"id": "d1", "radius": 0.25,
    ...                     "samples": [[0, 0.5, 0.5, 2, 0], [0.1, 0.6, 0.5, 2, 0]]}],
    ...         "actors": [{"id": "a1", "radius": 0.3,
    ...                     "samples": [[0, 1.5, 0.5], [0.1, 1.5, 0.6]]}]}
    >>> plot_plan(plan).axes[0].get_xlabel()
    'x [m]'
    """
    p = read_plan_doc(plan)
    when = p.t_end if t is None else _check_time(p, t)
    if ax is None:
        w, h = map_inches(p, 5.5)
        fig = new_figure(w + 1.9, h + 0.7)
        ax = fig.add_subplot()
    else:
        fig = ax.get_figure(root=True)  # type: ignore[assignment]
    draw_frame(ax, p, when)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(plan_title(p) + ("" if t is None else f", t = {when:.1f} s"), fontsize=10)
    ax.legend(
        handles=_legend_handles(),
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        fontsize=8,
        frameon=False,
        borderaxespad=0.0,
    )
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def plot_snapshots(
    plan: dict,
    path: str | Path | None,
    times: Sequence[float] | None = None,
    cols: int = 4,
    *,
    dpi: float = _DPI,
) -> Figure:
    """The paper's results figure: a grid of panels from time 0 to the final time.

    Parameters
    ----------
    plan : dict
        The parsed ``plan.json`` (docs/formats/plan.md).
    path : str or Path or None
        Where to write the picture (atomically); ``None`` writes nothing.
    times : sequence of float, optional
        Panel times [s]. Default: 8 evenly spaced times from 0 to the final time.
    cols : int
        Panels per row.
    dpi : float
        Resolution of the written file [dots per inch].

    Returns
    -------
    matplotlib.figure.Figure
        One axes per panel, then a shared legend.

    Raises
    ------
    SceneError
        When ``plan`` lacks a key the picture needs.
    ValueError
        When a time lies outside the plan's time range, ``times`` is empty or ``cols``
        is not a positive integer.
    """
    p = read_plan_doc(plan)
    wanted = np.linspace(0.0, p.t_end, 8) if times is None else times
    times = [_check_time(p, tt) for tt in wanted]
    if not times:
        raise ValueError("times must hold at least one panel time")
    if not (isinstance(cols, int | np.integer) and cols > 0):
        raise ValueError(f"cols must be a positive integer, got {cols!r}")
    cols = min(int(cols), len(times))
    rows = math.ceil(len(times) / cols)
    w, h = map_inches(p, 3.0)
    # Axes lose ~0.45 in of width to tick labels; their height follows the map's aspect.
    fig = new_figure(cols * w + 0.3, rows * ((w - 0.45) * h / w + 0.6) + 0.8)
    axes = fig.subplots(rows, cols, squeeze=False)
    for n, ax in enumerate(axes.flat):
        if n >= len(times):
            ax.remove()
            continue
        draw_frame(ax, p, times[n], labels=False)
        ax.set_title(f"t = {times[n]:.1f} s", fontsize=9)
        ax.tick_params(labelsize=7)
        if n % cols == 0:
            ax.set_ylabel("y [m]", fontsize=8)
        if n + cols >= len(times):
            ax.set_xlabel("x [m]", fontsize=8)
    fig.suptitle(plan_title(p), fontsize=11)
    fig.legend(
        handles=_legend_handles(), loc="outside lower center", ncols=8, fontsize=8, frameon=False
    )
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def plot_mapf_benchmark(
    rows: Sequence[dict], path: str | Path | None = None, *, title: str = "", dpi: float = 100
) -> Figure:
    """Runtime and success versus number of agents, one line per solver.

    Parameters
    ----------
    rows : sequence of dict
        Benchmark rows with ``k``, ``solver``, ``solved`` and ``runtime_s`` [s].
    path : str or Path, optional
        Where to write the PNG.
    title : str
        Figure title.
    dpi : float
        Resolution of the written file.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure(10.0, 4.0)
    ax_t, ax_s = fig.subplots(1, 2)
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    for colour, name in zip(palette(len(solvers), "tab10"), solvers, strict=True):
        mine = sorted((r for r in rows if r["solver"] == name), key=lambda r: r["k"])
        ks = [r["k"] for r in mine]
        solved = [bool(r["solved"]) for r in mine]
        ax_t.plot(
            [k for k, s in zip(ks, solved, strict=True) if s],
            [r["runtime_s"] for r in mine if r["solved"]],
            "o-",
            color=colour,
            label=name,
        )
        ax_t.plot(
            [k for k, s in zip(ks, solved, strict=True) if not s],
            [r["runtime_s"] for r in mine if not r["solved"]],
            "x",
            color=colour,
            ms=8,
        )
        row = solvers.index(name)
        ax_s.scatter(
            ks,
            [row] * len(ks),
            s=60,
            marker="o",
            edgecolors=colour,
            facecolors=[colour if ok else "none" for ok in solved],
        )
    ax_t.set_yscale("log")
    ax_t.set_xlabel("agents k")
    ax_t.set_ylabel("runtime [s] (x: not solved in the limit)")
    ax_t.grid(True, which="both", alpha=0.3)
    ax_s.set_xlabel("agents k")
    ax_s.set_title("solved within the limit (filled) or not (hollow)", fontsize=9)
    ax_s.set_yticks(range(len(solvers)), solvers)
    ax_s.set_ylim(-0.5, len(solvers) - 0.5)
    ax_s.grid(True, alpha=0.3)
    ax_t.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    if path is not None:
        save_figure(fig, path, dpi)
    return fig
