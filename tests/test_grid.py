import numpy as np
import pytest

from filmplan.errors import SceneError
from filmplan.grid import UNREACHABLE, Grid


def test_indexing_and_conversion():
    g = Grid.from_rows(["..@", "..."], cell_size=2.0)
    assert (g.width, g.height) == (3, 2)
    assert g.vertex(2, 1) == 5 and g.cell(5) == (2, 1)
    assert g.cell_of(4.1, 0.2) == (2, 0)
    assert g.center(5) == (5.0, 3.0)
    assert not g.is_free(2, 0) and g.is_free(2, 1) and not g.is_free(3, 0)
    assert g.to_rows() == ("..@", "...")
    assert g.blocked.flags.writeable is False


def test_neighbours_skip_blocked_and_border():
    g = Grid.from_rows(["...", ".@.", "..."])
    assert g.neighbours(g.vertex(0, 0)) == (g.vertex(1, 0), g.vertex(0, 1))
    assert g.vertex(1, 1) not in g.neighbours(g.vertex(1, 0))
    assert g.neighbours(g.vertex(1, 1)) == ()


def test_distance_map_is_exact_bfs():
    g = Grid.from_rows(["....", ".@@.", "....", "@@@."])
    d = g.distance_map(g.vertex(0, 0))
    assert d[g.vertex(3, 0)] == 3
    assert d[g.vertex(0, 2)] == 2
    assert d[g.vertex(3, 3)] == 6
    assert d[g.vertex(1, 1)] == UNREACHABLE
    assert d[g.vertex(0, 3)] == UNREACHABLE


def test_segment_cells_exact_cases():
    g = Grid.from_rows(["....", "....", "....", "...."])
    assert g.segment_cells((0.5, 0.5), (3.5, 0.5)) == [(0, 0), (1, 0), (2, 0), (3, 0)]
    # Through a corner going up-right: the corner point lies in cell (1, 1) only.
    assert g.segment_cells((0.5, 0.5), (1.5, 1.5)) == [(0, 0), (1, 1)]
    # Through a corner going down-right: the corner point (1, 1) belongs to cell (1, 1).
    assert g.segment_cells((0.5, 1.5), (1.5, 0.5)) == [(0, 1), (1, 1), (1, 0)]
    # A shallow line crossing several rows and columns.
    cells = g.segment_cells((0.2, 0.1), (3.9, 2.2))
    assert cells[0] == (0, 0) and cells[-1] == (3, 2)
    assert all(
        abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(cells, cells[1:], strict=False)
    )


def test_line_of_sight_against_dense_sampling():
    rng = np.random.default_rng(4)
    g = Grid.random(10, 10, 0.25, rng)
    for _ in range(300):
        p, q = rng.uniform(0, 10, 2), rng.uniform(0, 10, 2)
        t = np.linspace(0, 1, 4001)
        pts = p[None] + t[:, None] * (q - p)[None]
        ij = np.floor(pts).astype(int)
        sampled = not g.blocked[ij[:, 1], ij[:, 0]].any()
        exact = g.line_of_sight(tuple(p), tuple(q))
        # Exact traversal never misses a blocked cell that sampling sees.
        if not sampled:
            assert not exact
        exact_cells = set(g.segment_cells(tuple(p), tuple(q)))
        assert {tuple(c) for c in ij} <= exact_cells


def test_line_of_sight_is_all_of_segment_cells_in_the_map_and_free():
    # The early-exit walk of line_of_sight against segment_cells, including segments
    # along grid lines and through corners (half-cell coordinates) and off the map.
    rng = np.random.default_rng(11)
    g = Grid.random(12, 9, 0.3, rng, cell_size=0.5)

    def reference(p, q):
        return all(
            0 <= i < g.width and 0 <= j < g.height and not g.blocked[j, i]
            for i, j in g.segment_cells(p, q)
        )

    outcomes = set()
    for _ in range(3000):
        if rng.random() < 0.4:
            p, q = (tuple(float(v) for v in 0.25 * rng.integers(-2, 26, 2)) for _ in range(2))
        else:
            p = tuple(float(v) for v in rng.uniform(-0.5, 6.5, 2))
            q = tuple(float(v) for v in np.add(p, rng.normal(0.0, 2.0, 2)))
        got = g.line_of_sight(p, q)
        assert got == reference(p, q), (p, q)
        outcomes.add(got)
    assert outcomes == {True, False}


