"""The online loop: receding-horizon re-planning while the actors move.

Every ``time.replan_every`` seconds: predict the actors over ``time.horizon`` (their
waypoints are known, as the paper assumes), regenerate the viewpoints, re-assign drones
to viewpoints (actors may be swapped between drones), search collision-free routes from
the drones' current cells with CBS (a drone too fast to stop in its cell committed to
the one it flies into), turn the routes into certified, dynamically feasible
flights (:class:`filmplan.smooth.FlightStage`, ``planner.trajectory: smooth``, the
default) and fly them until the next re-plan, continuing from the state reached
(position, velocity and acceleration are continuous across re-plans).

``planner.trajectory: linear`` keeps the paper's model for comparison: a drone flies
straight between cell centres at constant speed within each step (instant turns and
stops: not dynamically feasible), and its camera yaw points at its actor.
"""

from __future__ import annotations

import logging
import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from filmplan.approach import Sights, approach_tracks
from filmplan.assign import (
    Assignment,
    assign_ilp,
    assign_ring_greedy,
    intercept_steps,
    missed_steps,
)
from filmplan.collision import ObstacleWorld
from filmplan.grid import UNREACHABLE, Grid
from filmplan.mapf import (
    GridEnvironment,
    MAPFResult,
    MoveTables,
    SearchStats,
    Status,
    solve_cbs,
    solve_prioritized,
    solve_with_fallback,
)
from filmplan.obstacles import Blocks, actor_blocks
from filmplan.scene import Actor, PlannerSettings, Scene
from filmplan.smooth import Aims, Flight, FlightStage, hover
from filmplan.smooth.aim import camera_yaw, start_yaws
from filmplan.smooth.stage import BOX_MARGIN, BRAKE, border_cells, stopping_point
from filmplan.spline import PiecewisePolynomial
from filmplan.viewpoints import ViewpointSet, make_viewpoints, ring_viewpoints, viewpoint_tracks

__all__ = [
    "Replan",
    "ViewpointRecord",
    "RouteRecord",
    "FlightRecord",
    "Execution",
    "goal_tracks",
    "run_online",
    "sample",
]

logger = logging.getLogger(__name__)

#: Sample period of plan.json [s] (10 Hz, spec/plan.md).
SAMPLE_DT = 0.1


@dataclass(frozen=True, slots=True, kw_only=True)
class ViewpointRecord:
    """How many viewpoints one re-plan made and kept (``replans[].viewpoints``).

    Attributes
    ----------
    candidates : int
        Lattice points generated.
    survived : int
        Points left after the filters (free space, camera range, line of sight).
    per_actor : list of int
        Survivors per actor.
    """

    candidates: int
    survived: int
    per_actor: list[int]


@dataclass(frozen=True, slots=True, kw_only=True)
class RouteRecord:
    """The route search of one re-plan (``replans[].mapf``).

    Attributes
    ----------
    solver : str
        Whose paths the routes are (``cbs``, ``lacam``, ``prioritized``).
    status : Status
        ``optimal``, ``fallback_lacam`` or ``fallback_prioritized``.
    fallback_from : Status or None
        The CBS outcome that made the loop fall back.
    soc, lower_bound : int or None
        Sum of costs and proven lower bound [steps].
    nodes_expanded, nodes_generated, low_level_expansions : int
        Counters of every search that ran (:meth:`SearchStats.total`).
    demoted : int
        Drones whose viewpoint track had to give way (:func:`goal_tracks`).
    runtime_s : float
        Wall-clock time of the searches [s].
    """

    solver: str
    status: Status
    fallback_from: Status | None
    soc: int | None
    lower_bound: int | None
    nodes_expanded: int
    nodes_generated: int
    low_level_expansions: int
    demoted: int
    runtime_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightRecord:
    """The flight stage of one re-plan (``replans[].trajectory``; smoothing only).

    Attributes
    ----------
    sources : dict
        Flights per source (``qp``, ``qp_scp``, ``stretched``, ``refined``,
        ``rerouted``, ``held``, ``dash``, ``escape``, ``start``).
    uncertified : int
        Flights that failed their re-check.
    qp_solves : int
        QP solves made.
    qp_status : dict
        OSQP statuses of those solves, counted.
    refine_solves : int
        casadi/Ipopt refinements run (``planner.refine``).
    """

    sources: dict[str, int]
    uncertified: int
    qp_solves: int
    qp_status: dict[str, int]
    refine_solves: int


