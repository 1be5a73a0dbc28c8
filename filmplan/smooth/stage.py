"""The continuous stage of the online loop: certified, dynamically feasible flights.

At every re-plan the loop hands this stage the drones' current states (position,
velocity, acceleration and yaw as flown), their new CBS routes over the horizon, the
actors' predicted motion and what each drone films. Drones an actor is about to reach
go first (``THREAT``: they have the fewest flights left), the others by index. For every
drone, in turn, it tries

1. ``qp``: the tracking QP (:mod:`filmplan.smooth.track`) on the route's own schedule,
   inside per-sample corridor boxes around a flyable reference
   (:func:`filmplan.smooth.retime.retime`: the route pulled straight and retimed with
   the drone's bounds; :meth:`FlightStage.sample_boxes`: consecutive samples share a
   box, so the chord between them stays in free space), with separating half-planes
   to the drones accepted before it and to the actors near its reference;
2. ``qp_scp``: once more, the half-planes linearised at the first solution (or, when
   that was infeasible, at the flight that ignores the others) instead of at the
   reference: one step of sequential convex programming; for an ``urgent`` drone
   (below) both once more with a fast reference (``FAST``: retimed from the drone's
   state at the most of its bounds the QP can follow in every direction, tracked as
   it is, its boxes following it), before anything slower;
3. ``stretched``: the same with slower references (``STRETCH``: time stretch), which
   lets a drone fall in behind a slower one or wait for an actor to pass;
4. ``refined``: the casadi/Ipopt refinement (:mod:`filmplan.smooth.refine`) with the exact
   nonconvex separation and the filming objective, with ``planner.refine: repair``
   (with ``always`` it runs first for every drone; the default ``off`` skips it: on the
   measured shots it rarely gives a flight and costs a fifth to a third of the re-plan
   time, ``docs/trajectories.md``);

and accepts the first that passes both checks (below). A route normally starts in the
drone's own cell (with its first move committed when the drone cannot stop there, see
:func:`filmplan.simulate._start_cells`). Where the search started from the neighbour
cell the drone is heading into instead, the route's schedule is delayed by the time
the drone takes to fly there and catches up at the route's first wait
(:func:`late_schedule`).

* **dynamics**: speed and acceleration norms within the bounds on a dense time grid
  (the QP bounds them at its samples only, with a margin), the altitude in its band;
* **certificate**: :func:`filmplan.collision.certify` (fcl) in the plane (the spec's
  collision rule) against the obstacles, the actors and every drone accepted so far,
  over the whole horizon, between samples ``CERT_DT`` apart taken as straight, with the
  margin ``max_accel CERT_DT^2 / 4`` that bounds how far two splines can leave their
  chords between samples.

When none passes on the CBS route and the loop gives a ``reroute``, the drone asks it
for an evasive route (the online loop's: a single-agent search that keeps away from the
cells the actors are in within ``DODGE_STEPS`` steps either side and from the cells of
the drones accepted so far, :func:`filmplan.simulate.evasive_route`) and tries the same
attempts on it (``rerouted``). It is what moves a drone out of the way of an actor
when the CBS route's last-moment dodge is not flyable from its state. A drone the loop
marks ``urgent`` (its CBS route has an actor faster than it arrive where the route just
had it) asks for the evasive route first, and falls back to its CBS route. The usual
reference (``REF_SPEED``, ``REF_ACCEL``) is too slow for such a drone to outrun the
actor, and as the boxes follow the reference they hold the flight behind it however
closely the QP tracks the schedule: hence the fast reference.

A drone for which none passes keeps flying the flight it was given at the previous
re-plan (``held``): certified then over its own horizon against the same actors, the
obstacles and every drone of that re-plan, and ending at rest; after its end it hovers.
Held drones are fixed first: an accepted drone that conflicts with a newly held one is
re-planned around it. The held flight is certified again now, hover included, against
the actors and the other held drones. Should that fail (an actor walking into the hover
spot, or running at a drone resting at its start), the drone gets out of the way in a
straight line if it can (``dash``, :meth:`FlightStage._dash`: from where it is to the
border of a free box, as fast as the QP's bounds allow, ranked by how long and how far
a point flying it stays clear of the actors, tracked on a finer spline); else it flies
the safest of its attempts that were flyable but failed their certificate, dashes
included (``escape``, ranked by :meth:`FlightStage._escape_rank`: how long it stays
clear of what cannot make way until the next re-plan, then of every drone planned so
far), when it ranks above the held flight. Either is marked ``certified=False`` when
it fails the re-check, and the plan's certificate and ``trajectory_sources
["uncertified"]`` count it: never silently. At the start every drone rests at its start
position, facing the actor it films first.

With ``yaw="needed"`` and ``reaim="flown"``, once every drone has its flight the
cameras are aimed once more (:meth:`FlightStage._reaim`). Each drone's yaw was chosen
while its flight was planned: on its reference, against the drones planned before it.
Now, drone by drone, it is chosen again on the positions the flight will fly, against
what every other camera films, with the shortest looks away of ``REAIM_LOOKS``. The new
yaw is kept when the cameras together then film more (actor, sample) pairs before the
next re-plan. Only the yaw changes, so the certificate (in the plane) still holds. A
camera that could film no pair nobody films then, whatever its yaw
(:func:`could_film_more`), cannot make them film more and is not aimed again.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from filmplan.collision import Certificate, ObstacleWorld, certify
from filmplan.grid import Grid
from filmplan.scene import Camera
from filmplan.smooth.aim import choose_targets, clear_frame, filmable, filmed
from filmplan.smooth.corridors import NoFreeBox, free_box
from filmplan.smooth.retime import retime
from filmplan.smooth.track import (
    VERTICAL,
    FlightBounds,
    TrackingWorkspace,
    sample_points,
    track_reference,
)
from filmplan.spline import PiecewisePolynomial

__all__ = [
    "CERT_DT",
    "FAST",
    "Aims",
    "Flight",
    "FlightStage",
    "Window",
    "border_cells",
    "dynamics_ok",
    "hover",
    "late_schedule",
    "stopping_point",
]

#: From a drone's reference (``(..., 2)`` [m]) to the actor it looks at per sample and,
#: with ``frame="group"``, the ``(n, ...)`` actors worth holding in the frame too.
Aim = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]]

#: QP samples per piece (both ends included).
SAMPLES = 3
#: Sample period of the certification [s].
CERT_DT = 0.05
#: Shortest look away from the assigned actor [s] (``planner.yaw: needed``).
LOOK_AWAY = 1.0
#: Shortest looks away [s] tried, in turn, when the cameras are aimed again on the flown
#: positions (``planner.reaim: flown``). Without the minimum a camera may glance at an
#: actor for a moment: worth it once the flown positions show that it films the actor.
REAIM_LOOKS = (LOOK_AWAY, 0.0)
#: Shares of the drone's bounds the reference uses. Its corridor boxes must stay within
#: reach of the QP's bounds (QP_SPEED, QP_ACCEL): a reference at 1.0 and 0.95 ran away
#: from the drones in dense scenes (10 drones, 10 actors, 15 %, 3 seeds: 54 instead of
#: 15 stretched flights of 300, coverage 0.703 instead of 0.752).
REF_SPEED, REF_ACCEL = 0.92, 0.6
#: How far the reference may cut a corner at the corner speed [m].
CORNER_DEVIATION = 0.25
#: Shares of the bounds the QP enforces at its samples: between samples a quintic's
#: acceleration overshot the sampled bound by up to 8.5 % on Table 1 scenes (3 samples a
#: step), its speed by far less; the dense check then rejects the rest.
QP_SPEED, QP_ACCEL = 0.995, 0.9
#: The same for the yaw rate, which nothing checks densely after the QP: with the whole
#: bound at the samples, the flown yaw rate overshot it by up to 3.7 % between them (18
#: shots, 2 / 4 and 10 / 10 drones / actors); with this share it stays within it.
QP_YAW_RATE = 0.95
#: Share of max_accel assumed for braking when predicting where a drone can stop.
BRAKE = 0.9
#: Extra shrink of the corridor beyond the drone radius [m] (between-sample bulge).
BOX_MARGIN = 0.02
#: Extra separation the QP asks for beyond what the certificate needs [m].
SEP_MARGIN = 0.05
#: Drones and actors whose surfaces come within this of the reference get half-planes [m].
NEAR = 1.0
#: An actor whose disc comes within THREAT [m] of a drone's disc within THREAT_TIME [s]
#: of the re-plan puts that drone first in the planning order.
THREAT, THREAT_TIME = 0.5, 2.0
#: Slower references tried when the QP's flights fail (time stretch), as speed shares.
STRETCH = (0.6, 0.3)
#: Tracking weight of the QP [1/s^6].
TRACK_WEIGHT = 2000.0
#: Straight flights out of an actor's way (``dash``): directions tried, cells the free
#: box around the drone's cell may grow per side, and how many of the best-ranked
#: references the QP tracks.
DASH_DIRECTIONS, DASH_GROW, DASH_TRIES = 16, 3, 3
#: Clearance [m] a point flying a dash's reference must keep from the actors' discs to
#: count as clear: what the QP's flight fell behind its reference when it first got a
#: drone away from an actor running at it (3 cm).
DASH_SLACK = 0.03
#: Share of the QP's speed and acceleration bounds a dash's reference uses: the inner
#: radius of the QP's octagon (inside the horizontal share of the bound), so it is
#: feasible in every direction.
DASH_SHARE = math.sqrt(1.0 - VERTICAL**2) * math.cos(math.pi / 8)
#: Shares of the drone's bounds (speed, acceleration) of the reference an urgent drone
#: tries before the slower ones: a dash's, the most the QP can follow in every
#: direction. The usual shares leave a drone at rest in a corridor too slow to outrun
#: an actor faster than it, and boxes that follow them keep it behind.
FAST = (DASH_SHARE * QP_SPEED, DASH_SHARE * QP_ACCEL)
#: Pieces per step of a dash's spline, and the QP's tracking weight for it [1/s^6].
DASH_SPLIT, DASH_TRACK_WEIGHT = 4, 2e5


@dataclass(frozen=True, slots=True, kw_only=True)
class Flight:
    """One drone's trajectory from one re-plan.

    Parameters
    ----------
    spline : PiecewisePolynomial
        ``D = 4`` (x, y, z [m], yaw [rad]) from the re-plan time to the horizon's end; at
        rest at its end (held after it).
    source : str
        ``"qp"``, ``"qp_scp"``, ``"stretched"``, ``"refined"``, ``"rerouted"`` (one of
        those on the evasive route, when none passed on the CBS route), ``"held"`` (the
        previous flight kept), ``"dash"`` (a straight flight out of an actor's way,
        flown instead of an unsafe held flight), ``"escape"`` (the safest failed
        attempt, flown instead of an unsafe held flight) or ``"start"`` (resting at the
        start, before the first re-plan).
    certified : bool
        Whether the flight passed the dynamics check and the certificate.
    """

    spline: PiecewisePolynomial
    source: str
    certified: bool = True


@dataclass(frozen=True, slots=True, kw_only=True)
class Window:
    """What the stage decided at one re-plan.

    Parameters
    ----------
    flights : tuple of Flight
        One per drone.
    timing : dict
        Seconds: ``qp`` (setup and solve, every attempt), ``refine`` (casadi), ``fcl``
        (certification) and ``total``.
    qp_solves : int
        QPs solved (every attempt).
    qp_status : dict
        OSQP statuses counted.
    refine_solves : int
        casadi/Ipopt refinements run (``planner.refine``; each an attempt).
    routes : tuple of tuple of int
        The route each flight follows: the CBS route, or the evasive one (``rerouted``).
    """

    flights: tuple[Flight, ...]
    timing: dict
    qp_solves: int
    qp_status: dict
    refine_solves: int
    routes: tuple[tuple[int, ...], ...]


def stopping_point(p: np.ndarray, v: np.ndarray, brake: float) -> np.ndarray:
    """Where a point at ``p`` [m] moving at ``v`` [m/s] stops, braking at ``brake`` [m/s^2]."""
    return p + v * np.linalg.norm(v) / (2.0 * brake)


def border_cells(grid: Grid, own: int, p: np.ndarray, reach: float) -> dict[int, float]:
    """Free 4-neighbours of cell ``own`` whose shared border ``p`` [m] comes within
    ``reach`` [m] of (or crosses), each with by how much: ``reach`` minus the gap [m].
    In the order -x, +x, -y, +y."""
    i, j = grid.cell(own)
    s = grid.cell_size
    fx, fy = p[0] - i * s, p[1] - j * s
    out: dict[int, float] = {}
    for di, dj, gap in ((-1, 0, fx), (1, 0, s - fx), (0, -1, fy), (0, 1, s - fy)):
        ii, jj = i + di, j + dj
        if gap < reach and 0 <= ii < grid.width and 0 <= jj < grid.height:
            if not grid.blocked[jj, ii]:
                out[grid.vertex(ii, jj)] = float(reach - gap)
    return out


def late_schedule(pts: np.ndarray, t0: float, dt: float, cell: float) -> np.ndarray:
    """Times [s] of a route ``pts[1:]`` (one point per step from ``t0``) flown from
    ``pts[0]``, off the route's first cell: the first cell is reached at full speed (one
    cell per step), and the delay is made up at the first wait.

    Examples
    --------
    >>> pts = np.array([[0.9, 0.5], [1.5, 0.5], [2.5, 0.5], [2.5, 0.5], [3.5, 0.5]])
    >>> late_schedule(pts, 0.0, 0.5, 1.0).round(3).tolist()
    [0.0, 0.3, 0.8, 1.0, 1.5]
    """
    moved = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12
    times = np.empty(len(pts))
    times[0] = t0
    times[1] = t0 + dt * min(1.0, float(np.linalg.norm(pts[1] - pts[0])) / cell)
    for i in range(2, len(pts)):
        times[i] = max(t0 + (i - 1) * dt, times[i - 1] + (dt if moved[i - 1] else 0.0))
    return times


def _rest_to_rest(length: float, speed: float, accel: float, t: np.ndarray) -> np.ndarray:
    """Distance [m] covered at times ``t`` [s] (from 0) by the fastest straight move of
    ``length`` [m] from rest to rest at ``speed`` [m/s] and ``accel`` [m/s^2]."""
    t = np.asarray(t, dtype=float)
    v = min(speed, float(np.sqrt(length * accel)))  # peak speed
    t_acc = v / accel
    t_cruise = (length - v * t_acc) / v
    brake = np.clip(t - t_acc - t_cruise, 0.0, t_acc)
    covered = (
        0.5 * accel * np.minimum(t, t_acc) ** 2
        + v * np.clip(t - t_acc, 0.0, t_cruise)
        + v * brake
        - 0.5 * accel * brake**2
    )
    return np.minimum(covered, length)


def _safety(cert: Certificate, radius: float) -> tuple[float, float]:
    """How safe a flight is, larger is safer: the time [s] of its first violation
    (``inf`` without), then its smallest clearance [m] to obstacles, actors or drones.
    A flight that stays clear longer leaves the next re-plan time to do better."""
    first = min((v.t for v in cert.violations), default=np.inf)
    gap = min(
        cert.min_obstacle_clearance,
        cert.min_actor_clearance,
        cert.min_drone_separation - 2 * radius,
    )
    return float(first), float(gap)


def hover(t0: float, t1: float, state: np.ndarray) -> PiecewisePolynomial:
    """At rest at ``state`` (``(4,)`` x, y, z, yaw) over ``[t0, t1]``."""
    coeffs = np.zeros((1, 4, 6))
    coeffs[0, :, 0] = state
    return PiecewisePolynomial(breaks=np.array([t0, t1]), coeffs=coeffs)


def _tail(spline: PiecewisePolynomial, t0: float, t1: float) -> PiecewisePolynomial:
    """``spline`` restricted to ``[t0, ...]`` (``t0`` a break) and held at rest to ``t1``."""
    k = int(np.searchsorted(spline.breaks, t0 - 1e-9))
    if k >= spline.pieces or abs(spline.breaks[k] - t0) > 1e-6:
        part = hover(t0, t1, spline(t0))
    else:
        part = PiecewisePolynomial(breaks=spline.breaks[k:], coeffs=spline.coeffs[k:])
        part = PiecewisePolynomial(
            breaks=np.concatenate([[t0], part.breaks[1:]]), coeffs=part.coeffs
        )
    if part.t1 < t1 - 1e-9:
        part = part.concatenate(hover(part.t1, t1, spline(part.t1)))
    return part


def dynamics_ok(
    spline: PiecewisePolynomial,
    max_speed: float,
    max_accel: float,
    altitude: tuple[float, float],
    *,
    per_piece: int = 24,
) -> bool:
    """Speed and acceleration norms (x, y, z) and altitude within bounds, densely sampled."""
    s = np.linspace(0.0, 1.0, per_piece, endpoint=False)
    t = (spline.breaks[:-1, None] + np.diff(spline.breaks)[:, None] * s[None, :]).ravel()
    t = np.append(t, spline.t1)
    v = spline.derivative(1)(t)[:, :3]
    a = spline.derivative(2)(t)[:, :3]
    z = spline(t)[:, 2]
    return bool(
        np.all(np.linalg.norm(v, axis=1) <= max_speed)
        and np.all(np.linalg.norm(a, axis=1) <= max_accel)
        and np.all(z >= altitude[0] - 1e-9)
        and np.all(z <= altitude[1] + 1e-9)
    )


@dataclass(frozen=True, slots=True)
class Aims:
    """What each drone flies at and films in a window (``(m,)`` arrays).

    Attributes
    ----------
    z_target : numpy.ndarray
        Altitude to fly at [m].
    look_at : numpy.ndarray
        The actor each drone films (-1: the nearest).
    film_distance : numpy.ndarray
        Horizontal distance of the drone's viewpoint from its actor [m] (the
        refinement's filming objective; unused without an actor).
    """

    z_target: np.ndarray
    look_at: np.ndarray
    film_distance: np.ndarray


@dataclass(frozen=True, slots=True)
class _Horizon:
    """One window: its times and what the actors do in it."""

    t0: float
    t1: float
    steps: int
    #: ``(P, S)`` the QP's sample times [s].
    ts: np.ndarray
    #: ``(T,)`` the certification times [s].
    tc: np.ndarray
    actors_at: Callable[[np.ndarray], np.ndarray]
    #: ``(n, P, S, 2)`` and ``(n, T, 2)`` actor positions at ``ts`` and ``tc`` [m].
    actors_s: np.ndarray
    actors_c: np.ndarray
    #: ``(n, T, 3)`` time and position, what the certifier takes.
    actors_cert: np.ndarray
    actor_radii: np.ndarray

    def cert_samples(self, spline: PiecewisePolynomial) -> np.ndarray:
        """``(T, 4)`` time and position of ``spline`` at the certification times."""
        return np.column_stack([self.tc, spline(self.tc)[:, :3]])

    def xy(self, spline: PiecewisePolynomial) -> np.ndarray:
        """``(P, S, 2)`` positions of ``spline`` at the QP's samples."""
        return spline(self.ts.ravel())[:, :2].reshape(self.ts.shape + (2,))


