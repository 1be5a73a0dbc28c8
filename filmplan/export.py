"""Export trajectories for real drones: the Crazyswarm / ``uav_trajectories`` CSV.

One row per piece: its duration [s], then the 8 power-basis coefficients (local time,
lowest degree first) of x, y, z [m] and yaw [rad] — the format read by Crazyswarm's
``uav_trajectory.Trajectory.loadcsv`` and written by ``uav_trajectories``'
``genTrajectory``. Numbers keep full double precision (``.17g``), so writing and reading
back gives the same polynomial bit for bit (up to re-summing the durations).

References
----------
Preiss, Hönig, Sukhatme, Ayanian, "Crazyswarm: A large nano-quadcopter swarm",
ICRA 2017.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from filmplan.atomic import write_text_atomic
from filmplan.errors import SceneError
from filmplan.spline import PiecewisePolynomial

__all__ = [
    "CRAZYSWARM_DEGREE",
    "CRAZYSWARM_HEADER",
    "crazyswarm_csv",
    "plan_to_crazyswarm",
    "read_crazyswarm_csv",
]

#: Polynomial degree of every piece in the format.
CRAZYSWARM_DEGREE = 7
#: The header line, exactly.
CRAZYSWARM_HEADER = "Duration," + ",".join(
    f"{axis}^{k}" for axis in ("x", "y", "z", "yaw") for k in range(CRAZYSWARM_DEGREE + 1)
)


def crazyswarm_csv(spline: PiecewisePolynomial, path: str | Path) -> Path:
    """Write ``spline`` as a Crazyswarm trajectory CSV, atomically.

    Parameters
    ----------
    spline : PiecewisePolynomial
        ``dims == 4`` (x, y, z [m], yaw [rad]) and ``degree <= 7``; lower degrees are
        zero-padded to 7. The start time ``t0`` is not stored (the file starts at 0 s).
    path : str or pathlib.Path
        Output file; parent directories are created. Written to a temporary file in
        the same directory and renamed, so readers never see half a file.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        If ``spline`` is not 4-dimensional or its degree is above 7.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> pp = PiecewisePolynomial.linear([0.0, 2.0], [[0, 0, 1, 0], [2, 0, 1, 0]])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     f = crazyswarm_csv(pp, pathlib.Path(tmp) / "traj.csv")
    ...     f.read_text().splitlines()[1].split(",")[:3]
    ['2', '0', '1']
    """
    if not isinstance(spline, PiecewisePolynomial):
        raise ValueError(f"spline must be a PiecewisePolynomial, got {type(spline).__name__}")
    if spline.dims != 4:
        raise ValueError(f"spline must have 4 dims (x, y, z, yaw), got {spline.dims}")
    if spline.degree > CRAZYSWARM_DEGREE:
        raise ValueError(
            f"spline degree must be <= {CRAZYSWARM_DEGREE} for Crazyswarm, got {spline.degree}"
        )
    pp = spline.with_degree(CRAZYSWARM_DEGREE)
    durations = np.diff(pp.breaks)
    lines = [CRAZYSWARM_HEADER]
    for p in range(pp.pieces):
        values = [durations[p], *pp.coeffs[p].reshape(-1)]  # x^0..x^7, y^0.., z^0.., yaw^0..
        lines.append(",".join(format(float(v) + 0.0, ".17g") for v in values))
    text = "\n".join(lines) + "\n"

    return write_text_atomic(text, path)


def read_crazyswarm_csv(path: str | Path) -> PiecewisePolynomial:
    """Read a Crazyswarm trajectory CSV back (the inverse of :func:`crazyswarm_csv`).

    Parameters
    ----------
    path : str or pathlib.Path
        A file with the header :data:`CRAZYSWARM_HEADER` and one row of 33 numbers per
        piece.

    Returns
    -------
    PiecewisePolynomial
        ``dims == 4``, ``degree == 7``, breaks starting at 0 s.

    Raises
    ------
    SceneError
        (a ``ValueError``) if the header, a row's length, a number or a duration is bad;
        the message names the file and the line.
    """
    path = Path(path)
    lines = [ln.strip() for ln in path.read_text().splitlines()]
    if not lines or lines[0].replace(" ", "") != CRAZYSWARM_HEADER:
        raise SceneError(f"{path}: line 1 header must be {CRAZYSWARM_HEADER!r}")
    width = 1 + 4 * (CRAZYSWARM_DEGREE + 1)
    rows = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line:
            continue
        fields = line.split(",")
        if len(fields) != width:
            raise SceneError(f"{path}: line {lineno} has {len(fields)} values, expected {width}")
        try:
            row = [float(x) for x in fields]
        except ValueError as exc:
            raise SceneError(f"{path}: line {lineno} has a value that is not a number") from exc
        if not np.all(np.isfinite(row)):
            raise SceneError(f"{path}: line {lineno} has a non-finite value")
        if row[0] <= 0:
            raise SceneError(f"{path}: line {lineno} duration must be positive, got {row[0]!r}")
        rows.append(row)
    if not rows:
        raise SceneError(f"{path}: no pieces after the header")
    data = np.array(rows)
    breaks = np.concatenate([[0.0], np.cumsum(data[:, 0])])
    coeffs = data[:, 1:].reshape(len(rows), 4, CRAZYSWARM_DEGREE + 1)
    return PiecewisePolynomial(breaks=breaks, coeffs=coeffs)


def plan_to_crazyswarm(plan: Any, out_dir: str | Path) -> list[Path]:
    """One Crazyswarm CSV per drone of a plan.

    Given a :class:`~filmplan.pipeline.Plan` whose drones flew splines (the default
    smooth trajectory stage), the CSV holds exactly those pieces (degree raised to 7).
    Given a plan document (``filmplan.plan/1``, e.g. read back from ``plan.json``), or a
    plan flown linearly, each drone's ``samples`` (``[t, x, y, z, yaw]``) are joined by
    straight pieces, with yaw unwrapped so it never jumps by 2 pi between pieces.

    Parameters
    ----------
    plan : Plan or dict
        The plan, or the plan document.
    out_dir : str or Path
        Folder to write ``<drone id>.csv`` files into (created if missing).

    Returns
    -------
    list of Path
        The files written, in drone order.
    """
    out = Path(out_dir)
    paths = []
    if isinstance(plan, dict):
        for drone in plan["drones"]:
            s = np.asarray(drone["samples"], dtype=float)
            paths.append(crazyswarm_csv(_linear(s), out / f"{drone['id']}.csv"))
        return paths
    flights = plan.execution.flights
    for d, did in enumerate(plan.scene.drones.ids):
        spline = flights[d] if flights is not None else _linear(plan.drones[d])
        paths.append(crazyswarm_csv(spline, out / f"{did}.csv"))
    return paths


def _linear(samples: np.ndarray) -> PiecewisePolynomial:
    xyzw = samples[:, 1:5].copy()
    xyzw[:, 3] = np.unwrap(xyzw[:, 3])
    return PiecewisePolynomial.linear(samples[:, 0], xyzw)
