"""Space-time A* on integer graphs: constraints, goal tracks, parking, termination."""

from filmplan.grid import UNREACHABLE
from filmplan.mapf.astar import edge_key, space_time_astar, vertex_key

# A corridor 0 - 1 - 2 - 3 - 4 with a pocket 5 above vertex 2.
MOVES = [(0, 1), (1, 0, 2), (2, 1, 3, 5), (3, 2, 4), (4, 3), (5, 2)]
N = 6


def dist_from(goal):
    from collections import deque

    d = [UNREACHABLE] * N
    d[goal] = 0
    q = deque([goal])
    while q:
        u = q.popleft()
        for w in MOVES[u]:
            if d[w] == UNREACHABLE:
                d[w] = d[u] + 1
                q.append(w)
    return d


def run(start, track, horizon=8, vf=(), ef=(), **kw):
    return space_time_astar(
        start=start,
        n_vertices=N,
        moves=MOVES,
        heuristic=kw.pop("heuristic", [dist_from(track[-1])] if track else [[0] * N]),
        track=track,
        horizon=horizon,
        vertex_forbidden=set(vf),
        edge_forbidden=set(ef),
        **kw,
    )


def test_free_corridor():
    plan = run(0, [4])
    assert plan.path == (0, 1, 2, 3, 4) and plan.cost == 4 and plan.status == "found"


def test_already_on_goal():
    plan = run(4, [4])
    assert plan.path == (4,) and plan.cost == 0


def test_vertex_constraint_makes_it_wait():
    plan = run(0, [4], vf=[vertex_key(2, 2, N, 8)])
    assert plan.cost == 5 and plan.path[2] != 2


def test_edge_constraint():
    plan = run(0, [4], ef=[edge_key(1, 2, 1, N, 8)])
    assert plan.cost == 5
    assert (plan.path[1], plan.path[2]) != (1, 2)


def test_constraint_on_goal_after_arrival_forces_a_later_join():
    # Goal 4 is forbidden at step 6: arriving at step 4 and staying would break it.
    plan = run(0, [4], vf=[vertex_key(4, 6, N, 8)])
    assert plan.cost == 7
    assert plan.path[6] != 4 and plan.path[-1] == 4


def test_goal_forbidden_forever_ends_with_no_path():
    # Forbidden on the capped layer (step >= horizon) means forever.
    plan = run(0, [4], horizon=3, vf=[vertex_key(4, 3, N, 3)])
    assert plan.status == "no_path" and plan.path == () and plan.cost is None
    assert plan.expanded <= 4 * N


def test_unreachable_goal_is_no_path():
    moves = [(0, 1), (1, 0), (2,)]
    plan = space_time_astar(
        start=0,
        n_vertices=3,
        moves=moves,
        heuristic=[[UNREACHABLE] * 3],
        track=[2],
        horizon=1,
        vertex_forbidden=set(),
        edge_forbidden=set(),
    )
    assert plan.status == "no_path"


def test_start_forbidden():
    assert run(0, [4], vf=[vertex_key(0, 0, N, 8)]).status == "no_path"


def test_moving_goal_track_is_followed_to_its_end():
    # The goal slides 4 -> 3 -> 2 -> 1 -> 0; the agent meets it at step 2 on vertex 2.
    track = [4, 3, 2, 1, 0]
    # Exact earliest-meeting bound of the env docstring, written out directly.
    rows = [[0] * N for _ in range(5)]
    for k in range(5):
        for v in range(N):
            rows[k][v] = min(
                [kk - k for kk in range(k, 5) if dist_from(track[kk])[v] <= kk - k]
                + [max(4 - k, dist_from(0)[v])]
            )
    plan = run(0, track, heuristic=rows)
    assert plan.cost == 2
    assert plan.path == (0, 1, 2, 1, 0)


def test_track_jump_cannot_be_joined_before_it():
    # The track jumps 0 -> 4 between steps 0 and 1: the agent on 0 cannot join at 0.
    plan = run(0, [0, 4])
    assert plan.cost == 4 and plan.path[-1] == 4


def test_park_mode_leaves_a_vertex_taken_forever():
    # Vertex 2 (the start) is forbidden from step 2 forever; park anywhere else.
    forb = [vertex_key(2, k, N, 4) for k in range(2, 5)]
    plan = run(2, None, horizon=4, vf=forb)
    assert plan.status == "found" and plan.path[-1] != 2 and plan.cost == 1


def test_conflict_avoidance_breaks_ties():
    # Waiting at 0 or at 1 costs the same; the table says vertex 1 is busy at step 1.
    forb = [vertex_key(2, 2, N, 8)]
    assert run(0, [3], vf=forb).path[1] == 1
    cat = {vertex_key(1, 1, N, 8): 1}
    plan = run(0, [3], vf=forb, cat_vertex=cat)
    assert plan.cost == 4 and plan.path[1] == 0


def test_deadline_in_the_past_gives_time_limit():
    import time

    moves = [tuple(w for w in (v, v - 1, v + 1) if 0 <= w < 3000) for v in range(3000)]
    plan = space_time_astar(
        start=0,
        n_vertices=3000,
        moves=moves,
        heuristic=[[0] * 3000],
        track=[2999],
        horizon=1,
        vertex_forbidden=set(),
        edge_forbidden=set(),
        deadline=time.perf_counter() - 1.0,
    )
    assert plan.status == "time_limit" and plan.path == ()