@pytest.mark.parametrize("cell_size", [1.0, 0.5, 0.3])
@pytest.mark.parametrize("margin", [0.0, 0.2, 0.35])
def test_lines_of_sight_equals_line_of_sight_one_by_one(cell_size, margin):
    # The batched walk against the one-segment walk, bit for bit: random segments,
    # segments on grid lines and through corners (quarter cells), points, axis-parallel
    # ones, and segments leaving the map.
    rng = np.random.default_rng(int(cell_size * 10 + margin * 100))
    g = Grid.random(11, 8, 0.15, rng, cell_size=cell_size)
    side = 11 * cell_size
    p = rng.uniform(-0.5, side + 0.5, (1500, 2))
    q = p + rng.normal(0.0, 3.0 * cell_size, (1500, 2))
    grid_pts = rng.random(1500) < 0.4
    p[grid_pts] = np.round(p[grid_pts] / cell_size * 4) / 4 * cell_size
    q[grid_pts] = np.round(q[grid_pts] / cell_size * 4) / 4 * cell_size
    q[:50] = p[:50]
    q[50:100, 0] = p[50:100, 0]
    q[100:150, 1] = p[100:150, 1]
    got = g.lines_of_sight(p, q, margin)
    want = [
        g.line_of_sight(tuple(a), tuple(b), margin)
        for a, b in zip(p.tolist(), q.tolist(), strict=True)
    ]
    assert got.tolist() == want
    assert 20 < got.sum() < 1480  # both outcomes, many times


def test_lines_of_sight_far_off_the_map_or_not_finite_is_blocked():
    # The compiled walk turns coordinates into cell indices; ends far away or not finite
    # are answered (blocked) before that, as line_of_sight answers the far ones.
    g = Grid.from_rows(["....", "...."])
    p = np.array([[0.5, 0.5]] * 5 + [[1e300, 1.0]])
    q = np.array(
        [[1e12, 0.5], [np.nan, 0.5], [np.inf, 1.0], [-np.inf, 1.0], [3.5, 1.5], [1e300, 1.5]]
    )
    assert g.lines_of_sight(p, q).tolist() == [False] * 4 + [True, False]
    assert g.line_of_sight((0.5, 0.5), (-3.0, 0.5)) is False


def test_lines_of_sight_of_no_segment():
    g = Grid.from_rows(["..."])
    assert g.lines_of_sight(np.zeros((0, 2)), np.zeros((0, 2)), 0.2).shape == (0,)


def test_line_of_sight_leaving_map_is_blocked():
    g = Grid.from_rows(["...", "..."])
    assert not g.line_of_sight((0.5, 0.5), (3.5, 0.5))


def test_clearance():
    g = Grid.from_rows(["...", ".@.", "..."])
    assert g.clear_of_obstacles(0.25).sum() == 8
    ok = g.clear_of_obstacles(0.6)  # every free cell touches the pillar or the border
    assert not ok.any()


def test_random_density_exact():
    g = Grid.random(10, 20, 0.15, np.random.default_rng(0))
    assert g.blocked.sum() == 30


def test_movingai_errors(tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n..\n")
    with pytest.raises(SceneError, match=r"bad.map: body must be 2 rows of 3 symbols"):
        Grid.from_movingai(bad)
    with pytest.raises(SceneError, match=r"nothere.map: cannot read map file"):
        Grid.from_movingai(tmp_path / "nothere.map")


def test_movingai_benchmark_map():
    from filmplan.mapf.movingai import benchmark_file

    g = Grid.from_movingai(benchmark_file("random-32-32-10.map"))
    assert (g.width, g.height) == (32, 32)
    assert 0.09 < g.blocked.mean() < 0.11


@pytest.mark.parametrize("seed", range(3))
def test_distance_maps_equal_distance_map_per_source(seed):
    rng = np.random.default_rng(seed)
    g = Grid.random(17, 11, 0.3, rng)  # several components and isolated cells
    sources = rng.integers(0, g.n_vertices, 40).tolist()  # free and blocked
    many = g.distance_maps(sources)
    assert many.dtype == np.int64
    for row, s in zip(many, sources, strict=True):
        assert row.tolist() == g.distance_map(s).tolist()
    assert (many == UNREACHABLE).any() and (many[many < UNREACHABLE] > 5).any()
