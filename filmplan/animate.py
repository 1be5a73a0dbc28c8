"""An animated GIF of a planned shot, in the style of :mod:`filmplan.plot`.

Each frame is the paper's results figure at one instant, drawn by the same helper as
:func:`~filmplan.plot.plot_plan`: obstacles as grey cells, actors as gold stars, drones as
circles with a translucent wedge for the camera's field of view (``fov_deg`` wide,
``max_range`` deep), and only the last few seconds of each trace, so the picture stays
readable as the shot goes on.

Frames are rendered with matplotlib's Agg canvas into arrays (no pyplot, nothing leaks
into the caller's session) and written by Pillow with one shared palette, no dithering
and a frame-difference optimisation: the same plan gives the same bytes, and a 30 s shot
at 480 px fits in well under 2 MB.
"""

from __future__ import annotations

import math
import os
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from filmplan.plot import (
    ACTOR_COLOUR,
    ACTOR_TRACE_COLOUR,
    OBSTACLE_COLOUR,
    draw_frame,
    map_inches,
    new_figure,
    palette,
    plan_title,
    read_plan_doc,
)

if TYPE_CHECKING:
    from PIL import Image

__all__ = ["animate_plan"]

#: Colours in the shared palette: the picture's own, then enough anti-aliased blends.
_COLOURS = 128
#: Frames the shared palette is taken from, evenly spread over the shot.
_PALETTE_FRAMES = 6


def _as_dict(plan: Any) -> Any:
    """A :class:`~filmplan.pipeline.Plan` as its plan document; anything else unchanged."""
    if isinstance(plan, dict):
        return plan
    from filmplan.pipeline import Plan

    if isinstance(plan, Plan):
        from filmplan.planfile import plan_to_dict

        return plan_to_dict(plan)
    return plan  # read_plan_doc names the wrong type


def _check(fps: float, stride: int, width_px: int, trail_s: float) -> None:
    if not (isinstance(fps, int | float) and math.isfinite(fps) and 0 < fps <= 50):
        raise ValueError(f"fps must be a number in (0, 50], got {fps!r}")
    if not (isinstance(stride, int | np.integer) and stride > 0):
        raise ValueError(f"stride must be a positive integer, got {stride!r}")
    if not (isinstance(width_px, int | np.integer) and 64 <= width_px <= 4096):
        raise ValueError(f"width_px must be an integer in [64, 4096], got {width_px!r}")
    if not (isinstance(trail_s, int | float) and math.isfinite(trail_s) and trail_s >= 0):
        raise ValueError(f"trail_s must be a non-negative number of seconds, got {trail_s!r}")


def _frame_times(p: Any, stride: int) -> np.ndarray:
    """Every ``stride``-th sample time of the first track [s], and always the final time."""
    times = (p.drones + p.actors)[0].t[::stride]
    if times[-1] < p.t_end - 1e-9:
        times = np.append(times, p.t_end)
    return times


def _render(p: Any, times: np.ndarray, width_px: int, trail_s: float) -> list[np.ndarray]:
    """One ``(height, width_px, 3)`` uint8 array per time."""
    dpi = 100.0
    w_in, h_in = map_inches(p, 1.0)
    # Room for the title above and the tick labels around the map.
    height_px = int(round(width_px * (h_in / w_in) * 0.88 + 0.12 * width_px))
    fig = new_figure(width_px / dpi, height_px / dpi)
    ax = fig.add_subplot()
    frames = []
    for n, t in enumerate(times):
        ax.cla()
        draw_frame(ax, p, float(t), trail=trail_s)
        ax.set_title(f"{plan_title(p)}, t = {t:.1f} s", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("x [m]", fontsize=8, labelpad=1)
        ax.set_ylabel("y [m]", fontsize=8, labelpad=1)
        fig.canvas.draw()
        if n == 0:
            # Freeze the layout of the first frame, so the map does not jitter as the
            # title's width changes.
            fig.set_layout_engine("none")
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())  # type: ignore[attr-defined]
    return frames


