"""Random scenes: a seeded map, drone starts and actors walking collision-free routes.

Used by the tests, the Table 1 experiments and anyone who wants many scenes quickly.
Every random choice comes from one ``numpy.random.Generator`` made from ``seed``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from filmplan.errors import InfeasibleError
from filmplan.grid import UNREACHABLE, Grid
from filmplan.scene import (
    Actor,
    Camera,
    Drones,
    Lattice,
    PlannerSettings,
    Scene,
    TimeSettings,
)
from filmplan.smooth.stage import FAST

__all__ = [
    "GROUPS",
    "ESCAPE_SHARE",
    "START_MARGIN",
    "random_scene",
    "rest_to_rest",
    "shortest_route",
    "start_can_escape",
]

#: Clearance [m] an escape from a start must keep from every actor, beyond the two radii:
#: a flight that starts with zero acceleration and keeps a margin of its own falls a few
#: centimetres behind the straight full-throttle move the test assumes.
START_MARGIN = 0.1
#: Shares of the drones' speed and acceleration bounds :func:`random_scene`'s start test
#: allows an escape: the ones the flight stage's dash and its urgent drones' reference
#: fly at (:data:`filmplan.smooth.stage.FAST`). At the full bounds the test passed a
#: start whose only escape needed 95 % of them, which no flight of the stage can fly:
#: the drone was run over, 38 mm deep (fuzzing, ``tests/test_pipeline.py``).
ESCAPE_SHARE = FAST
#: Straight escapes the start test tries: directions (evenly spaced, the first along +x)
#: and lengths in units of the actor's grown radius.
ESCAPE_DIRECTIONS = 32
ESCAPE_LENGTHS = (1.0, 1.5, 2.0, 3.0, 4.0)
#: Sample period of the start test [s] (an actor at 4 m/s moves 4 cm in one).
ESCAPE_DT = 0.01
#: Step along an escape at which its path is checked against the obstacles [m].
_PATH_STEP = 0.05
#: Escapes along the grid: to every cell at most this many moves away.
ESCAPE_STEPS = 8


#: Group families of :func:`random_scene`: per family two groups, each walking from
#: one place to another (map fractions ``(x, y)``); actor ``i`` is in group ``i % 2``.
GROUPS: dict[str, tuple[tuple[tuple[float, float], tuple[float, float]], ...]] = {
    # two groups crossing each other's path in the middle
    "crossing": (((0.1, 0.5), (0.9, 0.5)), ((0.5, 0.1), (0.5, 0.9))),
    # one group parting into two
    "splitting": (((0.1, 0.5), (0.9, 0.85)), ((0.1, 0.5), (0.9, 0.15))),
    # two groups meeting in one place
    "merging": (((0.1, 0.85), (0.9, 0.5)), ((0.1, 0.15), (0.9, 0.5))),
}
#: Latest start of an actor of a group [s] (the starts are staggered in [0, this]).
GROUP_STAGGER = 3.0
#: Least gap [m] between two actors' discs in a group (alone: a cell).
GROUP_GAP = 0.25


def shortest_route(
    grid: Grid, start: int, goal: int, dist_to_goal: np.ndarray | None = None
) -> list[int]:
    """A shortest 4-connected route from ``start`` to ``goal`` (vertices), ties by fixed order.

    Raises
    ------
    InfeasibleError
        If ``goal`` cannot be reached from ``start``.
    """
    d = grid.distance_map(goal) if dist_to_goal is None else dist_to_goal
    if d[start] >= UNREACHABLE:
        raise InfeasibleError(f"vertex {goal} cannot be reached from vertex {start}")
    route = [start]
    while route[-1] != goal:
        v = route[-1]
        route.append(min(grid.neighbours(v), key=lambda w: d[w]))
    return route


def _actor_waypoints(grid: Grid, route: list[int], speed: float, t0: float) -> np.ndarray:
    """Waypoints ``[t, x, y]`` walking ``route`` at ``speed`` [m/s], one per turn point."""
    pts = [grid.center(v) for v in route]
    keep = [0]
    for n in range(1, len(pts) - 1):
        a, b, c = pts[keep[-1]], pts[n], pts[n + 1]
        # Drop cells on a straight run: only turns and the ends become waypoints.
        if (b[0] - a[0]) * (c[1] - b[1]) != (b[1] - a[1]) * (c[0] - b[0]):
            keep.append(n)
    keep.append(len(pts) - 1)
    rows = [(t0, *pts[0])]
    for n in keep[1:]:
        if n == 0:
            continue
        x, y = pts[n]
        px, py = rows[-1][1], rows[-1][2]
        rows.append((rows[-1][0] + math.hypot(x - px, y - py) / speed, x, y))
    return np.array(rows, dtype=float)


def rest_to_rest(length: float, max_speed: float, max_accel: float, t: np.ndarray) -> np.ndarray:
    """Distance [m] covered at times ``t`` [s] by the fastest straight move of ``length``
    [m] from rest to rest: full acceleration, full speed if it is reached, full braking.

    Until it brakes, the move is as far from its start as any motion within the bounds
    can be (``max_speed`` [m/s], ``max_accel`` [m/s^2]).

    Examples
    --------
    >>> rest_to_rest(2.0, 2.0, 2.0, np.array([0.0, 1.0, 1.5, 2.0, 5.0])).tolist()
    [0.0, 1.0, 1.75, 2.0, 2.0]
    """
    t = np.asarray(t, dtype=float)
    v = min(max_speed, math.sqrt(length * max_accel))  # peak speed
    t_acc = v / max_accel
    t_cruise = (length - v * t_acc) / v
    t_end = 2.0 * t_acc + t_cruise
    up = 0.5 * max_accel * np.minimum(t, t_acc) ** 2
    cruise = v * np.clip(t - t_acc, 0.0, t_cruise)
    tb = np.clip(t - t_acc - t_cruise, 0.0, t_acc)
    down = v * tb - 0.5 * max_accel * tb**2
    return np.where(t >= t_end, length, up + cruise + down)


def _clear_run(
    grid: Grid, xy: np.ndarray, direction: np.ndarray, radius: float, far: float
) -> float:
    """How far [m] (up to ``far``) a disc of ``radius`` [m] can move from ``xy`` along the
    unit ``direction`` with the square around it touching only free cells of the map
    (the square: a disc near a cell's corner counts as touching it)."""
    steps = np.append(np.arange(0.0, far, _PATH_STEP), far)
    pts = xy[None] + steps[:, None] * direction[None]
    lo, hi = grid.cells_of(pts - radius), grid.cells_of(pts + radius)
    ok = (lo[:, 0] >= 0) & (lo[:, 1] >= 0) & (hi[:, 0] < grid.width) & (hi[:, 1] < grid.height)
    for n in np.flatnonzero(ok):
        ok[n] = not grid.blocked[lo[n, 1] : hi[n, 1] + 1, lo[n, 0] : hi[n, 0] + 1].any()
    bad = np.flatnonzero(~ok)
    if not bad.size:
        return far
    return float(steps[bad[0] - 1]) if bad[0] else -1.0  # -1: not even the start is clear


def start_can_escape(
    grid: Grid,
    xy: np.ndarray,
    times: np.ndarray,
    actor_xy: np.ndarray,
    actor_radii: np.ndarray,
    drone_radius: float,
    max_speed: float,
    max_accel: float,
    *,
    margin: float = START_MARGIN,
) -> bool:
    """Whether a drone at rest at ``xy`` at time 0 can get out of the actors' way.

    An actor threatens the start when its disc grown by the drone's radius and
    ``margin`` (radius ``R``) covers ``xy`` at some time; the first time any does is
    ``t_in``, and that actor's pass is what the drone must survive. It can when one of
    a few explicit escapes keeps it outside every actor's grown disc until that actor
    is out of reach of where the escape ends, ``R + L`` from ``xy`` for an end ``L``
    away (or the end of ``times``). The escapes start at 0 or as late as still ending
    by ``t_in``, and then hold still:

    * a straight move from rest to rest (:func:`rest_to_rest`) of length ``L`` in one
      of ``ESCAPE_DIRECTIONS`` directions, ``L`` one of ``ESCAPE_LENGTHS`` times ``R``,
      the square around the drone's disc touching only free cells of the map;
    * else a shortest 4-connected route to a cell at most ``ESCAPE_STEPS`` moves away,
      flown leg by leg, each from rest to rest, through cell centres.

    The test is conservative: it accepts a start only with an escape in hand, and may
    reject one that only a smoother or longer escape gets out of. Before its first
    brake a straight move is as far out as any flight within the bounds can be, so
    along that line nothing escapes sooner. Later encounters (the actor coming back,
    another one reaching the held spot) start from a drone already moving or warned,
    which is the planner's part.

    Parameters
    ----------
    grid : Grid
    xy : numpy.ndarray
        ``(2,)`` the start [m].
    times : numpy.ndarray
        ``(T,)`` increasing sample times from 0 [s], at most ``ESCAPE_DT`` apart.
    actor_xy : numpy.ndarray
        ``(n, T, 2)`` actor positions at ``times`` [m].
    actor_radii : numpy.ndarray
        ``(n,)`` [m].
    drone_radius, max_speed, max_accel : float
        [m], [m/s], [m/s^2].
    margin : float
        Clearance beyond the radii [m].

    Returns
    -------
    bool
    """
    xy = np.asarray(xy, dtype=float)
    grown = np.asarray(actor_radii, dtype=float) + drone_radius + margin  # (n,)
    if not len(grown):
        return True
    to_start = np.linalg.norm(actor_xy - xy, axis=-1)  # (n, T)
    covered = (to_start < grown[:, None]).any(axis=0)
    if not covered.any():
        return True
    i_in = int(np.argmax(covered))
    first = int(np.argmax(to_start[:, i_in] < grown))
    angles = 2.0 * math.pi * np.arange(ESCAPE_DIRECTIONS) / ESCAPE_DIRECTIONS
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])  # (N, 2)
    longest = max(ESCAPE_LENGTHS) * grown[first]
    runs = np.array([_clear_run(grid, xy, e, drone_radius, longest) for e in dirs])
    idx = np.arange(len(times))
    for share in ESCAPE_LENGTHS:
        length = share * grown[first]
        usable = runs >= length - 1e-9
        if not usable.any():
            continue
        gone = (to_start[first] >= grown[first] + length) & (idx > i_in)
        i_end = int(np.argmax(gone)) if gone.any() else len(times) - 1
        t = times[: i_end + 1]
        took = _move_time(length, max_speed, max_accel)
        for delay in sorted({0.0, max(0.0, float(times[i_in]) - took)}):
            along = rest_to_rest(length, max_speed, max_accel, np.maximum(t - delay, 0.0))
            q = xy + along[:, None, None] * dirs[usable][None]  # (W, N', 2)
            gap = np.linalg.norm(actor_xy[:, : i_end + 1, None, :] - q[None], axis=-1)
            clear = (gap >= grown[:, None, None]).all(axis=(0, 1))
            if clear.any():
                return True
    return any(
        _escape_clear(
            path,
            times,
            actor_xy,
            grown,
            to_start[first],
            grown[first],
            i_in,
            (max_speed, max_accel),
        )
        for path in _grid_escapes(grid, xy, drone_radius)
    )


