"""Goal tracks that film on their way (filmplan.approach)."""

import itertools
import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from filmplan import plan, random_scene
from filmplan.approach import approach_track, approach_tracks, moves, step_moves
from filmplan.grid import UNREACHABLE, Grid
from filmplan.mapf.validate import validate_paths
from filmplan.scene import Camera, PlannerSettings, TimeSettings
from filmplan.viewpoints import SIGHT_MARGIN


def _reach(grid, start, first):
    """Exact step distances from the drone at step 0 (its committed first move counted)."""
    if first is None:
        return grid.distance_maps([start])[0]
    return grid.distance_maps([first])[0] + 1


def _films(grid, camera, v, actor):
    x, y = grid.center(v)
    r = np.hypot(actor[0] - x, actor[1] - y)
    return bool(
        camera.min_range <= r <= camera.max_range
        and grid.line_of_sight((x, y), tuple(actor), SIGHT_MARGIN)
    )


def _legal(grid, blocks, k, u, v):
    """The move ``u -> v`` from step ``k - 1`` to ``k``, by the rules stated in
    :func:`filmplan.approach.step_moves` (written out here move by move)."""
    bv, be = blocks
    held = bv[min(k, len(bv) - 1)]
    held_before = bv[min(k - 1, len(bv) - 1)]
    edges = be[min(k - 1, len(be) - 1)]
    return (
        grid.is_free(*grid.cell(v))
        and (v == u or v in grid.neighbours(u))
        and v not in held
        and (u, v) not in edges
        and (v, u) not in edges
        and not (u != v and u in held and v in held_before)
    )


