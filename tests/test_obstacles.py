import numpy as np
import pytest

from filmplan.grid import Grid
from filmplan.obstacles import actor_blocks
from filmplan.scene import Actor


def _grid():
    return Grid.from_rows(["......", "......", "......"])


def test_standing_actor_blocks_its_cell_and_close_cells_only():
    g = _grid()
    a = Actor(id="a", radius=0.3, waypoints=[[0, 2.5, 1.5]])
    bv, be = actor_blocks(g, (a,), 0.0, 0.5, 4, 0.25, g.clear_of_obstacles(0.25))
    assert bv[0] == frozenset()  # step 0 is given, not chosen
    for k in range(1, 5):
        assert bv[k] == {g.vertex(2, 1)}
    assert len(bv) == 6 and len(be) == 6
    assert bv[5] == frozenset() and be[5] == frozenset()  # released past the horizon
    # Waiting in the actor's cell is blocked; moving next to it is not.
    assert (g.vertex(2, 1), g.vertex(2, 1)) in be[0]
    assert (g.vertex(1, 1), g.vertex(1, 1)) not in be[0]
    assert (g.vertex(1, 1), g.vertex(1, 0)) not in be[0]


def test_walking_actor_blocks_swaps_and_crossings():
    g = _grid()
    # Walks from cell (1,1) to cell (2,1) during the first step.
    a = Actor(id="a", radius=0.3, waypoints=[[0, 1.5, 1.5], [0.5, 2.5, 1.5]])
    bv, be = actor_blocks(g, (a,), 0.0, 0.5, 2, 0.25, g.clear_of_obstacles(0.25))
    assert (g.vertex(2, 1), g.vertex(1, 1)) in be[0]  # swap with the actor
    assert g.vertex(2, 1) in bv[1]


def test_blocks_are_collision_free_at_fine_times():
    """Every move that is not blocked keeps the drone disc off the actor disc."""
    g = Grid.from_rows(["........"] * 6)
    rng = np.random.default_rng(0)
    for trial in range(5):
        wps = np.column_stack(
            [np.arange(4) * 1.3, rng.uniform(0.5, 7.5, 4), rng.uniform(0.5, 5.5, 4)]
        )
        a = Actor(id="a", radius=0.3, waypoints=wps)
        bv, be = actor_blocks(g, (a,), 0.0, 0.5, 8, 0.25, g.clear_of_obstacles(0.25))
        centers = g.centers()
        for k in range(8):
            tt = k * 0.5 + np.linspace(0, 0.5, 400)
            ap = a.positions(tt)
            for u in range(g.n_vertices):
                for v in (u, *g.neighbours(u)):
                    if (u, v) in be[k]:
                        continue
                    f = np.linspace(0, 1, 400)[:, None]
                    p = centers[u] + f * (centers[v] - centers[u])
                    assert np.min(np.hypot(*(p - ap).T)) >= 0.55 - 1e-9, (trial, k, u, v)


def _blocks_by_definition(g, actors, t0, dt, steps, drone_radius, passable, substeps=16):
    """The module's rule over every cell and every move, step by step (no windows)."""
    centers, s = g.centers(), g.cell_size
    frac = np.linspace(0.0, 1.0, substeps + 1)
    vert = [set() for _ in range(steps + 1)]
    edge = [set() for _ in range(steps + 1)]
    moves = [(u, v) for u in range(g.n_vertices) for v in (u, *g.neighbours(u))]
    moves = np.array([(u, v) for u, v in moves if passable[u] and passable[v]])
    for a in actors:
        reach = a.radius + drone_radius
        margin = 0.5 * (s + a.max_speed * dt) / substeps
        ts = np.minimum(t0 + dt * np.arange(steps + 2), t0 + steps * dt)
        xy = a.positions(ts)
        for k in range(steps + 1):
            c0, c1 = g.vertex_of(*xy[k]), g.vertex_of(*xy[k + 1])
            if k > 0:
                d = np.hypot(*(centers - xy[k]).T)
                vert[k] |= {int(v) for v in np.flatnonzero(passable & (d < reach))}
                if c0 is not None:
                    vert[k].add(c0)
            path = a.positions(ts[k] + frac * (ts[k + 1] - ts[k]))
            cu, cv = centers[moves[:, 0]], centers[moves[:, 1]]
            drone = cu[:, None, :] + frac[None, :, None] * (cv - cu)[:, None, :]
            gap = np.hypot(drone[..., 0] - path[:, 0], drone[..., 1] - path[:, 1]).min(axis=1)
            hit = gap < reach + margin
            if c0 is not None and c1 is not None and c0 != c1:
                hit |= (moves[:, 0] == c1) & (moves[:, 1] == c0)
            edge[k] |= set(map(tuple, moves[hit].tolist()))
    return vert, edge


@pytest.mark.parametrize("seed", range(4))
def test_blocks_equal_the_rule_over_every_cell_and_move(seed):
    # actor_blocks looks only at the cells near each step's actor path; by the rule
    # over the whole map nothing is missed and nothing is added.
    rng = np.random.default_rng(seed)
    g = Grid.random(20, 16, 0.15, rng)
    ok = g.clear_of_obstacles(0.25)
    actors = []
    for j in range(3):
        wps = np.column_stack(
            [np.arange(5) * 1.1, rng.uniform(0.5, 19.5, 5), rng.uniform(0.5, 15.5, 5)]
        )
        actors.append(Actor(id=f"a{j}", radius=float(rng.uniform(0.2, 0.6)), waypoints=wps))
    bv, be = actor_blocks(g, actors, 0.3, 0.5, 10, 0.25, ok)
    vert, edge = _blocks_by_definition(g, actors, 0.3, 0.5, 10, 0.25, ok)
    assert [set(b) for b in bv[:11]] == vert
    assert [set(b) for b in be[:11]] == edge
    assert sum(map(len, edge)) > 50  # the actors block something