@dataclass(frozen=True, slots=True)
class _Drone:
    """What one drone starts from and films in a window."""

    index: int
    #: ``(3, 4)`` position, velocity and acceleration at the window's start.
    state: np.ndarray
    z_target: float
    #: The actor it films (-1: the nearest), and from how far [m].
    look_at: int
    film_distance: float

    @classmethod
    def of(cls, d: int, state: np.ndarray, aims: Aims) -> _Drone:
        """Drone ``d`` starting from ``state`` with its entries of ``aims``."""
        return cls(
            d, state, float(aims.z_target[d]), int(aims.look_at[d]), float(aims.film_distance[d])
        )


@dataclass(slots=True)
class _Tally:
    """What one window's solves cost: seconds per solver, QP statuses, QP solves and
    refinements (Ipopt solves)."""

    timing: dict[str, float] = field(default_factory=lambda: {"qp": 0.0, "refine": 0.0, "fcl": 0.0})
    status: dict[str, int] = field(default_factory=dict)
    solves: int = 0
    refines: int = 0

    def qp(self, res_status: str, seconds: float) -> None:
        self.timing["qp"] += seconds
        self.status[res_status] = self.status.get(res_status, 0) + 1
        self.solves += 1


#: An accepted flight with its certification samples and its QP-sample positions.
_Accepted = tuple["Flight", np.ndarray, np.ndarray]