def _best_walk(
    grid, camera, blocks, start, first, goal, actor_track, H, taken_ends, others, lag=0, value=0.5
):
    """Every legal walk of ``H`` steps, by brute force: the least (distance of the end
    from the goal's end, cost) and the walks that reach it. A step not filming the actor
    costs ``H + 1``; with ``others`` twice that, or ``1 - value`` of twice that (rounded
    down) where it films one of them. With ``lag``,
    among the walks ending at most ``lag`` farther from the goal's end than the nearest
    cell within ``H`` steps, the least (cost + ``(H + 1) // 2`` per step farther, distance)
    where there is one."""

    def miss(v, k):
        if _films(grid, camera, v, actor_track[k]):
            return 0
        if others is None:
            return H + 1
        if any(_films(grid, camera, v, x) for x in others[k - 1]):
            return math.floor(2 * (H + 1) * (1 - value))
        return 2 * (H + 1)

    back = grid.distance_maps([goal[min(H, len(goal) - 1)]])[0]
    short = int(back[_reach(grid, start, first) <= H].min())
    rated = []  # (walk, distance of its end, cost)
    options = [(v, *grid.neighbours(v)) for v in range(grid.n_vertices)]
    for tail in itertools.product(range(5), repeat=H):
        walk, ok = [start], True
        for k, j in enumerate(tail, 1):
            here = options[walk[-1]]
            if j >= len(here):
                ok = False
                break
            v = here[j]
            if (k == 1 and first is not None and v != first) or not _legal(
                grid, blocks, k, walk[-1], v
            ):
                ok = False
                break
            walk.append(v)
        end = walk[-1] if ok else None
        later = range(H + 1, max(len(blocks[0]), len(blocks[1]) + 1) + 1)
        if not ok or end in taken_ends or not all(_legal(grid, blocks, k, end, end) for k in later):
            continue  # (the walk ends at H and stays on its last cell)
        cost = sum(
            miss(v, k) + (v != goal[min(k, len(goal) - 1)]) for k, v in enumerate(walk[1:], 1)
        )
        rated.append((tuple(walk), int(back[walk[-1]]), cost))
    near = [(w, d, c) for w, d, c in rated if d <= short + lag] if lag else []
    if near:
        keys = [(c + (H + 1) // 2 * (d - short), d) for _, d, c in near]
    else:
        near, keys = rated, [(d, c) for _, d, c in rated]
    best = min(keys, default=None)
    return best, [w for (w, _, _), key in zip(near, keys, strict=True) if key == best], back


@st.composite
def _grids(draw, widths, heights):
    """A map with about a quarter of its cells blocked, its first cell always free."""
    w, h = draw(widths), draw(heights)
    blocked = draw(st.lists(st.booleans(), min_size=2 * w * h, max_size=2 * w * h))
    rows = [
        "".join(
            "@" if blocked[2 * (j * w + i)] and blocked[2 * (j * w + i) + 1] else "."
            for i in range(w)
        )
        for j in range(h)
    ]
    return Grid.from_rows(["." + rows[0][1:], *rows[1:]])


@st.composite
def _small_cases(draw):
    grid = draw(_grids(st.integers(3, 5), st.integers(2, 4)))
    w, h = grid.width, grid.height
    free = [int(v) for v in grid.free_vertices()]
    H = draw(st.integers(1, 4))
    start = draw(st.sampled_from(free))
    first = draw(st.none() | st.sampled_from((start, *grid.neighbours(start))))
    goal = draw(st.lists(st.sampled_from(free), min_size=1, max_size=H + 1))
    actor_track = np.array(
        draw(
            st.lists(
                st.tuples(st.floats(0.0, w), st.floats(0.0, h)), min_size=H + 1, max_size=H + 1
            )
        )
    )
    camera = Camera(min_range=draw(st.floats(0.0, 1.5)), max_range=draw(st.floats(1.5, 4.0)))
    cells = st.frozensets(st.sampled_from(free), max_size=3)
    moves_ = st.frozensets(
        st.sampled_from([(u, v) for u in free for v in (u, *grid.neighbours(u))]), max_size=3
    )
    bv = (frozenset(), *draw(st.lists(cells, min_size=H, max_size=H)), frozenset())
    be = (*draw(st.lists(moves_, min_size=H + 1, max_size=H + 1)), frozenset())
    taken_ends = draw(st.frozensets(st.sampled_from(free), max_size=2)) - {goal[-1]}
    point = st.tuples(st.floats(0.0, w), st.floats(0.0, h))
    others = draw(
        st.none()
        | st.lists(st.lists(point, max_size=2), min_size=H, max_size=H).map(
            lambda steps: [np.array(x, dtype=float).reshape(-1, 2) for x in steps]
        )
    )
    return grid, camera, (bv, be), start, first, tuple(goal), actor_track, H, taken_ends, others


#: A swap with an actor (it walks from cell 1 at step 1 onto the drone's cell 0 at step 2)
#: would be the shortest way to the goal: the walk detours by the second row instead.
_SWAP = (
    Grid.from_rows(["....", "...."]),
    Camera(min_range=0.0, max_range=8.0),
    ((frozenset(), frozenset({1}), frozenset({0}), *(frozenset(),) * 5), (frozenset(),)),
    0,
    None,
    (3,),
    np.tile([2.0, 1.0], (7, 1)),
    6,
    frozenset(),
    None,
)

_OPEN = ((frozenset(),) * 6, (frozenset(),) * 6)
#: Found by fuzzing against a walk that priced a step behind at a third of a step filming
#: (1), not half (2): the walk ending a step behind the goal costs 11 against the goal's
#: 13, so at 2 they tie and the nearer end wins; at 1 the walk behind did.
_PRICE = (
    Grid.from_rows([".....", ".....", ".....", "....."]),
    Camera(min_range=0.0, max_range=2.0),
    (_OPEN[0][:5], _OPEN[1][:5]),
    0,
    None,
    (2,),
    np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 3.0], [0.0, 0.0]]),
    3,
    frozenset(),
    None,
)
#: Found by fuzzing against a walk that could end ``lag + 1`` steps behind.
_LAG = (
    Grid.from_rows(["....", "...@"]),
    Camera(min_range=0.0, max_range=2.0),
    _OPEN,
    2,
    3,
    (4,),
    np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [3.5, 0.0], [0.0, 0.0]]),
    4,
    frozenset(),
    None,
)

#: Found by fuzzing against a walk that priced a step filming another actor at half a
#: miss whatever ``value`` was: at value 1 that step is free, so the walk leaves its
#: goal's cell for two steps behind to film the actor at (1, 1) on its last step.
_VALUE = (
    Grid.from_rows(["...", "..."]),
    Camera(min_range=1.0, max_range=2.0),
    ((frozenset(),) * 5, (frozenset(),) * 5),
    0,
    None,
    (0,),
    np.zeros((4, 2)),
    3,
    frozenset(),
    [np.array(x, dtype=float).reshape(-1, 2) for x in ([], [], [(1.0, 1.0)])],
)