@dataclass(frozen=True, slots=True, kw_only=True)
class Replan:
    """What one re-plan decided and what it cost.

    Parameters
    ----------
    t : float
        Time of the re-plan [s].
    assignment : Assignment
    viewpoints : ViewpointRecord
    mapf : RouteRecord
    timing : dict
        Seconds spent per stage: ``viewpoints``, ``assignment``, ``obstacles``, ``routes``,
        and with smoothing ``trajectory`` with its parts ``qp``, ``refine`` and ``fcl``.
    trajectory : FlightRecord or None
        With smoothing, the flight stage's record; None for linear flight.
    """

    t: float
    assignment: Assignment
    viewpoints: ViewpointRecord
    mapf: RouteRecord
    timing: dict
    trajectory: FlightRecord | None


@dataclass(frozen=True, slots=True, kw_only=True)
class Execution:
    """The executed shot on the discrete time grid.

    Parameters
    ----------
    routes : numpy.ndarray
        ``(m, K + 1)`` vertices per step, row 0 the start (``K = time.total_steps``).
    altitude : numpy.ndarray
        ``(m, K + 1)`` altitude per step [m].
    targets : numpy.ndarray
        ``(m, K + 1)`` index of the actor each drone films at each step (-1: none).
    replans : tuple of Replan
    flights : tuple of PiecewisePolynomial or None
        With smoothing, what each drone flew: ``D = 4`` (x, y, z [m], yaw [rad]) over
        ``[0, duration]``, C2 (the committed part of every re-plan's flight); None for
        linear flight. ``routes`` and ``altitude`` then record the planned cells and the
        flown altitude at the steps.
    """

    routes: np.ndarray
    altitude: np.ndarray
    targets: np.ndarray
    replans: tuple[Replan, ...]
    flights: tuple[PiecewisePolynomial, ...] | None = None


def goal_tracks(
    scene: Scene,
    assignment: Assignment,
    cur: list[int],
    dist: np.ndarray,
    tracks: np.ndarray,
    passable: np.ndarray,
    blocked_v: tuple[frozenset[int], ...],
) -> tuple[list[tuple[int, ...]], int]:
    """Each drone's goal track over the horizon, pairwise apart, given the actors'
    positions ``tracks`` (``(n, H + 1, 2)`` [m]) at every step of the horizon.

    A drone with a viewpoint follows its viewpoint's track (tracks computed in drone order,
    each keeping clear of the ones before). A drone without one, or whose track would end
    on a cell another track ends on, hovers: its goal is the nearest cell (by true grid
    distance) that no actor enters over the horizon and no other goal uses.

    Returns
    -------
    goals : list of tuple of int
    demoted : int
        Drones whose viewpoint had to give way and that hover instead.
    """
    grid, m = scene.grid, len(cur)
    chosen = [(d, vp) for d, vp in enumerate(assignment.viewpoint) if vp is not None]
    vp_tracks = viewpoint_tracks(
        grid,
        [vp for _, vp in chosen],
        [tracks[vp.actor] for _, vp in chosen],
        passable,
        blocked_v,
        scene.camera,
    )
    goals: list[tuple[int, ...] | None] = [None] * m
    finals: set[int] = set()
    demoted = 0
    for (d, _), track in zip(chosen, vp_tracks, strict=True):
        if track[-1] in finals:
            demoted += 1
            continue
        goals[d] = track
        finals.add(track[-1])
    on_tracks = set().union(*(set(g) for g in goals if g is not None))
    actor_cells = set().union(*blocked_v)
    order_cache: dict[int, np.ndarray] = {}
    for d in range(m):
        if goals[d] is not None:
            continue
        order = order_cache.setdefault(d, np.lexsort((np.arange(dist[d].size), dist[d])))
        hold = None
        for strict in (True, False):
            for w in order:
                w = int(w)
                if dist[d, w] >= UNREACHABLE:
                    break
                if (
                    passable[w]
                    and w not in finals
                    and w not in actor_cells
                    and (not strict or w not in on_tracks)
                ):
                    hold = w
                    break
            if hold is not None:
                break
        goal = cur[d] if hold is None else hold
        goals[d] = (goal,)
        finals.add(goal)
    return [g for g in goals if g is not None], demoted


