import numpy as np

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