@settings(max_examples=150)
@given(_small_cases(), st.sampled_from((0, 1, 3)), st.sampled_from((0.5, 0.75, 0.0, 1.0)))
@example(_SWAP, 0, 0.5)
@example(_PRICE, 1, 0.5)
@example(_LAG, 1, 0.5)
@example(_VALUE, 3, 1.0)
def test_the_walk_is_the_best_legal_walk_by_brute_force(case, lag, value):
    grid, camera, blocks, start, first, goal, actor_track, H, taken_ends, others = case
    into = moves(grid)
    allowed = step_moves(into, ~grid.blocked.ravel(), blocks, H)
    reach = _reach(grid, start, first)
    got = approach_track(
        grid, camera, into, allowed, start, first, goal, actor_track, reach, taken_ends,
        others=others, lag=lag, value=value,
    )  # fmt: skip
    best, walks, back = _best_walk(
        grid, camera, blocks, start, first, goal, actor_track, H, taken_ends, others, lag, value
    )
    if best is None or max(best) >= UNREACHABLE:  # no walk, or the goal walled off
        assert got is None
        return
    assert got in walks, (got, best, walks[:3])


def test_the_walk_films_on_the_way_where_the_shortest_route_does_not():
    # The actor stands north of a wall, the drone west of it and its goal east. The
    # shortest route (10 moves) runs south of the wall, out of sight; with 12 steps to
    # go the walk takes the north side, 2 moves longer, and films from its first step.
    grid = Grid.from_rows([".........", ".........", "..@@@@@..", "..@@@@@..", "........."])
    start, goal = grid.vertex(0, 3), grid.vertex(8, 3)
    H = 12
    actor = np.tile([4.5, 0.5], (H + 1, 1))
    camera = Camera(min_range=0.5, max_range=6.0)
    into = moves(grid)
    allowed = step_moves(into, ~grid.blocked.ravel(), ((frozenset(),), (frozenset(),)), H)
    walk = approach_track(
        grid, camera, into, allowed, start, None, (goal,), actor, _reach(grid, start, None)
    )
    south = [grid.vertex(0, 3), *(grid.vertex(i, 4) for i in range(9)), goal, goal, goal]
    assert len(walk) == H + 1 and walk[-1] == goal
    assert [grid.cell(v) for v in walk[1:4]] == [(0, 2), (0, 1), (1, 1)]
    assert sum(_films(grid, camera, v, actor[k]) for k, v in enumerate(walk) if k) == 11
    assert sum(_films(grid, camera, v, actor[k]) for k, v in enumerate(south) if k) == 0


def test_the_walk_ends_where_the_drone_may_stay_after_the_horizon():
    # The goal's cell is free at the last step, but an actor crosses it just after (its
    # wait is blocked from step 2 to 3): the walk stops one cell short instead.
    grid = Grid.from_rows(["...."])
    H = 2
    blocks = ((frozenset(),) * 4, (frozenset(), frozenset(), frozenset({(2, 2)}), frozenset()))
    into = moves(grid)
    allowed = step_moves(into, ~grid.blocked.ravel(), blocks, H)
    actor = np.tile([3.5, 0.5], (H + 1, 1))
    walk = approach_track(
        grid, Camera(), into, allowed, 0, None, (2,), actor, _reach(grid, 0, None)
    )
    assert walk == (0, 1, 1)
    free = ((frozenset(),) * 4, (frozenset(),) * 4)
    allowed = step_moves(into, ~grid.blocked.ravel(), free, H)
    assert approach_track(
        grid, Camera(), into, allowed, 0, None, (2,), actor, _reach(grid, 0, None)
    ) == (0, 1, 2)