def _routes(env: GridEnvironment, pl: PlannerSettings) -> MAPFResult:
    """Collision-free routes by the fallback policy within the planner's CBS budgets."""
    return solve_with_fallback(env, node_limit=pl.cbs_node_limit, time_limit=pl.cbs_time_limit)


def _one_step_later(dist: np.ndarray) -> np.ndarray:
    return np.where(dist >= UNREACHABLE, dist, dist + 1)


def _committed_routes(
    env: GridEnvironment, pl: PlannerSettings, late_env: Callable[[], GridEnvironment]
) -> tuple[MAPFResult, bool]:
    """Routes from the drones' own cells with their first moves committed (``env``), by
    CBS. When it proves no optimum, the routes of :func:`_routes` from the late starts
    (``late_env()``), with both searches' counts; the flag says which."""
    best = solve_cbs(env, node_limit=pl.cbs_node_limit, time_limit=pl.cbs_time_limit)
    if best.status == "optimal":
        return best, False
    late = _routes(late_env(), pl)
    return replace(late, stats=SearchStats.total([best.stats, late.stats])), True


#: The evasive route keeps this many steps away (before and after) from the actors' cells.
DODGE_STEPS = 2


def evasive_route(
    grid: Grid,
    passable: np.ndarray,
    starts: Sequence[int],
    goals: Sequence[Sequence[int]],
    blocked: Blocks,
    steps: int,
    d: int,
    occupied: Sequence[frozenset[int]],
    *,
    firsts: Sequence[int | None] | None = None,
    tables: MoveTables | None = None,
) -> list[int] | None:
    """A route for drone ``d`` that keeps well clear of the actors, or None.

    The flight stage asks for it when no flight on the drone's CBS route passes: such a
    route asks for a dodge that is only just in time on the grid (an actor walking over
    the drone's cell the step after it leaves, or a reversal), which the drone cannot
    fly from its state. This one is prioritized planning's safe search for the drone
    alone from ``starts[d]`` towards its goal track ``goals[d]`` (the re-plan's search
    starts and tracks), with the actors' vertex blocks widened to
    ``DODGE_STEPS`` steps either side (after step 0) and the cells of the drones already
    accepted (``occupied[k]``, step ``k``) blocked too, and the drone's committed
    first move ``firsts[d]`` (see :func:`_start_cells`) kept. ``tables``: the
    re-plan's :class:`~filmplan.mapf.MoveTables`, so its distances are not built again.

    ``blocked`` holds the actors' blocked vertices and moves per step, as the
    environment takes them. ``starts``, ``goals``, ``passable`` and ``firsts`` must be
    the ones the re-plan's
    :class:`~filmplan.mapf.GridEnvironment` was built from (so drone ``d``'s alone make
    a valid one); the widened blocks only forbid more cells. An invalid environment is
    then a defect, and its error is not caught.

    Returns
    -------
    list of int or None
        ``steps + 1`` vertices from ``start``; None if the search cannot keep the drone
        safe (its start run over, or no way past the actors and the accepted drones).
    """
    blocked_vertices, blocked_edges = blocked
    start, n = starts[d], len(blocked_vertices)

    def at(k: int) -> frozenset[int]:
        return blocked_vertices[min(k, n - 1)]

    widened = [at(0)] + [
        frozenset().union(
            *(at(j) for j in range(max(1, k - DODGE_STEPS), k + DODGE_STEPS + 1)),
            occupied[min(k, len(occupied) - 1)],
        )
        for k in range(1, steps + 1)
    ]
    env = GridEnvironment(
        grid,
        [start],
        [goals[d]],
        passable=passable,
        blocked_vertices=widened,
        blocked_edges=blocked_edges,
        first_moves=None if firsts is None else [firsts[d]],
        tables=tables,
    )
    result = solve_prioritized(env, safe=True)
    if result.unsafe_agents:
        return None
    path = result.paths[0]
    return [int(path[min(k, len(path) - 1)]) for k in range(steps + 1)]


def _run_down(path: Sequence[int], blocked_vertices: Sequence[frozenset[int]]) -> bool:
    """Whether an actor enters a cell of ``path`` (one vertex per step) within
    ``DODGE_STEPS`` steps after the route is there (``blocked_vertices[k]``: the cells
    the actor blocks at step ``k``, the last entry held): the route dodges it just in
    time, which a drone that falls behind its route cannot fly."""
    n = len(blocked_vertices)
    return any(
        v in blocked_vertices[min(j, n - 1)]
        for k, v in enumerate(path)
        for j in range(k + 1, k + DODGE_STEPS + 1)
    )


