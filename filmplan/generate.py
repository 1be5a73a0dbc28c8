"""Random scenes: a seeded map, drone starts and actors walking collision-free routes.

Used by the tests, the Table 1 experiments and anyone who wants many scenes quickly.
Every random choice comes from one ``numpy.random.Generator`` made from ``seed``.
"""

from __future__ import annotations

import math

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

__all__ = ["random_scene", "shortest_route"]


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
    cell_size: float = 1.0,
    time: TimeSettings | None = None,
    camera: Camera | None = None,
    lattice: Lattice | None = None,
    planner: PlannerSettings | None = None,
    name: str | None = None,
    max_tries: int = 200,
) -> Scene:
    """A random, valid scene.

    The map has exactly ``round(density * cells)`` blocked cells. Actors walk shortest
    routes between random far-apart free cells of the largest free component at
    ``actor_speed``, and stay at least ``2 * actor radius + cell_size`` apart at every time
    (routes are re-drawn until they do). Drones start in distinct free cells of the same
    component, at least ``camera.min_range`` away from every actor's start.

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
    time, camera, lattice, planner : optional
        Settings; the defaults of ``spec/scene.md`` otherwise.
    name : str, optional
        Scene name (default derived from the parameters).
    max_tries : int
        Attempts at drawing separated actor routes before giving up.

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
    times = np.arange(0.0, time.duration + time.horizon + time.dt, time.dt / 2)
    radius = 0.3
    placed: list[Actor] = []
    tries = 0
    while len(placed) < actors:
        tries += 1
        if tries > max_tries:
            raise InfeasibleError(
                f"could not draw {actors} separated actor routes in {max_tries} tries"
            )
        start, goal = (int(v) for v in rng.choice(comp, size=2, replace=False))
        dist = grid.distance_map(goal)
        if dist[start] < min(width, height) // 2:
            continue
        wps = _actor_waypoints(grid, shortest_route(grid, start, goal, dist), actor_speed, 0.0)
        actor = Actor(id=f"a{len(placed) + 1}", radius=radius, waypoints=wps)
        if _min_actor_distance(placed, actor, times) >= 2 * radius + cell_size:
            placed.append(actor)
    starts: list[tuple[float, float]] = []
    actor_xy = np.array([a.position(0.0) for a in placed])
    for v in rng.permutation(comp):
        xy = grid.center(int(v))
        if np.min(np.hypot(*(actor_xy - xy).T)) >= max(
            camera.min_range, 2 * radius + drone_radius + cell_size
        ):
            starts.append(xy)
            if len(starts) == drones:
                break
    if len(starts) < drones:
        raise InfeasibleError(f"no room for {drones} drone starts away from the actors")
    return Scene(
        name=name or f"random-d{drones}-a{actors}-p{round(100 * density)}-s{seed}",
        seed=seed,
        grid=grid,
        drones=Drones(
            ids=tuple(f"d{n + 1}" for n in range(drones)),
            radius=drone_radius,
            max_speed=max_speed,
            starts=np.array(starts),
        ),
        actors=tuple(placed),
        camera=camera,
        lattice=lattice or Lattice(),
        time=time,
        planner=planner or PlannerSettings(),
        source=f"<random_scene seed={seed}>",
    )