@st.composite
def _scenes(draw):
    grid = draw(_grids(st.integers(4, 7), st.integers(3, 6)))
    w, h = grid.width, grid.height
    free = [int(v) for v in grid.free_vertices()]
    m = draw(st.integers(1, min(4, len(free))))
    starts = draw(st.lists(st.sampled_from(free), min_size=m, max_size=m, unique=True))
    H = draw(st.integers(1, 6))
    goals = [
        tuple(draw(st.lists(st.sampled_from(free), min_size=1, max_size=H + 1))) for _ in range(m)
    ]
    n = draw(st.integers(1, 3))
    tracks = np.array(
        draw(
            st.lists(
                st.lists(
                    st.tuples(st.floats(0.0, w), st.floats(0.0, h)), min_size=H + 1, max_size=H + 1
                ),
                min_size=n,
                max_size=n,
            )
        )
    )
    actors = [draw(st.none() | st.integers(0, n - 1)) for _ in range(m)]
    cells = st.frozensets(st.sampled_from(free), max_size=2)
    bv = (frozenset(), *draw(st.lists(cells, min_size=H, max_size=H)), frozenset())
    be = (
        *draw(
            st.lists(
                st.frozensets(
                    st.sampled_from([(u, v) for u in free for v in (u, *grid.neighbours(u))]),
                    max_size=2,
                ),
                min_size=H + 1,
                max_size=H + 1,
            )
        ),
        frozenset(),
    )
    return grid, starts, goals, actors, tracks, (bv, be)


@settings(max_examples=150)
@given(_scenes(), st.booleans())
def test_approach_tracks_are_legal_routes_apart_from_each_other(case, share):
    grid, starts, goals, actors, tracks, blocks = case
    reach = grid.distance_maps(starts)
    got, approached = approach_tracks(
        grid,
        Camera(min_range=0.5, max_range=3.0),
        ~grid.blocked.ravel(),
        starts,
        None,
        goals,
        actors,
        tracks,
        blocks,
        reach,
        share,
    )
    finals = [g[-1] for g in goals]
    if len(set(finals)) == len(finals):  # as the route search needs them, and gets them
        assert len({t[-1] for t in got}) == len(got)
    walks = [d for d, done in enumerate(approached) if done]
    for d, track in enumerate(got):
        if d not in walks:
            assert track == tuple(goals[d])  # kept as it was
        else:
            assert actors[d] is not None and len(track) == tracks.shape[1]
    # The walks, read as routes of their own, break no rule of the route search's
    # independent checker: each from its drone's cell, legal step by step, and no two
    # on one cell or swapping.
    if not walks:
        return
    errors = validate_paths(
        grid,
        [starts[d] for d in walks],
        [got[d] for d in walks],
        [got[d] for d in walks],
        blocked_vertices=blocks[0],
        blocked_edges=blocks[1],
    )
    assert errors == []


def test_a_plan_that_approaches_films_more_than_one_that_flies_direct():
    """Two 10-drone, 10-actor scenes at 15 % obstacles, 10 s shots, planned with
    ``approach: direct``, ``film`` and ``share``: the walks that film on their way film
    at least 3 points more on the mean (measured: +8.0 and +4.9 points on these two),
    and sharing the actors nobody films at least one more (+1.7 and +5.4)."""
    got = {}
    for how in ("direct", "film", "share"):
        got[how] = np.mean(
            [
                plan(
                    random_scene(
                        10,
                        10,
                        0.15,
                        size=32,
                        seed=seed,
                        time=TimeSettings(duration=10.0),
                        planner=PlannerSettings(approach=how),
                    )
                ).metrics["coverage"]
                for seed in (1, 2)
            ]
        )
    assert got["film"] >= got["direct"] + 0.03, got
    assert got["share"] >= got["film"] + 0.01, got


#: The actor stands north of a wall, a drone west of it and its goal east (the shortest
#: route, 10 moves, runs south of the wall, out of sight of the north).
_WALL = Grid.from_rows([".........", ".........", "..@@@@@..", "..@@@@@..", "........."])


def test_a_walk_given_other_actors_films_them_where_it_cannot_film_its_own():
    grid, H = _WALL, 12
    start, goal = grid.vertex(0, 3), grid.vertex(8, 3)
    far = np.tile([40.0, 0.0], (H + 1, 1))  # its own actor, never in range
    north = np.array([4.5, 0.5])
    camera = Camera(min_range=0.5, max_range=3.0)
    into = moves(grid)
    allowed = step_moves(into, ~grid.blocked.ravel(), ((frozenset(),), (frozenset(),)), H)
    reach = _reach(grid, start, None)
    alone = approach_track(grid, camera, into, allowed, start, None, (goal,), far, reach)
    shared = approach_track(
        grid, camera, into, allowed, start, None, (goal,), far, reach, others=[north[None]] * H
    )
    # Alone nothing films: the walk is a shortest route (it leaves the goal fewest).
    assert sum(v != goal for v in alone[1:]) == grid.distance_maps([goal])[0][start] - 1
    assert not any(_films(grid, camera, v, north) for v in alone)
    # Given the other actor, it takes the north side and films it from its fourth step
    # (no cell within 3 m of it is nearer) until it turns south to its goal.
    films = [_films(grid, camera, v, north) for v in shared[1:]]
    assert shared[-1] == goal
    assert films[:3] == [False] * 3 and sum(films) >= 4, films