def _grid_escapes(grid: Grid, xy: np.ndarray, drone_radius: float) -> list[np.ndarray]:
    """Corner points of the shortest 4-connected routes from ``xy`` to every cell at most
    ``ESCAPE_STEPS`` moves away, nearest first (ties by vertex), through cells a drone
    disc of ``drone_radius`` [m] at the centre fits in: each a ``(c, 2)`` array from
    ``xy`` through the centres of the cells the route turns in to its end cell's."""
    own = grid.vertex_of(float(xy[0]), float(xy[1]))
    fits = grid.clear_of_obstacles(drone_radius)
    if own is None or not fits[own]:
        return []
    dist = {own: 0}
    frontier = [own]
    while frontier and dist[frontier[0]] < ESCAPE_STEPS:
        nxt = []
        for v in frontier:
            for w in grid.neighbours(v):
                if fits[w] and w not in dist:
                    dist[w] = dist[v] + 1
                    nxt.append(w)
        frontier = nxt
    out = []
    for w in sorted((v for v in dist if v != own), key=lambda v: (dist[v], v)):
        route = [w]
        while route[-1] != own:
            v = route[-1]
            route.append(min(u for u in grid.neighbours(v) if dist.get(u) == dist[v] - 1))
        route.reverse()
        pts = [grid.center(v) for v in route]
        keep = [k for k in range(1, len(pts) - 1) if _turns(pts[k - 1], pts[k], pts[k + 1])]
        out.append(np.array([xy, *(pts[k] for k in keep), pts[-1]], dtype=float))
    return out