def _palette(p: Any, frames: list[np.ndarray]) -> Image.Image:
    """One palette image for all frames: the picture's own colours exactly (so a drone's
    disc keeps its colour), then the blends from a few frames spread over the shot."""
    from matplotlib.colors import to_rgb
    from PIL import Image

    keys = ["white", "black", OBSTACLE_COLOUR, "0.3", ACTOR_TRACE_COLOUR, ACTOR_COLOUR]
    keys += palette(len(p.drones), "tab10")
    exact = []
    for c in keys:
        rgb = tuple(round(255 * v) for v in to_rgb(c))
        if rgb not in exact:
            exact.append(rgb)
    exact = exact[:224]  # hundreds of drones: a GIF palette holds 256 colours in all
    n_blend = max(_COLOURS - len(exact), 32)
    pick = np.linspace(0, len(frames) - 1, min(_PALETTE_FRAMES, len(frames))).round()
    sheet = np.concatenate([frames[int(i)] for i in pick], axis=0)
    blends = Image.fromarray(sheet).quantize(
        n_blend, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    colours = [v for rgb in exact for v in rgb] + (blends.getpalette() or [])[: 3 * n_blend]
    pal = Image.new("P", (1, 1))
    pal.putpalette(colours + [0] * (768 - len(colours)))
    return pal


def animate_plan(
    plan: Any,
    path: str | Path,
    *,
    fps: float = 10.0,
    stride: int = 2,
    width_px: int = 480,
    trail_s: float = 3.0,
) -> Path:
    """Write an animated GIF of a plan: one frame per ``stride``-th sample.

    Parameters
    ----------
    plan : Plan or dict
        A :class:`~filmplan.pipeline.Plan`, or the parsed ``plan.json`` (docs/formats/plan.md).
    path : str or Path
        Where to write the GIF, atomically (a temp file in the same folder, then rename).
    fps : float
        Frames per second of playback [1/s]. With the 10 Hz samples, playback runs
        ``stride * fps / 10`` times faster than the shot (default 2x). GIF delays are
        whole centiseconds, so ``100 / fps`` is rounded.
    stride : int
        Draw every ``stride``-th sample (the final time is always drawn).
    width_px : int
        Width of the GIF [pixels]; the height follows the map's aspect.
    trail_s : float
        Length of the traces behind drones and actors [s]; 0 draws none.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SceneError
        When ``plan`` lacks a key the picture needs.
    ValueError
        When ``fps``, ``stride``, ``width_px`` or ``trail_s`` is out of range.

    Examples
    --------
    >>> import tempfile
    >>> plan = {"scene": "demo", "map": {"cell_size": 1.0, "rows": ["..", ".@"]},
    ...         "camera": {"fov_deg": 90, "min_range": 0.5, "max_range": 2.0},
    ...         "drones": [{"id": "d1", "radius": 0.25,
    ...                     "samples": [[0, 0.5, 0.5, 2, 0], [0.1, 0.6, 0.5, 2, 0]]}],
    ...         "actors": [{"id": "a1", "radius": 0.3,
    ...                     "samples": [[0, 1.5, 0.5], [0.1, 1.5, 0.6]]}]}
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     animate_plan(plan, Path(tmp) / "shot.gif", stride=1, width_px=160).name
    'shot.gif'
    """
    _check(fps, stride, width_px, trail_s)
    doc = _as_dict(plan)
    p = read_plan_doc(doc)
    times = _frame_times(p, int(stride))
    frames = _render(p, times, int(width_px), float(trail_s))
    pal = _palette(p, frames)

    from PIL import Image

    images = [Image.fromarray(f).quantize(palette=pal, dither=Image.Dither.NONE) for f in frames]
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "xb") as fh:
            images[0].save(
                fh,
                format="GIF",
                save_all=True,
                append_images=images[1:],
                duration=max(2, round(100 / fps)) * 10,
                loop=0,
                optimize=True,
                disposal=1,
            )
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
