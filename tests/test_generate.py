import numpy as np
import pytest

from filmplan.errors import InfeasibleError
from filmplan.generate import random_scene, shortest_route
from filmplan.grid import Grid
from filmplan.scene import parse_scene, scene_to_dict


@pytest.mark.parametrize("drones, actors, density", [(3, 2, 0.07), (2, 2, 0.05), (10, 10, 0.15)])
def test_random_scene_is_valid_and_seeded(drones, actors, density):
    a = random_scene(drones, actors, density, size=24, seed=5)
    b = random_scene(drones, actors, density, size=24, seed=5)
    assert scene_to_dict(a) == scene_to_dict(b)
    # What the generator makes passes every rule of the format.
    again = parse_scene(scene_to_dict(a), source="generated")
    assert again.drones.count == drones and len(again.actors) == actors
    assert a.grid.blocked.sum() == round(density * 24 * 24)


def test_actors_walk_free_cells_and_stay_apart():
    s = random_scene(4, 5, 0.2, size=20, seed=11)
    t = np.arange(0, 40, 0.05)
    pos = [a.positions(t) for a in s.actors]
    for p in pos:
        cells = np.floor(p / s.grid.cell_size).astype(int)
        assert not s.grid.blocked[cells[:, 1], cells[:, 0]].any()
    for i in range(len(pos)):
        for j in range(i + 1, len(pos)):
            assert np.min(np.hypot(*(pos[i] - pos[j]).T)) >= 2 * 0.3 + 1.0 - 1e-9
    for st in s.drones.starts:
        for a in s.actors:
            assert np.hypot(*(st - a.position(0.0))) >= 1.0


def test_shortest_route():
    g = Grid.from_rows(["....", ".@@.", "...."])
    r = shortest_route(g, g.vertex(0, 1), g.vertex(3, 1))
    assert len(r) == 6 and r[0] == g.vertex(0, 1) and r[-1] == g.vertex(3, 1)
    walled = Grid.from_rows([".@."])
    with pytest.raises(InfeasibleError, match="cannot be reached"):
        shortest_route(walled, 0, 2)


def test_too_crowded_raises():
    with pytest.raises(InfeasibleError, match="too few"):
        random_scene(30, 10, 0.1, size=6, seed=0)