def _accept(h: _Horizon, flight: Flight) -> _Accepted:
    """``flight`` with what the drones after it are checked against and keep clear of."""
    return flight, h.cert_samples(flight.spline), h.xy(flight.spline)


def could_film_more(
    grid: Grid, camera: Camera, xy: np.ndarray, actors: np.ndarray, taken: np.ndarray
) -> bool:
    """Whether a camera at ``xy`` (``(K, 2)`` [m]) could film, by range and sight line
    (any yaw), an (actor, sample) pair outside ``taken`` (``(n, K)`` bool, the pairs
    filmed already); ``actors`` is ``(n, K, 2)``. When it cannot, no yaw of it makes
    the cameras film more."""
    return bool((filmable(grid, camera, xy, actors) & ~taken).any())


def _stacked_xy(accepted: dict[int, _Accepted], ts: np.ndarray) -> np.ndarray:
    """``(k, P, S, 2)``: the accepted drones' positions at the QP's samples."""
    if not accepted:
        return np.zeros((0,) + ts.shape + (2,))
    return np.stack([accepted[j][2] for j in sorted(accepted)])


@dataclass(slots=True)
class FlightStage:
    """The continuous stage for one shot: its world, bounds and per-drone QP workspaces.

    Parameters
    ----------
    grid : Grid
    world : ObstacleWorld
        The grid's obstacles for fcl (built once).
    radius : float
        Drone radius [m].
    max_speed, max_accel : float
        The drones' bounds [m/s], [m/s^2].
    altitude : (float, float)
        Altitude band [m].
    max_yaw_rate : float
        Camera yaw-rate bound [rad/s].
    dt : float
        Step (and piece) duration [s].
    refine : str
        ``"off"`` (the planner's default), ``"repair"`` or ``"always"``
        (``planner.refine``).
    camera : Camera, optional
        With ``yaw="needed"``: the camera whose range the aim is chosen by.
    yaw : str
        ``"assigned"`` (the camera looks at the drone's actor) or ``"needed"`` (at each
        sample at the actor that most needs it, :mod:`filmplan.smooth.aim`).
    frame : str
        ``"centred"`` (the filmed actor in the middle of the shot), ``"clear"`` (turned
        by up to :data:`~filmplan.smooth.aim.FRAME_SHIFT` to keep the other drones out of
        the shot, :func:`~filmplan.smooth.aim.clear_frame`: those planned before on their
        new flights, the others on the flights they fly now; needs ``camera``) or
        ``"group"`` (turned by up to :data:`~filmplan.smooth.aim.GROUP_SHIFT` to hold
        first the most actors nobody films, then as ``"clear"``; with ``yaw="needed"``,
        as ``"clear"`` otherwise).
    """

    grid: Grid
    world: ObstacleWorld
    radius: float
    max_speed: float
    max_accel: float
    altitude: tuple[float, float]
    max_yaw_rate: float
    dt: float
    refine: str = "off"
    camera: Camera | None = None
    yaw: str = "assigned"
    frame: str = "centred"
    reaim: str = "planned"
    workspaces: dict[int, TrackingWorkspace] = field(default_factory=dict)
    dash_workspaces: dict[int, TrackingWorkspace] = field(default_factory=dict)
    reaim_workspaces: dict[int, TrackingWorkspace] = field(default_factory=dict)
    _boxes: dict[frozenset[int], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    # ----------------------------------------------------------------- geometry
    @property
    def bounds(self) -> FlightBounds:
        """The drones' altitude band and dynamic bounds."""
        return FlightBounds(self.altitude, self.max_speed, self.max_accel, self.max_yaw_rate)

    def _box(self, cells: frozenset[int]) -> tuple[np.ndarray, np.ndarray]:
        """The corridor box of ``cells`` (cached); raises :class:`NoFreeBox` when their
        bounding box is not free."""
        if cells not in self._boxes:
            self._boxes[cells] = free_box(self.grid, set(cells), self.radius + BOX_MARGIN)
        return self._boxes[cells]

    def sample_boxes(
        self, pts: np.ndarray, move: np.ndarray, start: np.ndarray, velocity: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-sample corridor bounds ``(lo, hi)``, ``move.shape`` [m].

        A sample on the reference segment ``pts[i] -> pts[j]`` (``move[..., :] = (i, j)``,
        see :func:`retime`) gets the free box around the bounding box of the two cells,
        which holds the whole segment; where the next sample is on another segment,
        the intersection with that segment's box, so two consecutive samples always
        share a box and the chord between them stays in free space. The first segment
        starts near the drone's position ``start``, which may be off-centre and in
        another cell: its box also takes the drone's cell and the free neighbour cells
        the drone or its stopping point (moving at ``velocity``) is near, when their
        bounding box is free, and always holds the drone.

        Raises
        ------
        NoFreeBox
            If a segment's own two cells have no free box: the reference pulls a route
            straight only through free boxes (:meth:`_shortcut`), so that is a defect.
        """
        grid = self.grid
        cells = self._cells(pts)
        flat = move.reshape(-1, 2)
        boxes = {}
        for i, j in {(int(i), int(j)) for i, j in flat}:
            pair = frozenset((cells[i], cells[j]))
            if i == 0:
                own = grid.vertex(*grid.cell_of(float(start[0]), float(start[1])))
                stop = stopping_point(start, velocity, BRAKE * self.max_accel)
                reach = self.radius + BOX_MARGIN
                near = frozenset(border_cells(grid, own, start, reach)) | frozenset(
                    border_cells(grid, own, stop, reach)
                )
                lo, hi = self._box(pair)  # free: the reference only shortcuts free boxes
                for extra in (near | {own}, frozenset({own})):
                    try:
                        lo, hi = self._box(pair | extra)
                        break
                    except NoFreeBox:
                        continue  # the extra cells' bounding box is not free: fewer
                boxes[i, j] = (np.minimum(lo, start), np.maximum(hi, start))
            else:
                boxes[i, j] = self._box(pair)
        keys = [(int(i), int(j)) for i, j in flat]
        lo = np.array([boxes[k][0] for k in keys])
        hi = np.array([boxes[k][1] for k in keys])
        change = np.nonzero(np.any(flat[1:] != flat[:-1], axis=1))[0]
        lo[change] = np.maximum(lo[change], lo[change + 1])
        hi[change] = np.minimum(hi[change], hi[change + 1])
        return lo.reshape(move.shape), hi.reshape(move.shape)

    def reference(
        self,
        pts: np.ndarray,
        step_t: np.ndarray,
        ts: np.ndarray,
        state: np.ndarray,
        pace: tuple[float, float] = (REF_SPEED, REF_ACCEL),
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the tracking QP follows at the sample times ``ts``, and its boxes.

        The route ``pts`` (``(K + 1, 2)`` [m], row 0 where the drone is) pulled straight
        through free boxes and retimed (:func:`retime`) at ``pace``, shares of the
        drone's speed and acceleration bounds, from the drone's speed along its first
        move (``state``: ``(3, 4)`` position, velocity, acceleration at ``step_t[0]``);
        its per-sample corridor boxes (:meth:`sample_boxes`). At the usual pace
        (``REF_SPEED``, ``REF_ACCEL``) the QP tracks the route's own schedule ``step_t``
        instead, inside the retimed reference's boxes.

        Returns
        -------
        track_xy, lo, hi : numpy.ndarray
            ``ts.shape + (2,)`` each: the positions to track and the boxes' bounds [m].
        """
        v0 = state[1, :2]
        first = pts[1] - pts[0] if len(pts) > 1 else np.zeros(2)
        norm = float(np.linalg.norm(first))
        start_speed = max(0.0, float(v0 @ first) / norm) if norm > 1e-9 else 0.0
        speed = pace[0] * self.max_speed
        ref_xy, move = retime(
            pts,
            step_t,
            ts,
            speed=speed,
            accel=pace[1] * self.max_accel,
            start_speed=min(start_speed, speed),
            corner_deviation=CORNER_DEVIATION,
            shortcut=self._shortcut(self._cells(pts)),
        )  # (P, S, 2)
        lo, hi = self.sample_boxes(pts, move, state[0, :2], state[1, :2])
        if pace == (REF_SPEED, REF_ACCEL):
            ref_xy = np.stack([np.interp(ts, step_t, pts[:, c]) for c in (0, 1)], axis=-1)
        return ref_xy, lo, hi

    def _cells(self, pts: np.ndarray) -> list[int]:
        return [self.grid.vertex(*self.grid.cell_of(float(x), float(y))) for x, y in pts]

    def _shortcut(self, cells: list[int]) -> Callable[[int, int], bool]:
        """Whether the bounding box of ``cells[i]`` and ``cells[j]`` is all free."""
        grid = self.grid

        def free(i: int, j: int) -> bool:
            (i0, j0), (i1, j1) = grid.cell(cells[i]), grid.cell(cells[j])
            rows = slice(min(j0, j1), max(j0, j1) + 1)
            cols = slice(min(i0, i1), max(i0, i1) + 1)
            return not grid.blocked[rows, cols].any()

        return free

    # ----------------------------------------------------------------- one re-plan
    def window(
        self,
        t0: float,
        steps: int,
        routes: Sequence[Sequence[int]],
        states: np.ndarray,
        previous: Sequence[Flight],
        aims: Aims,
        actors_at: Callable[[np.ndarray], np.ndarray],
        actor_radii: np.ndarray,
        reroute: Callable[[int, list[frozenset[int]]], Sequence[int] | None] | None = None,
        urgent: Sequence[bool] | None = None,
        committed: int | None = None,
    ) -> Window:
        """Plan and certify every drone's flight for the horizon ``[t0, t0 + steps dt]``.

        Parameters
        ----------
        t0 : float
            Re-plan time [s] (a step time).
        steps : int
            Horizon length in steps (pieces).
        routes : sequence of sequence of int
            Per drone the CBS route, ``steps + 1`` vertices (row 0 the drone's cell).
        states : numpy.ndarray
            ``(m, 3, 4)`` position, velocity and acceleration (x, y, z, yaw) at ``t0``.
        previous : sequence of Flight
            The flights being flown (the fallback).
        aims : Aims
            Each drone's altitude and the actor it films, from how far.
        actors_at : callable
            ``times -> (n, ..., 2)`` actor positions [m].
        actor_radii : numpy.ndarray
            ``(n,)`` [m].
        reroute : callable, optional
            ``(d, occupied) -> route or None``: an evasive route for drone ``d`` (``steps
            + 1`` vertices from its cell) that avoids ``occupied[k]``, the cells the
            drones accepted so far are in at step ``k``. Asked for a drone none of whose
            attempts passes on its CBS route, before it is held.
        urgent : sequence of bool, optional
            Per drone: whether its CBS route keeps it within reach of an actor faster
            than it (see :func:`filmplan.simulate.run_online`); such a drone asks for
            the evasive route first and falls back to its CBS route.
        committed : int, optional
            Steps flown before the next re-plan (default: all ``steps``); an escape's
            violations after them rank below the ones before (:meth:`_escape_rank`).

        Returns
        -------
        Window
        """
        clock = time.perf_counter()
        m, dt = len(routes), self.dt
        t1 = t0 + steps * dt
        t_next = t0 + (steps if committed is None else committed) * dt
        ts = t0 + dt * (np.arange(steps)[:, None] + sample_points(SAMPLES)[None, :])
        n_c = int(round((t1 - t0) / CERT_DT))
        tc = t0 + (t1 - t0) * np.arange(n_c + 1) / n_c
        actors_c = np.asarray(actors_at(tc))  # (n, T, 2)
        h = _Horizon(
            t0=t0,
            t1=t1,
            steps=steps,
            ts=ts,
            tc=tc,
            actors_at=actors_at,
            actors_s=np.asarray(actors_at(ts)),
            actors_c=actors_c,
            actors_cert=np.concatenate(
                [np.broadcast_to(tc[None, :, None], actors_c.shape[:2] + (1,)), actors_c],
                axis=2,
            ),
            actor_radii=actor_radii,
        )
        tally = _Tally()
        accepted: dict[int, _Accepted] = {}
        holds: set[int] = set()
        step_t = t0 + dt * np.arange(steps + 1)
        used_routes = [tuple(int(v) for v in r) for r in routes]
        queue = self._by_threat(states, tc, actors_c, actor_radii)
        seen: dict[int, tuple[PiecewisePolynomial, np.ndarray]] = {}
        # Where the drones not planned yet will be, for keeping them out of the shots:
        # on the flights they fly now.
        guess = None
        if self.frame in ("clear", "group") and self.camera is not None:
            guess = np.stack(
                [
                    _tail(f.spline, t0, t1)(ts.ravel())[:, :2].reshape(ts.shape + (2,))
                    for f in previous
                ]
            )
        while queue:
            d = queue.pop(0)
            drone = _Drone.of(d, states[d], aims)
            flight, route = None, routes[d]
            flyable: list[PiecewisePolynomial] = []
            if d not in holds:
                others_xy = _stacked_xy(accepted, ts)
                check = partial(self._check, h, d, among=accepted, tally=tally)
                aim = self._aim(h, drone, accepted, aims.look_at, seen)
                shot = None
                if guess is not None:
                    later = [j for j in range(m) if j != d and j not in accepted]
                    shot = np.concatenate([others_xy, guess[later]])
                # A drone whose route an actor faster than it runs over right behind it
                # tries the evasive route first: it leaves sooner.
                fast = urgent is not None and bool(urgent[d])
                order = ["evasive", "route"] if fast else ["route", "evasive"]
                plan_on = partial(
                    self._plan_one,
                    h,
                    drone,
                    check=check,
                    tally=tally,
                    fast=fast,
                    aim=aim,
                    shot=shot,
                )
                for way in order:
                    if way == "route":
                        flight, more = plan_on(routes[d], others_xy)
                        flyable += more
                    elif reroute is not None:
                        occupied = self._occupied(
                            [a[0].spline for a in accepted.values()], t0, steps
                        )
                        alt = reroute(d, occupied)
                        if alt is not None and tuple(alt) != tuple(routes[d]):
                            flight, more = plan_on(alt, others_xy)
                            flyable += more
                            if flight is not None:
                                flight, route = replace(flight, source="rerouted"), alt
                    if flight is not None:
                        break
            used_routes[d] = tuple(int(v) for v in route)
            if flight is None:
                holds.add(d)
                spline = _tail(previous[d].spline, t0, t1)
                ok = dynamics_ok(spline, self.max_speed, self.max_accel, self.altitude)
                holds_only = {j: v for j, v in accepted.items() if j in holds}
                cert = self._check(h, d, spline, among=holds_only, tally=tally) if ok else None
                flight = Flight(
                    spline=spline, source="held", certified=cert is not None and cert.ok
                )
                if not flight.certified:
                    # The held flight is unsafe: get out of the way in a straight line,
                    # else fly the safest flyable attempt, when it is safer than holding.
                    # Like the held flight they are checked against the held drones; the
                    # accepted ones are re-planned below.
                    dash, more = self._dash(
                        h,
                        drone,
                        [accepted[j][0].spline for j in sorted(accepted)],
                        partial(self._check, h, d, among=holds_only, tally=tally),
                        tally,
                    )
                    flyable += more
                    if dash is not None:
                        flight = dash
                        used_routes[d] = tuple(self._cells(dash.spline(step_t)[:, :2]))
                if not flight.certified and flyable:
                    rank = partial(
                        self._escape_rank, h, d, holds_only, accepted, tally, until=t_next
                    )
                    (score, ok), best = max(((rank(f), f) for f in flyable), key=lambda r: r[0])
                    if cert is None or score > rank(spline)[0]:
                        flight = Flight(spline=best, source="escape", certified=ok)
                # Accepted drones that conflict with the held one are planned again.
                accepted[d] = _accept(h, flight)
                for j in sorted(accepted):
                    if j in holds:
                        continue
                    cert = self._check(
                        h, j, accepted[j][0].spline, among={d: accepted[d]}, tally=tally
                    )
                    if not cert.ok:
                        del accepted[j]
                        queue.append(j)
            else:
                accepted[d] = _accept(h, flight)
        if self.reaim == "flown":
            self._reaim(h, states, aims, accepted, t_next, tally)
        flights = tuple(accepted[d][0] for d in range(m))
        tally.timing["total"] = time.perf_counter() - clock
        return Window(
            flights=flights,
            timing=tally.timing,
            qp_solves=tally.solves,
            qp_status=tally.status,
            refine_solves=tally.refines,
            routes=tuple(used_routes),
        )

    def _escape_rank(
        self,
        h: _Horizon,
        d: int,
        fixed: dict[int, _Accepted],
        planned: dict[int, _Accepted],
        tally: _Tally,
        flight: PiecewisePolynomial,
        *,
        until: float,
    ) -> tuple[tuple[float, float, float], bool]:
        """How good ``flight`` is as drone ``d``'s escape (larger is better), and whether
        it passes against the world, the actors and the held drones ``fixed``: first how
        long it stays clear of those, counted up to ``until`` (the next re-plan can move
        it again); then its :func:`_safety` against every drone ``planned`` so far,
        which could make way, but with fewer flights left (docs/trajectories.md)."""
        held = self._check(h, d, flight, among=fixed, tally=tally)
        everyone = self._check(h, d, flight, among=planned, tally=tally)
        return (min(_safety(held, self.radius)[0], until), *_safety(everyone, self.radius)), held.ok

    def _aim(
        self,
        h: _Horizon,
        drone: _Drone,
        accepted: dict[int, _Accepted],
        look_at: np.ndarray,
        seen: dict[int, tuple[PiecewisePolynomial, np.ndarray]],
        look_away: float = LOOK_AWAY,
    ) -> Aim | None:
        """With ``yaw="needed"``, the map from a reference of ``drone`` to the actor to
        look at per sample (:func:`filmplan.smooth.aim.choose_targets`, looks away from
        its own actor at least ``look_away`` [s] long), given what the ``accepted``
        flights film (``seen`` caches it per drone and flight), and with
        ``frame="group"`` the actors worth holding in the frame there too (those it could
        film and no accepted flight films; ``None`` otherwise)."""
        cam = self.camera
        if self.yaw != "needed" or cam is None or not len(h.actors_s):
            return None
        n = len(h.actors_s)
        taken = np.zeros((n,) + h.ts.shape, dtype=bool)
        for j, (flight, _, _) in accepted.items():
            if j != drone.index:
                taken |= self._films(h, flight.spline, j, seen)
        assigned = np.isin(np.arange(n), look_at)
        actors = h.actors_s.reshape(n, -1, 2)
        taken = taken.reshape(n, -1)
        min_run = max(1, round(look_away * SAMPLES / self.dt))
        own, group = drone.look_at, self.frame == "group"

        def targets(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
            flat = xy.reshape(-1, 2)
            can = filmable(self.grid, cam, flat, actors)
            pick = choose_targets(own, can, taken, assigned, flat, actors, min_run=min_run)
            want = (can & ~taken).reshape((n,) + xy.shape[:-1]) if group else None
            return pick.reshape(xy.shape[:-1]), want

        return targets

    def _films(
        self,
        h: _Horizon,
        spline: PiecewisePolynomial,
        d: int,
        seen: dict[int, tuple[PiecewisePolynomial, np.ndarray]],
    ) -> np.ndarray:
        """``(n, P, S)``: which actors drone ``d`` flying ``spline`` films at the QP's
        samples, by the coverage rule (:func:`filmplan.smooth.aim.filmed`); ``seen``
        caches it per drone for the spline last asked about."""
        if d not in seen or seen[d][0] is not spline:
            pose = spline(h.ts.ravel())[:, [0, 1, 3]].reshape(h.ts.shape + (3,))
            assert self.camera is not None
            seen[d] = (spline, filmed(self.grid, self.camera, pose, h.actors_s))
        return seen[d][1]

    def _reaim(
        self,
        h: _Horizon,
        states: np.ndarray,
        aims: Aims,
        accepted: dict[int, _Accepted],
        t_next: float,
        tally: _Tally,
    ) -> None:
        """Aim every camera once more on its flown positions (module notes), in place.

        Drone by drone, in index order, and for each shortest look away of
        ``REAIM_LOOKS``: targets and frame as while planning (:meth:`_aim`,
        :meth:`_yaw`), now on the flight's own positions, against every other drone's
        flight. The yaw is the QP's (same bounds, from the same state) tracking that
        yaw, the flight's position kept. It replaces the yaw when the cameras then film
        more (actor, sample) pairs at the QP's samples before ``t_next``. Held, dash
        and escape flights keep theirs, and so does a camera that could film no pair
        left out (:func:`could_film_more`)."""
        if self.yaw != "needed" or self.camera is None or not len(h.actors_s):
            return
        m, n = len(accepted), len(h.actors_s)
        committed = h.ts < t_next - 1e-9  # (P, S)
        seen: dict[int, tuple[PiecewisePolynomial, np.ndarray]] = {}
        for d in range(m):
            if accepted[d][0].source in ("held", "dash", "escape"):
                continue
            others = {j: accepted[j] for j in range(m) if j != d}
            taken = np.zeros((n,) + h.ts.shape, dtype=bool)
            for j, (flight, _, _) in others.items():
                taken |= self._films(h, flight.spline, j, seen)
            # The re-aim keeps x, y, z, so the positions are those of the first flight.
            xy = accepted[d][2]
            # What the cameras film before the next re-plan, with this one's yaw now.
            filmed_now = (self._films(h, accepted[d][0].spline, d, seen) | taken)[:, committed]
            if not could_film_more(
                self.grid, self.camera, xy[committed], h.actors_s[:, committed], filmed_now
            ):
                continue
            drone = _Drone.of(d, states[d], aims)
            shot = np.stack([xy for _, _, xy in others.values()]) if others else None
            ws = self.reaim_workspaces.setdefault(d, TrackingWorkspace())
            z = accepted[d][0].spline(h.ts.ravel())[:, 2:3].reshape(h.ts.shape + (1,))
            for look_away in REAIM_LOOKS:
                flight, cert, _ = accepted[d]
                aim = self._aim(h, drone, others, aims.look_at, seen, look_away)
                assert aim is not None
                targets, want = aim(xy)
                yaw = self._yaw(
                    xy,
                    drone.state,
                    drone.look_at,
                    h.actors_s,
                    targets,
                    others=shot if self.frame in ("clear", "group") else None,
                    camera=self.camera,
                    want=want,
                )
                ref = np.concatenate([xy, z, yaw[..., None]], axis=-1)
                fit = self._solve(h.t0, ref, xy - NEAR, xy + NEAR, drone.state, None, ws, tally)
                old = flight.spline
                if fit is None or fit.coeffs.shape != old.coeffs.shape:
                    continue
                if not np.array_equal(fit.breaks, old.breaks):
                    continue
                coeffs = np.array(old.coeffs)
                coeffs[:, 3] = fit.coeffs[:, 3]
                spline = PiecewisePolynomial(breaks=old.breaks, coeffs=coeffs)
                mine = self._films(h, spline, d, {})
                now = (mine | taken)[:, committed]
                if now.sum() > filmed_now.sum():
                    accepted[d] = (replace(flight, spline=spline), cert, xy)
                    seen[d] = (spline, mine)
                    filmed_now = now

    def _check(
        self,
        h: _Horizon,
        d: int,
        spline: PiecewisePolynomial,
        *,
        among: dict[int, _Accepted],
        tally: _Tally,
    ) -> Certificate:
        """Whether (and by how much) drone ``d`` flying ``spline`` clears the world,
        the actors and the drones ``among`` (``d`` itself aside)."""
        c0 = time.perf_counter()
        others = [among[j][1] for j in sorted(among) if j != d]
        stack = np.stack([h.cert_samples(spline)] + others)
        cert = certify(
            self.world,
            stack,
            self.radius,
            h.actors_cert,
            h.actor_radii,
            margin=self.max_accel * CERT_DT**2 / 4.0,
            focus=0,
            planar=True,
        )
        tally.timing["fcl"] += time.perf_counter() - c0
        return cert

    def _by_threat(
        self, states: np.ndarray, tc: np.ndarray, actors_c: np.ndarray, actor_radii: np.ndarray
    ) -> list[int]:
        """Drones in planning order: first those an actor will reach soonest (its disc
        within ``THREAT`` of the drone's disc where the drone is now, within
        ``THREAT_TIME``), then the others, each group by index. A drone about to be run
        over has the fewest flights left; the drones planned after it give way."""
        soon = tc <= tc[0] + THREAT_TIME
        if not len(actors_c) or not soon.any():
            return list(range(len(states)))
        near = actors_c[:, soon]  # (n, T', 2)
        order = []
        for d, xy in enumerate(states[:, 0, :2]):
            gap = np.linalg.norm(near - xy, axis=-1) - np.asarray(actor_radii)[:, None]
            hit = np.nonzero((gap - self.radius < THREAT).any(axis=0))[0]
            order.append((float(tc[hit[0]]) if len(hit) else np.inf, d))
        return [d for _, d in sorted(order)]

    def _occupied(
        self, splines: Sequence[PiecewisePolynomial], t0: float, steps: int
    ) -> list[frozenset[int]]:
        """Per step ``k`` of the horizon, the cells ``splines`` are in at ``t0 + k dt`` and
        half a step either side."""
        ts = t0 + self.dt * np.arange(-0.5, steps + 0.75, 0.5)
        cells = [self._cells(sp(np.clip(ts, t0, t0 + steps * self.dt))[:, :2]) for sp in splines]
        return [
            frozenset(c[i] for c in cells for i in (2 * k, 2 * k + 1, 2 * k + 2))
            for k in range(steps + 1)
        ]

    def _plan_one(
        self,
        h: _Horizon,
        drone: _Drone,
        route: Sequence[int],
        others_xy: np.ndarray,
        check: Callable[[PiecewisePolynomial], Certificate],
        tally: _Tally,
        *,
        fast: bool = False,
        aim: Aim | None = None,
        shot: np.ndarray | None = None,
    ) -> tuple[Flight | None, list[PiecewisePolynomial]]:
        """The first of the attempts (module notes) that passes both checks, or None;
        and the attempts that passed the dynamics check but not the certificate (with
        the flight that ignores the other drones ``others_xy``), for an escape. With
        ``fast`` (an urgent drone) ``qp`` and ``qp_scp`` are tried once more, before the
        slower references, with the reference and its boxes at ``FAST`` shares of the
        bounds. ``aim`` maps a reference ``(P, S, 2)`` to the actor to look at per
        sample (default: ``look_at``); ``shot`` (``(k, P, S, 2)``) are the other drones
        to keep out of the shot, with ``frame="clear"``."""
        grid, dt = self.grid, self.dt
        t0, steps, ts, state = h.t0, h.steps, h.ts, drone.state
        actors_s, actor_radii = h.actors_s, h.actor_radii
        look_at, timing = drone.look_at, tally.timing
        step_t = t0 + dt * np.arange(steps + 1)
        pts = np.array([grid.center(int(v)) for v in route], dtype=float)
        if grid.vertex(*grid.cell_of(float(state[0, 0]), float(state[0, 1]))) == route[0]:
            pts[0] = state[0, :2]
        else:
            # The search started from a neighbour cell (the one the drone is heading
            # into, or a free one): the route's schedule is late by the time the drone
            # takes to fly there, and makes it up at the route's waits.
            pts = np.concatenate([state[None, 0, :2], pts])
            step_t = late_schedule(pts, t0, dt, grid.cell_size)
        ws = self.workspaces.setdefault(drone.index, TrackingWorkspace())
        # (source, (speed share, accel share) of the reference); the usual one is
        # tracked with the route's schedule, the others as they are.
        usual = (REF_SPEED, REF_ACCEL)
        attempts = [("qp", usual), ("qp_scp", usual)]
        if fast:
            attempts += [("qp", FAST), ("qp_scp", FAST)]
        attempts += [("stretched", (f * REF_SPEED, REF_ACCEL)) for f in STRETCH]
        if self.refine == "always":
            attempts = [("refined", usual)] + attempts
        elif self.refine == "repair":
            attempts = attempts + [("refined", usual)]
        last: PiecewisePolynomial | None = None
        flyable: list[PiecewisePolynomial] = []
        boxes: dict[tuple[float, float], tuple[np.ndarray, ...]] = {}
        for source, pace in attempts:
            if pace not in boxes:
                track_xy, lo, hi = self.reference(pts, step_t, ts, state, pace)
                targets, want = (None, None) if aim is None else aim(track_xy)
                ref = np.concatenate(
                    [
                        track_xy,
                        np.full(ts.shape + (1,), drone.z_target),
                        self._yaw(
                            track_xy,
                            state,
                            look_at,
                            actors_s,
                            targets,
                            others=shot,
                            camera=self.camera,
                            want=want,
                        )[..., None],
                    ],
                    axis=-1,
                )
                boxes[pace] = (ref, lo, hi)
            ref, lo, hi = boxes[pace]
            if source == "qp":
                last = None  # qp_scp linearises at the flight of its own reference
            if source == "refined":
                from filmplan.smooth.refine import Clearance, refine

                c0 = time.perf_counter()
                spline = refine(
                    t0,
                    dt,
                    ref,
                    lo,
                    hi,
                    state,
                    clear=Clearance(
                        others_xy,
                        np.full(len(others_xy), self.radius),
                        actors_s,
                        actor_radii,
                        self.radius,
                    ),
                    bounds=self.bounds.scaled(0.99, 0.99),
                    film=(look_at, drone.film_distance) if look_at >= 0 else None,
                    guess=last,
                    sep_margin=SEP_MARGIN,
                    near=NEAR,
                    track_weight=TRACK_WEIGHT,
                )
                timing["refine"] += time.perf_counter() - c0
                tally.refines += 1
            else:
                base = ref[..., :2]
                hp = None
                if source == "qp_scp":
                    if last is None:
                        # Linearise at the flight that ignores the others instead.
                        free = self._solve(t0, ref, lo, hi, state, None, ws, tally)
                        if free is None:
                            continue
                        last = free
                        if dynamics_ok(free, self.max_speed, self.max_accel, self.altitude):
                            flyable.append(free)
                    base = last(ts.ravel())[:, :2].reshape(base.shape)
                hp = self._halfplanes(base, others_xy, actors_s, actor_radii)
                if hp is None and source == "qp_scp":
                    continue  # the same problem as "qp"
                spline = self._solve(t0, ref, lo, hi, state, hp, ws, tally)
                if spline is not None:
                    last = spline
            if spline is None:
                continue
            if not dynamics_ok(spline, self.max_speed, self.max_accel, self.altitude):
                continue
            if not check(spline).ok:
                flyable.append(spline)
                continue
            return Flight(spline=spline, source=source), []
        return None, flyable

    def _dash_lanes(
        self, p0: np.ndarray
    ) -> tuple[np.ndarray, list[tuple[float, tuple[np.ndarray, np.ndarray]] | None]]:
        """The ``DASH_DIRECTIONS`` unit directions and, per direction, how far [m] and
        in which free box a drone at ``p0`` can dash along it (None: no box)."""
        grid = self.grid
        own = grid.vertex(*grid.cell_of(float(p0[0]), float(p0[1])))
        i0, j0 = grid.cell(own)
        angles = 2.0 * np.pi * np.arange(DASH_DIRECTIONS) / DASH_DIRECTIONS
        dirs = np.column_stack([np.cos(angles), np.sin(angles)])
        boxes: dict[frozenset[int], tuple[np.ndarray, np.ndarray] | None] = {}

        def box(cells: frozenset[int]) -> tuple[np.ndarray, np.ndarray] | None:
            if cells not in boxes:
                try:
                    lo, hi = free_box(
                        grid, set(cells), self.radius + BOX_MARGIN, max_grow=DASH_GROW
                    )
                    boxes[cells] = (np.minimum(lo, p0), np.maximum(hi, p0))
                except NoFreeBox:
                    boxes[cells] = None
            return boxes[cells]

        def room(e: np.ndarray, b: tuple[np.ndarray, np.ndarray]) -> float:
            """How far [m] the box ``b`` reaches from the drone along ``e``."""
            out = np.inf
            for c in (0, 1):
                if e[c] > 1e-12:
                    out = min(out, (b[1][c] - p0[c]) / e[c])
                elif e[c] < -1e-12:
                    out = min(out, (b[0][c] - p0[c]) / e[c])
            return float(out)

        # Per direction the box that reaches furthest along it: the free box grown from
        # the drone's cell and a cell 1 to DASH_GROW cells ahead, or from its cell alone.
        lanes = []
        for e in dirs:
            best: tuple[float, tuple[np.ndarray, np.ndarray]] | None = None
            for r in range(DASH_GROW, -1, -1):
                i, j = i0 + round(r * e[0]), j0 + round(r * e[1])
                if not grid.in_bounds(i, j):
                    continue
                b = box(frozenset({own, grid.vertex(i, j)}))
                if b is not None and (best is None or room(e, b) > best[0]):
                    best = (room(e, b), b)
            lanes.append(best)
        return dirs, lanes

    def _dash(
        self,
        h: _Horizon,
        drone: _Drone,
        others: list[PiecewisePolynomial],
        check: Callable[[PiecewisePolynomial], Certificate],
        tally: _Tally,
    ) -> tuple[Flight | None, list[PiecewisePolynomial]]:
        """A straight flight out of the actors' way (``dash``), or None; and the dashes
        that were flyable but failed their certificate.

        In each of ``DASH_DIRECTIONS`` directions the reference runs from the drone's
        position to the border of a free box, or half-way: of the boxes grown (by up
        to ``DASH_GROW`` cells a side) from the drone's cell and a cell 1 to
        ``DASH_GROW`` cells ahead, the one reaching furthest that way; one box for all
        samples, so every chord stays in free space. It goes as fast as the QP's
        bounds let a point go from rest to rest (``DASH_SHARE`` of them), level, then
        holds still. A point flying it is scored by how long it stays ``DASH_SLACK``
        clear of the actors' discs (the next re-plan can move it again), then by its
        smallest clearance until then; the ranking, not half-planes, keeps a dash off
        the actors (with this tracking weight, half-planes to an actor that close made
        OSQP stall). The QP tracks the best reference of each of the ``DASH_TRIES``
        best directions, with half-planes to the other drones, on pieces
        ``DASH_SPLIT`` to a step and with ``DASH_TRACK_WEIGHT``: a drone at rest 2 m
        ahead of an actor walking at it at 3.7 m/s fell 0.31 m behind its dash with
        the stage's usual weight, 0.14 m with one piece a step, 0.03 m with both, and
        only then cleared the actor.
        """
        split = DASH_SPLIT
        t0, steps, tc, state = h.t0, h.steps, h.tc, drone.state
        actors_c, actor_radii = h.actors_c, h.actor_radii
        p0 = state[0, :2]
        dirs, lanes = self._dash_lanes(p0)
        if all(lane is None for lane in lanes):
            return None, []  # the drone's centre is in a blocked cell: nothing to fly
        speed = DASH_SHARE * QP_SPEED * self.max_speed
        accel = DASH_SHARE * QP_ACCEL * self.max_accel
        need = np.asarray(actor_radii, dtype=float)[:, None] + self.radius + DASH_SLACK
        cands = []
        for n, (e, lane) in enumerate(zip(dirs, lanes, strict=True)):
            if lane is None:
                continue
            for share in (1.0, 0.5):
                length = lane[0] * share
                if length < 1e-6:
                    continue
                q = p0 + _rest_to_rest(length, speed, accel, tc - t0)[:, None] * e
                gap = (np.linalg.norm(actors_c - q[None], axis=-1) - need).min(
                    axis=0, initial=np.inf
                )
                hit = np.flatnonzero(gap < 0.0)
                until = float(tc[hit[0]]) if hit.size else np.inf
                clear = (
                    float(gap[: hit[0]].min(initial=np.inf))
                    if hit.size
                    else float(gap.min(initial=np.inf))
                )
                # Clear longest first (the next re-plan can move it again), then widest.
                cands.append((-until, -clear, n, share, length))
        cands.sort()
        picked: list[tuple[int, float]] = []  # the best length of the best directions
        for _, _, n, _, length in cands:
            if len(picked) < DASH_TRIES and all(n != k for k, _ in picked):
                picked.append((n, length))
        fine = self.dt / split
        ts = t0 + fine * (np.arange(steps * split)[:, None] + sample_points(SAMPLES)[None, :])
        actors_s = np.asarray(h.actors_at(ts))
        others_xy = (
            np.stack([sp(ts.ravel())[:, :2].reshape(ts.shape + (2,)) for sp in others])
            if others
            else np.zeros((0,) + ts.shape + (2,))
        )
        ws = self.dash_workspaces.setdefault(drone.index, TrackingWorkspace())
        flyable: list[PiecewisePolynomial] = []
        for n, length in picked:
            lane = lanes[n]
            assert lane is not None
            box_lo = np.broadcast_to(lane[1][0], ts.shape + (2,))
            box_hi = np.broadcast_to(lane[1][1], ts.shape + (2,))
            xy = p0 + _rest_to_rest(length, speed, accel, ts - t0)[..., None] * dirs[n]
            ref = np.concatenate(
                [
                    xy,
                    np.full(ts.shape + (1,), state[0, 2]),
                    self._yaw(xy, state, drone.look_at, actors_s)[..., None],
                ],
                axis=-1,
            )
            hp = self._halfplanes(xy, others_xy, actors_s[:0], actor_radii[:0])
            spline = self._solve(
                t0,
                ref,
                box_lo,
                box_hi,
                state,
                hp,
                ws,
                tally,
                dt=fine,
                track_weight=DASH_TRACK_WEIGHT,
            )
            if spline is None:
                continue
            if not dynamics_ok(spline, self.max_speed, self.max_accel, self.altitude):
                continue
            if check(spline).ok:
                return Flight(spline=spline, source="dash"), flyable
            flyable.append(spline)
        return None, flyable

    def _solve(
        self,
        t0: float,
        ref: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        state: np.ndarray,
        hp: np.ndarray | None,
        ws: TrackingWorkspace,
        tally: _Tally,
        *,
        dt: float | None = None,
        track_weight: float = TRACK_WEIGHT,
    ) -> PiecewisePolynomial | None:
        """The QP's flight tracking ``ref`` on pieces ``dt`` long (the stage's step by
        default) within the boxes ``lo``, ``hi`` and half-planes ``hp``, or None."""
        c0 = time.perf_counter()
        res = track_reference(
            t0,
            self.dt if dt is None else dt,
            ref,
            lo,
            hi,
            state,
            bounds=self.bounds.scaled(QP_SPEED, QP_ACCEL, QP_YAW_RATE),
            halfplanes=hp,
            track_weight=track_weight,
            workspace=ws,
        )
        tally.qp(res.status, time.perf_counter() - c0)
        return res.spline

    @staticmethod
    def _yaw(
        ref_xy: np.ndarray,
        state: np.ndarray,
        look_at: int,
        actors_s: np.ndarray,
        targets: np.ndarray | None = None,
        *,
        others: np.ndarray | None = None,
        camera: Camera | None = None,
        want: np.ndarray | None = None,
    ) -> np.ndarray:
        """Yaw towards the filmed (or the nearest) actor, or per sample towards
        ``targets`` (actor indices, ``ref_xy.shape[:-1]``), unwrapped from the current yaw;
        with ``others`` (``(k,) + ref_xy.shape``) and ``camera`` turned to keep them out
        of the shot, and with ``want`` (``(n,) + ref_xy.shape``) to hold those actors in
        it first (:func:`~filmplan.smooth.aim.clear_frame`)."""
        if not len(actors_s):
            return np.full(ref_xy.shape[:-1], state[0, 3])
        if targets is not None:
            target = np.take_along_axis(actors_s, targets[None, ..., None], axis=0)[0]
        elif look_at >= 0:
            target = actors_s[look_at]
        else:
            gaps = np.linalg.norm(actors_s - ref_xy[None], axis=-1)
            target = np.take_along_axis(actors_s, np.argmin(gaps, axis=0)[None, ..., None], axis=0)[
                0
            ]
        look = target - ref_xy
        bearing = np.arctan2(look[..., 1], look[..., 0])
        if others is not None and camera is not None:
            bearing = bearing + clear_frame(
                ref_xy, bearing, others, camera, actors=actors_s, want=want
            )
        bearing = bearing.ravel()
        return np.unwrap(np.concatenate([[state[0, 3]], bearing]))[1:].reshape(ref_xy.shape[:-1])

    def _halfplanes(
        self,
        base: np.ndarray,
        others_xy: np.ndarray,
        actors_s: np.ndarray,
        actor_radii: np.ndarray,
        slots: int = 2,
    ) -> np.ndarray | None:
        """``(P, S, slots, 3)`` half-planes ``n . p >= b`` away from the nearest others."""
        obs = [others_xy]
        need = [np.full(len(others_xy), 2.0 * self.radius)]
        if len(actors_s):
            obs.append(actors_s)
            need.append(self.radius + np.asarray(actor_radii, dtype=float))
        pos = np.concatenate(obs)  # (k, P, S, 2)
        if not len(pos):
            return None
        req = np.concatenate(need) + SEP_MARGIN  # (k,)
        rel = base[None] - pos
        dist = np.linalg.norm(rel, axis=-1)  # (k, P, S)
        slack = dist - req[:, None, None]
        near = slack < NEAR
        if not near.any():
            return None
        order = np.argsort(np.where(near, slack, np.inf), axis=0, kind="stable")[:slots]
        hp = np.zeros(base.shape[:2] + (slots, 3))
        for k in range(min(slots, len(pos))):
            idx = order[k]  # (P, S)
            sel = np.take_along_axis(near, idx[None], axis=0)[0]
            r = np.take_along_axis(rel, idx[None, ..., None], axis=0)[0]
            q = np.take_along_axis(pos, idx[None, ..., None], axis=0)[0]
            dd = np.linalg.norm(r, axis=-1)
            nrm = np.where(dd[..., None] > 1e-6, r / np.maximum(dd, 1e-6)[..., None], [1.0, 0.0])
            b = np.einsum("psc,psc->ps", nrm, q) + req[idx]
            hp[..., k, 0] = np.where(sel, nrm[..., 0], 0.0)
            hp[..., k, 1] = np.where(sel, nrm[..., 1], 0.0)
            hp[..., k, 2] = np.where(sel, b, 0.0)
        return hp