def _start_cells(
    grid: Grid,
    passable: np.ndarray,
    xy: np.ndarray,
    velocity: np.ndarray,
    brake: float,
    reach: float,
) -> tuple[list[int], list[int | None] | None, list[int]]:
    """Search starts for drones flying at ``xy`` with ``velocity`` ``(m, 2)``.

    A drone that cannot stop inside its cell (its stopping point at deceleration
    ``brake`` comes within ``reach`` of the cell's border) is heading into that
    4-neighbour: the route must not ask it to stop or turn back against its momentum.

    Returns
    -------
    starts : list of int
        Each drone's own cell.
    first_moves : list of (int or None), or None
        The neighbour each such drone is committed to at step 1 (None for a drone that
        can stop), the route search's root constraints; None when two drones share a
        cell or a committed neighbour.
    late : list of int
        Distinct starts for a search without commitments: the neighbour a drone is
        heading into (then the flight stage lets the reference run from the drone's
        position through that cell, late by the time it takes to get there), else its
        own cell; when an earlier drone has that cell, its own cell, then the nearest
        free 4-neighbour.
    """
    taken: set[int] = set()
    starts, firsts, late = [], [], []
    for (x, y), v in zip(xy, velocity, strict=True):
        own = grid.vertex(*grid.cell_of(float(x), float(y)))
        options = []
        # The neighbour the drone cannot avoid entering: its stopping point comes within
        # ``reach`` of that border (the corridor shrink), furthest past it.
        ahead = border_cells(grid, own, stopping_point(np.array([x, y]), v, brake), reach)
        heading = max(ahead, key=ahead.__getitem__) if ahead else None
        if heading is not None and passable[heading]:
            options.append(heading)
        else:
            heading = None
        starts.append(own)
        firsts.append(heading)
        options.append(own)
        options += sorted(
            (v for v in grid.neighbours(own) if passable[v]),
            key=lambda v: (math.dist(grid.center(v), (x, y)), v),
        )
        cell = next((v for v in options if v not in taken), own)
        taken.add(cell)
        late.append(cell)
    committed = [v for v in firsts if v is not None]
    usable = (
        bool(committed)
        and len(set(starts)) == len(starts)
        and len(set(committed)) == len(committed)
        and all(passable[v] for v in starts)
    )
    return starts, firsts if usable else None, late


def run_online(scene: Scene, *, progress: Callable[[int, int], None] | None = None) -> Execution:
    """Run the receding-horizon loop over the whole shot.

    Each re-plan reads as its stages: the actors' tracks (:meth:`_Loop.predict`), the
    drones' start cells and commitments, viewpoints, assignment, routes, flights, and
    the record (:meth:`_Loop.replan`).

    Parameters
    ----------
    scene : Scene
        A checked scene.
    progress : callable, optional
        Called as ``progress(done, total)`` after each re-plan (``total`` re-plans in all).

    Returns
    -------
    Execution
        Routes, altitudes, filming targets per step, every re-plan's record and, with
        smoothing, the flown trajectories.
    """
    loop = _Loop(scene)
    tm = scene.time
    starts = range(0, tm.total_steps, tm.replan_steps)
    for done, k0 in enumerate(starts, 1):
        loop.replan(k0)
        if progress is not None:
            progress(done, len(starts))
    return loop.execution()


@dataclass(frozen=True, slots=True)
class _Routes:
    """The route stage's answer: the search result, and what it was searched in."""

    result: MAPFResult
    cur: list[int]
    firsts: list[int | None] | None
    goals: list[tuple[int, ...]]
    blocked: Blocks
    demoted: int
    tables: MoveTables