def test_shared_walks_film_the_actor_its_own_drone_cannot_film_yet():
    # Drone 0's own actor is never in range; actor 1, north of the wall, is drone 1's,
    # which starts south-east and films it only once round the wall, from step 5. With
    # ``share``, drone 0 takes the north side and films actor 1 at step 4, before it.
    grid, H = _WALL, 16
    starts = [grid.vertex(0, 3), grid.vertex(8, 4)]
    goals = [(grid.vertex(8, 3),), (grid.vertex(5, 1),)]
    tracks = np.stack([np.tile([40.0, 0.0], (H + 1, 1)), np.tile([4.5, 0.5], (H + 1, 1))])
    camera = Camera(min_range=0.5, max_range=3.0)
    nothing = ((frozenset(),), (frozenset(),))

    def both_ways():
        """``{share: tracks}``; every drone walks both ways."""
        out = {}
        for share in (False, True):
            out[share], walked = approach_tracks(
                grid, camera, ~grid.blocked.ravel(), starts, None, goals, [0, 1], tracks,
                nothing, grid.distance_maps(starts), share,
            )  # fmt: skip
            assert walked == (True, True)
        return out

    got = both_ways()
    films = {
        share: [[_films(grid, camera, v, tracks[1, k]) for k, v in enumerate(w)] for w in t]
        for share, t in got.items()
    }
    assert not any(films[False][0])  # alone, drone 0 films nothing on its way
    extra = [k for k in range(1, H + 1) if films[True][0][k] and not films[True][1][k]]
    assert extra == [4], films[True]
    assert got[True][0][-1] == goals[0][0] and got[True][1][-1] == goals[1][0]
    errors = validate_paths(grid, starts, got[True], got[True])
    assert errors == []
    # Drone 1 starting beside its actor films it from the first step: nobody needs
    # drone 0 there, and its walk stays the shortest.
    starts[1] = grid.vertex(4, 1)
    got = both_ways()
    assert all(_films(grid, camera, v, tracks[1, k]) for k, v in enumerate(got[True][1]))
    assert got[True][0] == got[False][0]


@settings(max_examples=100)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.booleans())
def test_sight_lines_kept_across_calls_are_the_ones_computed_afresh(seed, calls, renew):
    """``_films`` with one table of sight lines shared by several calls (targets repeated
    across and within calls, cells overlapping), or with ``renew`` a new table per call
    taking over the last one's (as each re-plan does), answers what the coverage oracle
    does, cell by cell, and what a call with no table does."""
    from filmplan.approach import Sights
    from filmplan.approach import _films as films

    rng = np.random.default_rng(seed)
    grid = Grid.random(12, 10, 0.2, rng)
    camera = Camera(fov_deg=90.0, min_range=1.0, max_range=4.0)
    free = np.flatnonzero(~grid.blocked.ravel())
    points = rng.uniform((0.0, 0.0), (12.0, 10.0), (4, 2)).round(1)
    known = Sights(grid.n_vertices)
    for call in range(calls):
        if renew and call:
            last = known
            known = Sights(grid.n_vertices, previous=last)
            assert last.previous is None  # one table back is kept, no more
            seen = last.points[: len(last.index)]  # taken over with what was known
            rows = known.rows(seen)
            assert np.array_equal(known.table[rows], last.table[: len(seen)])
        steps = int(rng.integers(1, 4))
        cells = [np.unique(rng.choice(free, int(rng.integers(0, 12)))) for _ in range(steps)]
        targets = [points[rng.choice(4, int(rng.integers(0, 3)))] for _ in range(steps)]
        got = films(grid, camera, cells, targets, known)
        assert [g.tolist() for g in got] == [
            g.tolist() for g in films(grid, camera, cells, targets)
        ]
        for at, pts, g in zip(cells, targets, got, strict=True):
            want = [any(_films(grid, camera, int(v), p) for p in pts) for v in at]
            assert g.tolist() == want