def _turns(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> bool:
    return (b[0] - a[0]) * (c[1] - b[1]) != (b[1] - a[1]) * (c[0] - b[0])


def _escape_clear(
    corners: np.ndarray,
    times: np.ndarray,
    actor_xy: np.ndarray,
    grown: np.ndarray,
    to_start: np.ndarray,
    threat: float,
    i_in: int,
    bounds: tuple[float, float],
) -> bool:
    """Whether flying the polyline ``corners`` (from the start) leg by leg, each from rest
    to rest (:func:`rest_to_rest`) within ``bounds`` (speed [m/s], acceleration
    [m/s^2]), starting at 0 or as late as still ending by the
    threat's entry ``times[i_in]``, then holding still, keeps out of every actor's grown
    disc (radii ``grown``) until the threatening actor (grown radius ``threat``, its
    distances to the start ``to_start``) is out of reach of the held spot."""
    max_speed, max_accel = bounds
    legs = np.diff(corners, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    took = np.array([_move_time(float(n), max_speed, max_accel) if n > 0 else 0.0 for n in lengths])
    begins = np.concatenate([[0.0], np.cumsum(took)])
    reach = float(np.linalg.norm(corners[-1] - corners[0]))
    gone = (to_start >= threat + reach) & (np.arange(len(times)) > i_in)
    i_end = int(np.argmax(gone)) if gone.any() else len(times) - 1
    t = times[: i_end + 1]
    for delay in sorted({0.0, max(0.0, float(times[i_in]) - float(begins[-1]))}):
        q = np.repeat(corners[:1], len(t), axis=0)
        for k, (leg, n) in enumerate(zip(legs, lengths, strict=True)):
            if n <= 0:
                continue
            s = rest_to_rest(
                float(n), max_speed, max_accel, np.clip(t - delay - begins[k], 0, None)
            )
            q = np.where((t >= delay + begins[k])[:, None], corners[k] + (s / n)[:, None] * leg, q)
        gap = np.linalg.norm(actor_xy[:, : i_end + 1] - q[None], axis=-1)
        if (gap >= grown[:, None]).all():
            return True
    return False


def _move_time(length: float, max_speed: float, max_accel: float) -> float:
    """Duration [s] of :func:`rest_to_rest` over ``length`` [m]."""
    v = min(max_speed, math.sqrt(length * max_accel))
    return 2.0 * v / max_accel + (length - v * v / max_accel) / v


def _group_ends(
    grid: Grid,
    comp: np.ndarray,
    places: tuple[tuple[float, float], tuple[float, float]],
    actors: int,
    rng: np.random.Generator,
) -> tuple[int, int, float]:
    """A start and a goal cell of ``comp`` among the ``4 * actors + 4`` nearest to the
    group's two ``places`` (map fractions), and a start time."""
    extent = np.array([grid.width, grid.height]) * grid.cell_size
    centres = grid.centers()[comp]
    pool = 4 * actors + 4
    ends = []
    for place in places:
        gap = np.hypot(*(centres - np.asarray(place) * extent).T)
        ends.append(int(comp[rng.choice(np.argsort(gap, kind="stable")[:pool])]))
    return ends[0], ends[1], float(rng.uniform(0.0, GROUP_STAGGER))


def _min_actor_distance(actors: list[Actor], other: Actor, times: np.ndarray) -> float:
    if not actors:
        return math.inf
    q = other.positions(times)
    return min(float(np.min(np.hypot(*(a.positions(times) - q).T))) for a in actors)


def random_scene(
    drones: int,
    actors: int,
    density: float,
    size: int | tuple[int, int] = 20,
    seed: int = 0,
    *,
    actor_speed: float = 1.0,
    drone_radius: float = 0.25,
    max_speed: float = 2.0,
    max_accel: float | None = None,
    cell_size: float = 1.0,
    time: TimeSettings | None = None,
    camera: Camera | None = None,
    lattice: Lattice | None = None,
    planner: PlannerSettings | None = None,
    name: str | None = None,
    max_tries: int = 200,
    safe_starts: bool = True,
    group: str | None = None,
) -> Scene:
    """A random, valid scene.

    The map has exactly ``round(density * cells)`` blocked cells. Actors walk shortest
    routes between random far-apart free cells of the largest free component at
    ``actor_speed``, and stay at least ``2 * actor radius + cell_size`` apart at every time
    (routes are re-drawn until they do). Drones start in distinct free cells of the same
    component, tried in one random order, at least ``camera.min_range`` (and
    ``2 * actor radius + drone_radius + cell_size``) away from every actor's start and,
    with ``safe_starts``, out of reach of being run down: from rest there the drone
    has a way out of the path of the first actor to come within
    ``actor radius + drone_radius + START_MARGIN`` of it during the shot
    (:func:`start_can_escape`), at the shares ``ESCAPE_SHARE`` of its bounds that the
    flight stage flies an escape at.

    ``safe_starts`` changes the drone starts only: for a seed the map, the actors and
    the order the cells are tried in are the same either way, and the starts differ
    only where the order's next cell fails the escape test, which is then passed over
    for the next one that passes. Scenes whose actors are slower than the drones
    rarely have such a cell; ``safe_starts=False`` draws starts by distance alone
    (how the scenes of ``results/table1`` and ``results/density_sweep`` were drawn).

    Parameters
    ----------
    drones, actors : int
        How many of each.
    density : float
        Obstacle density in ``[0, 1)``.
    size : int or (int, int)
        Map width and height in cells.
    seed : int
        Seed of the scene (written into it, so planning derives from it too).
    actor_speed : float
        Walking speed of every actor [m/s].
    drone_radius, max_speed, cell_size : float
        Drone radius [m], speed bound [m/s] and cell side [m].
    max_accel : float, optional
        Drone acceleration bound [m/s^2] (default: the scene format's).
    time, camera, lattice, planner : optional
        Settings; the defaults of ``spec/scene.md`` otherwise.
    name : str, optional
        Scene name (default derived from the parameters).
    max_tries : int
        Attempts at drawing each actor's route (far enough apart ends, separated from
        the actors placed before it) before giving up.
    safe_starts : bool
        Keep only drone starts with a way out of the actors' path (see above).
    group : str, optional
        Actors in two groups instead of alone (:data:`GROUPS`): ``"crossing"``,
        ``"splitting"`` or ``"merging"``. Each actor starts in one of the free cells
        nearest its group's start place (at a time staggered in ``[0, GROUP_STAGGER]``
        s) and walks to one of those nearest its group's goal place; actors of a group
        keep ``GROUP_GAP`` between their discs instead of a cell (they may walk side by
        side); the drone starts are drawn as above.

    Raises
    ------
    InfeasibleError
        If the map cannot hold the requested drones and actors.

    Examples
    --------
    >>> s = random_scene(3, 2, 0.07, size=16, seed=1)
    >>> s.drones.count, len(s.actors), int(s.grid.blocked.sum())
    (3, 2, 18)
    """
    width, height = (size, size) if isinstance(size, int) else size
    time = time or TimeSettings()
    camera = camera or Camera()
    rng = np.random.default_rng(seed)
    grid = Grid.random(width, height, density, rng, cell_size)
    labels = grid.components()
    free = grid.free_vertices()
    if free.size == 0:
        raise InfeasibleError("the random map has no free cell")
    comp_ids, counts = np.unique(labels[free], return_counts=True)
    comp = free[labels[free] == comp_ids[np.argmax(counts)]]
    if comp.size < drones + 2 * actors:
        raise InfeasibleError(
            f"largest free component has {comp.size} cells, too few for "
            f"{drones} drones and {actors} actors"
        )
    radius = 0.3
    if group is not None and group not in GROUPS:
        raise ValueError(f"group must be one of {', '.join(GROUPS)}, got {group!r}")
    # Side by side, two actors of a group could pass through each other between samples
    # half a step apart: they are checked every 0.05 s.
    every = time.dt / 2 if group is None else min(time.dt / 2, 0.05)
    times = np.arange(0.0, time.duration + time.horizon + time.dt, every)
    placed: list[Actor] = []
    tries = 0
    while len(placed) < actors:
        tries += 1
        if tries > max_tries:
            raise InfeasibleError(
                f"could not draw a route for actor {len(placed) + 1} of {actors} separated "
                f"from the others in {max_tries} tries"
            )
        if group is None:
            start, goal = (int(v) for v in rng.choice(comp, size=2, replace=False))
            t0 = 0.0
        else:
            start, goal, t0 = _group_ends(grid, comp, GROUPS[group][len(placed) % 2], actors, rng)
        dist = grid.distance_map(goal)
        if dist[start] < min(width, height) // 2:
            continue
        wps = _actor_waypoints(grid, shortest_route(grid, start, goal, dist), actor_speed, t0)
        actor = Actor(id=f"a{len(placed) + 1}", radius=radius, waypoints=wps)
        # Alone, actors keep a cell between them; in a group they may walk side by side.
        gap = cell_size if group is None else GROUP_GAP
        if _min_actor_distance(placed, actor, times) >= 2 * radius + gap:
            placed.append(actor)
            tries = 0
    fleet = Drones(
        ids=tuple(f"d{n + 1}" for n in range(drones)), radius=drone_radius, max_speed=max_speed
    )
    if max_accel is not None:
        fleet = replace(fleet, max_accel=max_accel)
    starts: list[tuple[float, float]] = []
    actor_xy = np.array([a.position(0.0) for a in placed])
    shot_t = np.linspace(0.0, time.duration, math.ceil(time.duration / ESCAPE_DT) + 1)
    shot_xy = np.stack([a.positions(shot_t) for a in placed])
    shot_r = np.full(len(placed), radius)
    for v in rng.permutation(comp):
        xy = grid.center(int(v))
        if np.min(np.hypot(*(actor_xy - xy).T)) < max(
            camera.min_range, 2 * radius + drone_radius + cell_size
        ):
            continue
        if safe_starts and not start_can_escape(
            grid,
            np.array(xy),
            shot_t,
            shot_xy,
            shot_r,
            drone_radius,
            ESCAPE_SHARE[0] * max_speed,
            ESCAPE_SHARE[1] * fleet.max_accel,
        ):
            continue
        starts.append(xy)
        if len(starts) == drones:
            break
    if len(starts) < drones:
        where = "away from and out of the way of" if safe_starts else "away from"
        raise InfeasibleError(f"no room for {drones} drone starts {where} the actors")
    return Scene(
        name=name or f"{group or 'random'}-d{drones}-a{actors}-p{round(100 * density)}-s{seed}",
        seed=seed,
        grid=grid,
        drones=replace(fleet, starts=np.array(starts)),
        actors=tuple(placed),
        camera=camera,
        lattice=lattice or Lattice(),
        time=time,
        planner=planner or PlannerSettings(),
        source=f"<random_scene seed={seed}>",
    )