class _Loop:
    """The online loop's state between re-plans, and its stages (see :func:`run_online`)."""

    def __init__(self, scene: Scene) -> None:
        grid, tm, dr, pl = scene.grid, scene.time, scene.drones, scene.planner
        self.scene = scene
        m, K = dr.count, tm.total_steps
        if pl.assignment == "ilp":
            import cvxpy  # noqa: F401  (loaded once here, not inside the first re-plan's clock)
        self.passable = grid.clear_of_obstacles(dr.radius)
        self.routes = np.zeros((m, K + 1), dtype=np.int64)
        # Starts were checked to lie in free cells of the map at load.
        self.routes[:, 0] = [grid.vertex(*grid.cell_of(*p)) for p in dr.starts]
        self.altitude = np.zeros((m, K + 1))
        self.altitude[:, 0] = 0.5 * (dr.altitude[0] + dr.altitude[1])
        self.targets = np.full((m, K + 1), -1, dtype=np.int64)
        self.previous: Assignment | None = None
        self.sights: Sights | None = None  # the last re-plan's, taken over by the next
        self.replans: list[Replan] = []
        self.smooth = pl.trajectory == "smooth"
        # Paper: viewpoint quality looks 5 samples ahead, spaced by the re-plan period.
        self.n_future = max(1, round(tm.horizon / tm.replan_every))
        if self.smooth:
            self.stage = FlightStage(
                grid=grid,
                world=ObstacleWorld.from_grid(grid),
                radius=dr.radius,
                max_speed=dr.max_speed,
                max_accel=dr.max_accel,
                altitude=dr.altitude,
                max_yaw_rate=pl.max_yaw_rate,
                dt=tm.dt,
                refine=pl.refine,
                camera=scene.camera,
                yaw=pl.yaw,
                frame=pl.frame,
                reaim=pl.reaim,
            )
            # Position, velocity, acceleration of x, y, z, yaw.
            self.states = np.zeros((m, 3, 4))
            self.states[:, 0, :2] = dr.starts
            self.states[:, 0, 2] = self.altitude[:, 0]
            self.flights: list[Flight] = []  # resting at the starts, set at the first re-plan
            self.flown: list[list[PiecewisePolynomial]] = [[] for _ in range(m)]

    # ---------------------------------------------------------------- observe, predict
    def predict(self, t0: float) -> Sequence[Actor]:
        """The actors' tracks the re-plan at ``t0`` plans against: the one place they
        come from (today the known waypoints; a predictor from observations replaces
        this)."""
        return self.scene.actors

    # ---------------------------------------------------------------- one re-plan
    def replan(self, k0: int) -> None:
        """Plan from step ``k0`` and fly to the next re-plan."""
        scene, tm = self.scene, self.scene.time
        t0 = k0 * tm.dt
        clock = _time.perf_counter()
        actors = self.predict(t0)
        actor_xy = np.array([a.position(t0) for a in actors])
        # The actors at every step of the horizon, the first now.
        horizon_t = t0 + tm.dt * np.arange(tm.horizon_steps + 1)
        tracks = np.stack([a.positions(horizon_t) for a in actors])
        if scene.planner.view_cost == "window":  # every step of the horizon
            future_xy = tracks[:, 1:]
        else:
            future_t = t0 + tm.replan_every * np.arange(1, self.n_future + 1)
            future_xy = np.stack([a.positions(future_t) for a in actors])
        cur, firsts, late = self.start_cells(k0)
        # A committed drone reaches everything through its first move, a step later.
        grid = scene.grid
        fs = firsts or [None] * len(cur)
        maps = grid.distance_maps([v if f is None else f for v, f in zip(cur, fs, strict=True)])
        dist = np.stack(
            [d if f is None else _one_step_later(d) for d, f in zip(maps, fs, strict=True)]
        )
        vps = self.viewpoints(t0, actor_xy, future_xy)
        t_vp = _time.perf_counter()
        assignment = self.assign(vps, dist, tracks)
        t_as = _time.perf_counter()
        blocked = actor_blocks(
            grid, actors, t0, tm.dt, tm.horizon_steps, scene.drones.radius, self.passable
        )
        t_ob = _time.perf_counter()
        routed = self.route(k0, assignment, cur, firsts, late, dist, tracks, blocked)
        t_rt = _time.perf_counter()
        z_target = self.film_targets(k0, assignment)
        if self.smooth:
            trajectory, timing_extra = self.fly(
                k0, t0, actors, actor_xy, assignment, routed, z_target
            )
        else:
            trajectory, timing_extra = None, {}
            self.fly_linear(k0, routed.result, z_target)
        t_tr = _time.perf_counter()
        timing = {
            "viewpoints": t_vp - clock,
            "assignment": t_as - t_vp,
            "obstacles": t_ob - t_as,
            "routes": t_rt - t_ob,
            **timing_extra,
            "total": t_tr - clock,
        }
        self.record(t0, assignment, vps, routed, timing, trajectory)
        self.previous = assignment

    def start_cells(self, k0: int) -> tuple[list[int], list[int | None] | None, list[int]]:
        """The drones' cells at ``k0``, their committed first moves (None: none) and the
        late start cells (:func:`_start_cells`; with linear flight the route's cells)."""
        if not self.smooth:
            cur = [int(v) for v in self.routes[:, k0]]
            return cur, None, cur
        dr = self.scene.drones
        own, firsts, late = _start_cells(
            self.scene.grid,
            self.passable,
            self.states[:, 0, :2],
            self.states[:, 1, :2],
            BRAKE * dr.max_accel,
            dr.radius + BOX_MARGIN,
        )
        self.routes[:, k0] = late if firsts is None else own
        return [int(v) for v in self.routes[:, k0]], firsts, late

    def viewpoints(self, t0: float, actor_xy: np.ndarray, future_xy: np.ndarray) -> ViewpointSet:
        scene = self.scene
        if scene.planner.assignment == "ilp":
            return make_viewpoints(scene, t0, actor_xy, self.passable, future_xy=future_xy)
        return ring_viewpoints(scene, t0, actor_xy, self.passable)

    def assign(self, vps: ViewpointSet, dist: np.ndarray, tracks: np.ndarray) -> Assignment:
        """The assignment; ``tracks`` (``(n, H + 1, 2)``) are the actors over the horizon."""
        grid, pl = self.scene.grid, self.scene.planner
        if pl.assignment == "ilp":
            reach = None
            if pl.view_cost != "distance":
                reach = intercept_steps(grid, vps.viewpoints, tracks, dist)
                if pl.view_cost == "window":
                    reach = missed_steps(vps.viewpoints, reach)
            return assign_ilp(vps, dist, grid.cell_size, pl, previous=self.previous, reach=reach)
        return assign_ring_greedy(vps, dist, grid.cell_size, pl, previous=self.previous)

    def route(
        self,
        k0: int,
        assignment: Assignment,
        cur: list[int],
        firsts: list[int | None] | None,
        late: list[int],
        dist: np.ndarray,
        tracks: np.ndarray,
        blocked: Blocks,
    ) -> _Routes:
        """Goal tracks from the assignment along the actors' ``tracks`` (with ``approach:
        share`` or ``film``, each assigned drone's from its cell, filming on its way:
        :func:`~filmplan.approach.approach_tracks`), then collision-free routes
        (committed first moves kept, else from the late starts)."""
        scene, passable = self.scene, self.passable
        goals, demoted = goal_tracks(scene, assignment, cur, dist, tracks, passable, blocked[0])
        if scene.planner.approach != "direct":
            # A hovering drone (a one-cell goal) has nothing to film on its way.
            filming = [
                a if len(g) > 1 else None for a, g in zip(assignment.actor, goals, strict=True)
            ]
            self.sights = Sights(scene.grid.n_vertices, previous=self.sights)
            goals, _ = approach_tracks(
                scene.grid,
                scene.camera,
                passable,
                cur,
                firsts,
                goals,
                filming,
                tracks,
                blocked,
                dist,
                share=scene.planner.approach == "share",
                lag=scene.planner.share_lag,
                value=scene.planner.share_value,
                known=self.sights,
            )
        tables = MoveTables()  # the re-plan's environments share their tables
        environment = partial(
            GridEnvironment,
            scene.grid,
            goals=goals,
            passable=passable,
            blocked_vertices=blocked[0],
            blocked_edges=blocked[1],
            tables=tables,
        )
        if firsts is None:
            result = _routes(environment(cur), scene.planner)
        else:
            result, starts_late = _committed_routes(
                environment(cur, first_moves=firsts), scene.planner, partial(environment, late)
            )
            if starts_late:
                cur = [int(v) for v in late]
                self.routes[:, k0] = cur
                firsts = None
        return _Routes(result, cur, firsts, goals, blocked, demoted, tables)

    def film_targets(self, k0: int, assignment: Assignment) -> np.ndarray:
        """Each drone's target altitude, and the actor it films until the next re-plan."""
        dr, tm = self.scene.drones, self.scene.time
        steps = min(tm.replan_steps, tm.total_steps - k0)
        z_target = np.empty(dr.count)
        for d in range(dr.count):
            vp = assignment.viewpoint[d]
            z = vp.position[2] if vp is not None else self.altitude[d, k0]
            z_target[d] = min(max(z, dr.altitude[0]), dr.altitude[1])
            actor = assignment.actor[d]
            self.targets[d, k0 : k0 + steps + 1] = -1 if actor is None else actor
        return z_target

    def fly(
        self,
        k0: int,
        t0: float,
        actors: Sequence[Actor],
        actor_xy: np.ndarray,
        assignment: Assignment,
        routed: _Routes,
        z_target: np.ndarray,
    ) -> tuple[FlightRecord, dict]:
        """Smoothed, certified flights along the routes (the flight stage), flown to the
        next re-plan; the record's ``trajectory`` and timing parts."""
        scene, tm, dr = self.scene, self.scene.time, self.scene.drones
        m, H = dr.count, tm.horizon_steps
        states = self.states
        paths = [
            [int(path[min(k, len(path) - 1)]) for k in range(H + 1)] for path in routed.result.paths
        ]
        film = np.array(
            [math.nan if vp is None else math.hypot(*vp.offset) for vp in assignment.viewpoint]
        )
        look = np.array([-1 if a is None else a for a in assignment.actor])
        if k0 == 0:
            # Before take-off each camera turns to what it can film from its start
            # (``yaw: needed``; with ``assigned``, to its own actor, or the nearest
            # without a task) and rests there.
            n = len(actors)
            if scene.planner.yaw == "needed":
                states[:, 0, 3] = start_yaws(
                    scene.grid, scene.camera, states[:, 0, :2], actor_xy, look
                )
            else:
                states[:, 0, 3] = camera_yaw(
                    states[:, 0, :2], look, np.broadcast_to(actor_xy[:, None], (n, m, 2))
                )
            self.flights = [
                Flight(spline=hover(0.0, H * tm.dt, states[d, 0]), source="start") for d in range(m)
            ]
        urgent = None
        # Actors a drone cannot outrun: a route that has one arrive where the drone just
        # was leaves no room for the drone to fall behind it.
        fast = tuple(a for a in actors if a.max_speed > dr.max_speed)
        if fast:
            fast_v, _ = actor_blocks(scene.grid, fast, t0, tm.dt, H, dr.radius, self.passable)
            urgent = [_run_down(path, fast_v) for path in paths]

        def actors_at(times: np.ndarray) -> np.ndarray:
            flat = np.asarray(times, dtype=float).ravel()
            return np.stack([a.positions(flat).reshape(np.shape(times) + (2,)) for a in actors])

        steps = min(tm.replan_steps, tm.total_steps - k0)
        win = self.stage.window(
            t0,
            H,
            paths,
            states,
            self.flights,
            Aims(z_target, look, film),
            actors_at,
            np.array([a.radius for a in actors]),
            reroute=partial(
                evasive_route,
                scene.grid,
                self.passable,
                routed.cur,
                routed.goals,
                routed.blocked,
                H,
                firsts=routed.firsts,
                tables=routed.tables,
            ),
            urgent=urgent,
            committed=steps,
        )
        paths = [list(r) for r in win.routes]
        self.flights = list(win.flights)
        t_end = t0 + steps * tm.dt
        step_t = t0 + tm.dt * np.arange(1, steps + 1)
        for d in range(m):
            part = self.flights[d].spline.window(t0, t_end)
            self.flown[d].append(part)
            states[d] = [part(t_end), part.derivative(1)(t_end), part.derivative(2)(t_end)]
            self.altitude[d, k0 + 1 : k0 + steps + 1] = part(step_t)[:, 2]
            for k in range(1, steps + 1):
                self.routes[d, k0 + k] = paths[d][k]
        sources: dict[str, int] = {}
        for f in self.flights:
            sources[f.source] = sources.get(f.source, 0) + 1
        trajectory = FlightRecord(
            sources=dict(sorted(sources.items())),
            uncertified=sum(not f.certified for f in self.flights),
            qp_solves=win.qp_solves,
            qp_status=dict(sorted(win.qp_status.items())),
            refine_solves=win.refine_solves,
        )
        timing = {
            "trajectory": win.timing["total"],
            "qp": win.timing["qp"],
            "refine": win.timing["refine"],
            "fcl": win.timing["fcl"],
        }
        return trajectory, timing

    def fly_linear(self, k0: int, result: MAPFResult, z_target: np.ndarray) -> None:
        """The linear flight model: cell to cell along the routes, climbing with the
        speed the horizontal move leaves free."""
        grid, tm, dr = self.scene.grid, self.scene.time, self.scene.drones
        routes, altitude = self.routes, self.altitude
        steps = min(tm.replan_steps, tm.total_steps - k0)
        for d in range(dr.count):
            path = result.paths[d]
            for k in range(1, steps + 1):
                routes[d, k0 + k] = path[min(k, len(path) - 1)]
            for k in range(k0, k0 + steps):
                h = math.dist(grid.center(int(routes[d, k])), grid.center(int(routes[d, k + 1])))
                room = math.sqrt(max((dr.max_speed * tm.dt) ** 2 - h * h, 0.0)) * 0.999
                dz = min(max(z_target[d] - altitude[d, k], -room), room)
                altitude[d, k + 1] = altitude[d, k] + dz

    def record(
        self,
        t0: float,
        assignment: Assignment,
        vps: ViewpointSet,
        routed: _Routes,
        timing: dict,
        trajectory: FlightRecord | None,
    ) -> None:
        result, stats = routed.result, routed.result.stats
        self.replans.append(
            Replan(
                t=t0,
                assignment=assignment,
                viewpoints=ViewpointRecord(
                    candidates=vps.candidates,
                    survived=len(vps.viewpoints),
                    per_actor=list(vps.per_actor),
                ),
                mapf=RouteRecord(
                    solver=result.solver,
                    status=result.status,
                    fallback_from=result.fallback_from,
                    soc=result.soc,
                    lower_bound=result.lower_bound,
                    nodes_expanded=stats.nodes_expanded,
                    nodes_generated=stats.nodes_generated,
                    low_level_expansions=stats.low_level_expansions,
                    demoted=routed.demoted,
                    runtime_s=stats.runtime_s,
                ),
                timing=timing,
                trajectory=trajectory,
            )
        )

    def execution(self) -> Execution:
        """The executed shot."""
        flown_tracks = None
        if self.smooth:
            flown_tracks = []
            for parts in self.flown:
                track = parts[0]
                for part in parts[1:]:
                    track = track.concatenate(part)
                flown_tracks.append(track)
        return Execution(
            routes=self.routes,
            altitude=self.altitude,
            targets=self.targets,
            replans=tuple(self.replans),
            flights=None if flown_tracks is None else tuple(flown_tracks),
        )


def sample(scene: Scene, ex: Execution) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample the executed shot at 10 Hz on one common time grid from 0 to ``duration``.

    With smoothing the samples are the flown splines (yaw included); for linear flight,
    straight lines between cell centres with the yaw at the filmed actor.

    Returns
    -------
    times : numpy.ndarray
        ``(T,)`` [s].
    drones : numpy.ndarray
        ``(m, T, 5)`` ``[t, x, y, z, yaw]``; yaw points at the filmed actor (at the nearest
        actor for a drone without a task).
    actors : numpy.ndarray
        ``(n, T, 3)`` ``[t, x, y]``.
    """
    grid, tm = scene.grid, scene.time
    n_samples = round(tm.duration / SAMPLE_DT)
    times = np.round(SAMPLE_DT * np.arange(n_samples + 1), 9)
    if times[-1] < tm.duration - 1e-9:
        times = np.append(times, tm.duration)
    step_t = tm.dt * np.arange(ex.routes.shape[1])
    actors = np.stack([np.column_stack([times, a.positions(times)]) for a in scene.actors])
    centers = grid.centers()
    # A sample at a re-plan instant belongs to the new plan's target.
    step_of = np.minimum(np.floor(times / tm.dt + 1e-9).astype(int), ex.routes.shape[1] - 1)
    drones = np.zeros((ex.routes.shape[0], times.size, 5))
    if ex.flights is not None:
        for d, track in enumerate(ex.flights):
            xyzw = track(times)
            # Wrapped to (-pi, pi] as the plan file has always had it (wrap_angle's
            # [-pi, pi) differs in the last bit and moves rounded samples).
            yaw = np.angle(np.exp(1j * xyzw[:, 3]))
            drones[d] = np.column_stack([times, xyzw[:, :3], yaw])
        return times, drones, actors
    for d in range(ex.routes.shape[0]):
        xy = centers[ex.routes[d]]
        x, y = np.interp(times, step_t, xy[:, 0]), np.interp(times, step_t, xy[:, 1])
        z = np.interp(times, step_t, ex.altitude[d])
        yaw = camera_yaw(np.stack([x, y], axis=-1), ex.targets[d, step_of], actors[:, :, 1:3])
        drones[d] = np.column_stack([times, x, y, z, yaw])
    return times, drones, actors
