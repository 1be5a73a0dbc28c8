"""The space-time A* of :func:`~filmplan.mapf.astar.space_time_astar`, compiled (numba).

The CBS low level is the planner's hot path: most of a route search is spent in it.
This module runs the same search — same states, same order of expansion, same ties,
so the same path — on arrays in a loop compiled by numba, and
:meth:`~filmplan.mapf.env.GraphEnvironment.plan` uses it;
:func:`~filmplan.mapf.astar.space_time_astar` stays the readable reference, which the
tests hold it equal to.

What the compiled search reads
------------------------------
- the moves as a padded array ``nbr[v, j]`` with ``deg[v]`` of them valid (the wait
  first, as in ``moves[v]``), so a move is also its *slot* ``j``;
- the heuristic rows as one ``(rows, n)`` array;
- the forbidden vertex keys and move keys as arrays of the integer keys of
  :mod:`filmplan.mapf.astar`, which it marks in dense tables (a move key becomes
  ``(k * n + u) * D + j``, ``D`` the width of ``nbr``);
- the conflict-avoidance table as dense counts in that layout, kept up to date by the
  environment (:class:`~filmplan.mapf.env.GraphEnvironment`) as paths change.

The dense tables of one search are not cleared for the next: every mark carries the
number of the search that made it (a *generation*), so a table entry counts only if it
carries the current one. :class:`Scratch` owns them and grows them when a search needs
more layers. The compiled loop stops every
:data:`~filmplan.mapf.astar.CLOCK_EVERY` expansions so that Python can look at the
clock (numba cannot), and when its heap is full, and resumes where it stopped.

Why numba: the loop is a binary heap and array look-ups, which numba compiles to what
C would be; a C extension would need a compiler on every user's machine. The compiled
functions are cached on disk (``cache=True``), so only the first run on a machine pays
the compilation (12 s measured on a busy 2-core machine; loading the cache takes a
later process about 1 s). Measured in ``results/speed/lowlevel.md``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from collections.abc import Set as AbstractSet

import numba as nb
import numpy as np

from filmplan.grid import UNREACHABLE
from filmplan.mapf.astar import CLOCK_EVERY, CONFLICT_SPAN, AgentPlan, PlanStatus, SearchInputs
from filmplan.mapf.mdd import MDD

__all__ = [
    "Scratch",
    "compiled_astar",
    "compiled_mdd",
    "distances_from",
    "obstacle_flags",
    "track_rows",
]

# How a call of the compiled loop ended.
_PAUSED, _FOUND, _NO_PATH, _GROW = 0, 1, 2, 3
# Fields of the state array shared by the calls of one search.
_SIZE, _EXPANDED, _GEN, _GOAL_KEY, _GOAL_K = range(5)


class Scratch:
    """The dense tables of one environment's searches, reused from search to search.

    Not safe to share between threads: each environment has its own.
    """

    __slots__ = ("stamp", "best", "parent", "vmark", "emark", "heap", "state")

    def __init__(self) -> None:
        self.stamp = np.zeros(0, dtype=np.int64)
        self.best = np.zeros(0, dtype=np.int64)
        self.parent = np.zeros(0, dtype=np.int64)
        self.vmark = np.zeros(0, dtype=np.int64)
        self.emark = np.zeros(0, dtype=np.int64)
        self.heap = np.zeros((1024, 4), dtype=np.int64)
        self.state = np.zeros(5, dtype=np.int64)

    def ensure(self, states: int, width: int) -> None:
        """Room for ``states`` vertex keys and ``states * width`` move keys."""
        if self.stamp.size < states:
            size = max(states, 2 * self.stamp.size)
            self.stamp = np.zeros(size, dtype=np.int64)
            self.best = np.zeros(size, dtype=np.int64)
            self.parent = np.zeros(size, dtype=np.int64)
            self.vmark = np.zeros(size, dtype=np.int64)
        if self.emark.size < states * width:
            self.emark = np.zeros(max(states * width, 2 * self.emark.size), dtype=np.int64)

    def next_generation(self) -> int:
        """Number the next search (marks of earlier ones stop counting)."""
        self.state[_GEN] += 1
        return int(self.state[_GEN])


@nb.njit(cache=True, nogil=True)
def _slot(nbr: np.ndarray, deg: np.ndarray, u: int, v: int) -> int:
    """Index of the move ``u -> v`` in ``nbr[u]``, -1 if there is none."""
    for j in range(deg[u]):
        if nbr[u, j] == v:
            return j
    return -1


@nb.njit(cache=True, nogil=True)
def _move_slot(graph: tuple, key: int) -> int:  # pragma: no cover - compiled
    """The dense slot ``(step * n + u) * width + j`` of the move key ``(step * n + u) * n
    + v`` (the move ``u -> v`` leaving at ``step``, ``nbr[u, j] == v``); -1 where
    ``u -> v`` is not a move."""
    nbr, deg = graph
    n, width = nbr.shape
    q, v = divmod(key, n)
    step, u = divmod(q, n)
    j = _slot(nbr, deg, u, v)
    return -1 if j < 0 else (step * n + u) * width + j


@nb.njit(cache=True, nogil=True)
def _mark(marks: tuple, graph: tuple, keys: tuple, gen: int) -> None:  # pragma: no cover - compiled
    """Mark the forbidden vertex and move keys with generation ``gen``."""
    vmark, emark = marks
    vkeys, ekeys = keys
    for key in vkeys:
        if key < vmark.size:
            vmark[key] = gen
    for key in ekeys:
        e = _move_slot(graph, key)
        if 0 <= e < emark.size:
            emark[e] = gen


@nb.njit(cache=True, nogil=True)
def _flags(graph: tuple, keys: tuple, layers: int) -> tuple:  # pragma: no cover - compiled
    """Dense flags of forbidden vertex and move keys over ``layers`` steps (the
    moving obstacles of an environment, made once)."""
    n, width = graph[0].shape
    vflag = np.zeros(layers * n, dtype=np.bool_)
    eflag = np.zeros(layers * n * width, dtype=np.bool_)
    vkeys, ekeys = keys
    for key in vkeys:
        if key < vflag.size:
            vflag[key] = True
    for key in ekeys:
        e = _move_slot(graph, key)
        if 0 <= e < eflag.size:
            eflag[e] = True
    return vflag, eflag


@nb.njit(inline="always")
def _vbad(marks: tuple, key: int, gen: int) -> bool:  # pragma: no cover - compiled
    """Whether vertex key ``key`` is forbidden (this search's marks or the flags)."""
    vmark, emark, vflag, eflag = marks
    return vmark[key] == gen or (vflag.size > 0 and vflag[key])


@nb.njit(inline="always")
def _ebad(marks: tuple, slot: int, gen: int) -> bool:  # pragma: no cover - compiled
    """Whether move slot ``slot`` is forbidden (this search's marks or the flags)."""
    vmark, emark, vflag, eflag = marks
    return emark[slot] == gen or (eflag.size > 0 and eflag[slot])


@nb.njit(cache=True, nogil=True)
def _track_goals(
    track: np.ndarray, horizon: int, graph: tuple, marks: tuple, gen: int, goal_at: np.ndarray
) -> int:  # pragma: no cover - compiled
    """:func:`~filmplan.mapf.astar.track_goals` on the marked tables: fills
    ``goal_at`` and returns ``final_from``."""
    nbr, deg = graph
    n, width = nbr.shape
    last = track.size - 1
    g_last = track[last]
    busy = -1
    for k in range(horizon, -1, -1):
        if _vbad(marks, k * n + g_last, gen) or (
            deg[g_last] > 0 and _ebad(marks, (k * n + g_last) * width, gen)
        ):
            busy = k
            break
    if busy >= horizon or deg[g_last] == 0:
        final_from = UNREACHABLE
    else:
        final_from = max(last, busy + 1)
    ok = final_from == last
    for k in range(last - 1, -1, -1):
        a, b = track[k], track[k + 1]
        j = _slot(nbr, deg, a, b)
        ok = (
            ok
            and j >= 0
            and not _vbad(marks, k * n + a, gen)
            and not _ebad(marks, (k * n + a) * width + j, gen)
        )
        goal_at[k] = a if ok else -1
    return final_from


@nb.njit(cache=True, nogil=True)
def _push(heap: np.ndarray, size: int, f: int, c: int, negk: int, v: int) -> None:
    """Push ``(f, c, negk, v)`` on the binary min-heap ``heap[:size]`` (tuple order)."""
    i = size
    heap[i, 0], heap[i, 1], heap[i, 2], heap[i, 3] = f, c, negk, v
    while i > 0:
        p = (i - 1) >> 1
        if (heap[p, 0], heap[p, 1], heap[p, 2], heap[p, 3]) <= (f, c, negk, v):
            break
        heap[i, 0], heap[i, 1], heap[i, 2], heap[i, 3] = (
            heap[p, 0],
            heap[p, 1],
            heap[p, 2],
            heap[p, 3],
        )
        i = p
    heap[i, 0], heap[i, 1], heap[i, 2], heap[i, 3] = f, c, negk, v


@nb.njit(cache=True, nogil=True)
def _pop(heap: np.ndarray, size: int) -> tuple:
    """Pop the least entry of ``heap[:size]``; the heap keeps ``size - 1`` entries."""
    top = (heap[0, 0], heap[0, 1], heap[0, 2], heap[0, 3])
    size -= 1
    last = (heap[size, 0], heap[size, 1], heap[size, 2], heap[size, 3])
    i = 0
    while True:
        a = 2 * i + 1
        if a >= size:
            break
        b = a + 1
        if b < size and (heap[b, 0], heap[b, 1], heap[b, 2], heap[b, 3]) < (
            heap[a, 0],
            heap[a, 1],
            heap[a, 2],
            heap[a, 3],
        ):
            a = b
        if last <= (heap[a, 0], heap[a, 1], heap[a, 2], heap[a, 3]):
            break
        heap[i, 0], heap[i, 1], heap[i, 2], heap[i, 3] = (
            heap[a, 0],
            heap[a, 1],
            heap[a, 2],
            heap[a, 3],
        )
        i = a
    heap[i, 0], heap[i, 1], heap[i, 2], heap[i, 3] = last
    return top


@nb.njit(cache=True, nogil=True)
def _run(
    tables: tuple,
    marks: tuple,
    graph: tuple,
    rows: np.ndarray,
    goal: tuple,
    ints: np.ndarray,
) -> int:  # pragma: no cover - compiled; a hot loop, long on purpose
    """The loop of :func:`~filmplan.mapf.astar.space_time_astar` until it finds a goal,
    proves there is none, has expanded a multiple of ``CLOCK_EVERY`` states (when
    ``ints[5]``) or needs a larger heap. Its progress lives in ``state``."""
    state, stamp, best, parent, heap, cat_v, cat_e = tables
    nbr, deg = graph
    goal_at, busy = goal
    n, width = nbr.shape
    S, last, g_last, final_from, min_join, pause = (
        ints[0],
        ints[1],
        ints[2],
        ints[3],
        ints[4],
        ints[5],
    )
    park, use_cat_e = ints[6] != 0, ints[7] != 0
    span = CONFLICT_SPAN
    n_rows = rows.shape[0]
    gen = state[2]
    size = state[0]
    expanded = state[1]
    while size > 0:
        if size + width > heap.shape[0]:
            state[0], state[1] = size, expanded
            return 3
        f, c, negk, v = _pop(heap, size)
        size -= 1
        k = -negk
        key = (k if k < S else S) * n + v
        if best[key] < 0:
            continue
        best[key] = -1
        if park:
            if busy[v] < k:
                state[0], state[1], state[3], state[4] = size, expanded, key, k
                return 1
        elif k < min_join:
            pass
        elif k < last:
            if goal_at[k] == v:
                state[0], state[1], state[3], state[4] = size, expanded, key, k
                return 1
        elif v == g_last and k >= final_from:
            state[0], state[1], state[3], state[4] = size, expanded, key, k
            return 1
        expanded += 1
        k1 = k + 1
        ck = k if k < S else S
        ck1 = k1 if k1 < S else S
        base = ck1 * n
        r = ck1 if ck1 < n_rows else n_rows - 1
        ebase = (ck * n + v) * width
        gk = k1 * span
        for j in range(deg[v]):
            w = nbr[v, j]
            nkey = base + w
            if _vbad(marks, nkey, gen) or _ebad(marks, ebase + j, gen):
                continue
            hw = rows[r, w]
            if hw >= UNREACHABLE:
                continue
            nc = c
            if cat_v.size:
                nc += cat_v[nkey]
            if use_cat_e and w != v:
                nc += cat_e[ebase + j]
            score = gk + nc
            if stamp[nkey] == gen and best[nkey] <= score:
                continue
            stamp[nkey] = gen
            best[nkey] = score
            parent[nkey] = key
            _push(heap, size, k1 + hw, nc, -k1, w)
            size += 1
        if pause and expanded % CLOCK_EVERY == 0:
            state[0], state[1] = size, expanded
            return 0
    state[0], state[1] = size, expanded
    return 2


def compiled_astar(
    *,
    start: int,
    graph: tuple[np.ndarray, np.ndarray],
    rows: np.ndarray,
    inputs: SearchInputs,
    cat: tuple[np.ndarray, np.ndarray] | None,
    scratch: Scratch,
    deadline: float | None = None,
    obstacles: tuple[np.ndarray, np.ndarray] | None = None,
) -> AgentPlan:
    """:func:`~filmplan.mapf.astar.space_time_astar` on arrays: the same answer.

    Parameters
    ----------
    start : int
        Vertex at step 0.
    graph : (ndarray, ndarray)
        ``nbr`` (n, D) and ``deg`` (n,): the moves of every vertex (wait first).
    rows : ndarray
        Heuristic rows ``(rows, n)``, int64; the last row serves every later step.
    inputs : SearchInputs
        Track, static horizon, forbidden keys and earliest join.
    cat : (ndarray, ndarray) or None
        Dense conflict-avoidance counts: by vertex key, and by move slot
        ``(k * n + u) * D + j`` of the move that would swap with another agent's; both
        cover at least ``horizon + 1`` layers. None: no tie-breaking.
    scratch : Scratch
        The tables this search may use (its environment's).
    deadline : float, optional
        ``time.perf_counter()`` value [s] after which the search gives up.
    obstacles : (ndarray, ndarray), optional
        Flags of the moving obstacles' vertex keys and move slots (:func:`obstacle_flags`)
        when ``inputs`` holds the keys beyond them apart (``vertex_extra``,
        ``edge_extra``): then only those are marked per search.
    """
    nbr, deg = graph
    n, width = nbr.shape
    S = inputs.horizon
    track = inputs.track
    if track is not None and S <= len(track) - 1:
        raise ValueError(f"horizon {S} must exceed the goal track end {len(track) - 1}")
    if inputs.min_join and S <= inputs.min_join:
        raise ValueError(f"horizon {S} must exceed min_join {inputs.min_join}")
    vforb = inputs.vertex_forbidden
    h0 = int(rows[0, start])
    if start in vforb or deg[start] == 0 or h0 >= UNREACHABLE:
        return AgentPlan(path=(), cost=None, expanded=0, status=PlanStatus.NO_PATH)

    marks, gen = _forbid(scratch, graph, inputs, obstacles)
    park = track is None
    if park:
        busy = np.full(n, -1, dtype=np.int64)
        vkeys = _keys(vforb)
        if vkeys.size:
            np.maximum.at(busy, vkeys % n, vkeys // n)
        goal_at = np.zeros(0, dtype=np.int64)
        last, g_last, final_from = 0, -1, UNREACHABLE
    else:
        arr = np.asarray(track, dtype=np.int64)
        goal_at = np.full(max(arr.size - 1, 0), -1, dtype=np.int64)
        final_from = _track_goals(arr, S, graph, marks, gen, goal_at)
        last, g_last = arr.size - 1, int(arr[-1])
        busy = np.zeros(0, dtype=np.int64)
    cat_v, cat_e = cat if cat is not None else (np.zeros(0, np.int32), np.zeros(0, np.int32))
    use_cat_e = int(cat_e.size > 0)
    ints = np.array(
        [
            S,
            last,
            g_last,
            final_from,
            inputs.min_join,
            int(deadline is not None),
            int(park),
            use_cat_e,
        ],
        dtype=np.int64,
    )
    state = scratch.state
    state[_SIZE], state[_EXPANDED] = 1, 0
    scratch.stamp[start] = gen
    scratch.best[start] = 0
    scratch.parent[start] = -1
    scratch.heap[0] = (h0, 0, 0, start)
    while True:
        tables = (state, scratch.stamp, scratch.best, scratch.parent, scratch.heap, cat_v, cat_e)
        code = _run(tables, marks, graph, rows, (goal_at, busy), ints)
        if code == _GROW:
            scratch.heap = np.concatenate([scratch.heap, np.zeros_like(scratch.heap)])
        elif code == _PAUSED:
            if deadline is not None and time.perf_counter() > deadline:
                return AgentPlan(
                    path=(),
                    cost=None,
                    expanded=int(state[_EXPANDED]),
                    status=PlanStatus.TIME_LIMIT,
                )
        else:
            break
    expanded = int(state[_EXPANDED])
    if code == _NO_PATH:
        return AgentPlan(path=(), cost=None, expanded=expanded, status=PlanStatus.NO_PATH)
    goal_k = int(state[_GOAL_K])
    path = _walk_back(scratch.parent, int(state[_GOAL_KEY]), n)
    if track is not None:
        path.extend(track[goal_k + 1 :])
    return AgentPlan(path=tuple(path), cost=goal_k, expanded=expanded, status=PlanStatus.FOUND)


@nb.njit(cache=True, nogil=True)
def _bfs(nbr: np.ndarray, deg: np.ndarray, source: int) -> np.ndarray:  # pragma: no cover
    dist = np.full(nbr.shape[0], UNREACHABLE, dtype=np.int64)
    queue = np.empty(nbr.shape[0], dtype=np.int64)
    dist[source] = 0
    queue[0] = source
    head, tail = 0, 1
    while head < tail:
        u = queue[head]
        head += 1
        du = dist[u] + 1
        for j in range(deg[u]):
            w = nbr[u, j]
            if dist[w] == UNREACHABLE:
                dist[w] = du
                queue[tail] = w
                tail += 1
    return dist


def distances_from(graph: tuple[np.ndarray, np.ndarray], source: int) -> list[int]:
    """Exact distances [steps] from ``source`` over the moves of ``graph`` (``nbr``,
    ``deg``), :data:`~filmplan.grid.UNREACHABLE` where there is no path: the breadth-
    first search of :func:`filmplan.grid.bfs`, compiled."""
    return _bfs(graph[0], graph[1], source).tolist()


@nb.njit(cache=True, nogil=True)
def _mdd_levels(
    graph: tuple, rows: np.ndarray, marks: tuple, ints: np.ndarray
) -> tuple:  # pragma: no cover - compiled
    """The two passes of :func:`~filmplan.mapf.mdd.build_mdd` on marked tables: the
    kept vertices of every level (``verts``, level ``k`` at ``vstart[k]:vstart[k+1]``)
    and their successors (``succ``, vertex ``i``'s at ``sstart[i]:sstart[i+1]``);
    empty when the start is not kept."""
    nbr, deg = graph
    n, width = nbr.shape
    start, cost, S, goal, gen = ints[0], ints[1], ints[2], ints[3], ints[4]
    n_rows = rows.shape[0]
    # Forward: every state reachable from (start, 0) that can still join by ``cost``.
    fwd = np.empty(64, dtype=np.int64)
    fstart = np.zeros(cost + 2, dtype=np.int64)
    seen = np.full(n, -1, dtype=np.int64)
    fwd[0] = start
    size = 1
    fstart[1] = 1
    for k in range(cost):
        k1 = k + 1
        ck = k if k < S else S
        ck1 = k1 if k1 < S else S
        r = k1 if k1 < n_rows else n_rows - 1
        slack = cost - k1
        for i in range(fstart[k], fstart[k + 1]):
            v = fwd[i]
            ebase = (ck * n + v) * width
            for j in range(deg[v]):
                w = nbr[v, j]
                h = rows[r, w]
                if seen[w] == k1 or h > slack or h >= UNREACHABLE:
                    continue
                if _vbad(marks, ck1 * n + w, gen) or _ebad(marks, ebase + j, gen):
                    continue
                seen[w] = k1
                if size == fwd.size:
                    fwd = np.concatenate((fwd, np.empty(fwd.size, dtype=np.int64)))
                fwd[size] = w
                size += 1
        fstart[k + 2] = size
        if size == fstart[k + 1]:
            return fwd[:0], fstart[:1], fwd[:0], fstart[:1]
    # Backward from (goal, cost): keep the states with a move into a kept state.
    kept = np.full(n, -1, dtype=np.int64)
    found = False
    for i in range(fstart[cost], fstart[cost + 1]):
        if fwd[i] == goal:
            found = True
    if not found:
        return fwd[:0], fstart[:1], fwd[:0], fstart[:1]
    keep = np.zeros(size, dtype=np.bool_)
    nsucc = np.zeros(size, dtype=np.int64)
    succ_of = np.full((size, width), -1, dtype=np.int64)
    for i in range(fstart[cost], fstart[cost + 1]):
        keep[i] = fwd[i] == goal
    kept[goal] = cost
    for k in range(cost - 1, -1, -1):
        ck = k if k < S else S
        for i in range(fstart[k], fstart[k + 1]):
            u = fwd[i]
            ebase = (ck * n + u) * width
            for j in range(deg[u]):
                w = nbr[u, j]
                if kept[w] == k + 1 and not _ebad(marks, ebase + j, gen):
                    succ_of[i, nsucc[i]] = w
                    nsucc[i] += 1
            keep[i] = nsucc[i] > 0
        for i in range(fstart[k], fstart[k + 1]):
            if keep[i]:
                kept[fwd[i]] = k
    if not keep[0]:
        return fwd[:0], fstart[:1], fwd[:0], fstart[:1]
    verts = np.empty(size, dtype=np.int64)
    vstart = np.zeros(cost + 2, dtype=np.int64)
    succ = np.empty(size * width, dtype=np.int64)
    sstart = np.zeros(size + 1, dtype=np.int64)
    m = 0
    t = 0
    for k in range(cost + 1):
        for i in range(fstart[k], fstart[k + 1]):
            if keep[i]:
                verts[m] = fwd[i]
                for x in range(nsucc[i]):
                    succ[t] = succ_of[i, x]
                    t += 1
                m += 1
                sstart[m] = t
        vstart[k + 1] = m
    return verts[:m], vstart, succ[:t], sstart[: m + 1]


def compiled_mdd(
    *,
    start: int,
    graph: tuple[np.ndarray, np.ndarray],
    rows: np.ndarray,
    inputs: SearchInputs,
    cost: int,
    scratch: Scratch,
    obstacles: tuple[np.ndarray, np.ndarray] | None = None,
) -> MDD:
    """:func:`~filmplan.mapf.mdd.build_mdd` on arrays: the same diagram (levels hold the
    same vertices and successors; the order of a level's keys may differ). Arguments as
    for :func:`compiled_astar`."""
    track = inputs.track
    if track is None:
        raise ValueError("an MDD needs a goal track")
    nbr, deg = graph
    n, width = nbr.shape
    S = inputs.horizon
    tr = tuple(track)
    empty = MDD(cost=cost, levels=(), track=tr)
    if start in inputs.vertex_forbidden or deg[start] == 0 or rows[0, start] > cost:
        return empty
    marks, gen = _forbid(scratch, graph, inputs, obstacles)
    arr = np.asarray(tr, dtype=np.int64)
    goal_at = np.full(max(arr.size - 1, 0), -1, dtype=np.int64)
    final_from = _track_goals(arr, S, graph, marks, gen, goal_at)
    last = arr.size - 1
    if cost < last:
        goal = int(goal_at[cost])
        if goal < 0:
            return empty
    elif cost < final_from:
        return empty
    else:
        goal = tr[last]
    ints = np.array([start, cost, S, goal, gen], dtype=np.int64)
    verts, vstart, succ, sstart = _mdd_levels(graph, rows, marks, ints)
    if verts.size == 0:
        return empty
    vl, vs, sl, ss = verts.tolist(), vstart.tolist(), succ.tolist(), sstart.tolist()
    levels = tuple(
        {vl[i]: tuple(sl[ss[i] : ss[i + 1]]) for i in range(vs[k], vs[k + 1])}
        for k in range(cost + 1)
    )
    return MDD(cost=cost, levels=levels, track=tr)


@nb.njit(cache=True, nogil=True)
def _track_rows(
    nbr: np.ndarray, deg: np.ndarray, dist: np.ndarray, track: np.ndarray
) -> np.ndarray:  # pragma: no cover
    n, width = nbr.shape
    last = track.size - 1
    table = np.empty((track.size, n), dtype=np.int64)
    table[last] = dist
    for k in range(last - 1, -1, -1):
        nxt = table[k + 1]
        for v in range(n):
            m = nxt[nbr[v, 0]]
            for j in range(1, width):
                m = min(m, nxt[nbr[v, j]])
            table[k, v] = min(m + 1, UNREACHABLE)
        if deg[track[k]] > 0:
            table[k, track[k]] = 0
    return table


def track_rows(
    graph: tuple[np.ndarray, np.ndarray], dist: Sequence[int], track: Sequence[int]
) -> np.ndarray:
    """The heuristic rows of a goal track
    (:meth:`~filmplan.mapf.env.GraphEnvironment.heuristic_rows`): ``h[T] = dist`` (the
    distances to the track's last vertex) and, going back, ``h[k][v] = 0`` on a usable
    ``g[k]``, else one more than the least ``h[k + 1]`` over ``v``'s moves (``nbr``
    padded with ``v`` itself); capped at :data:`~filmplan.grid.UNREACHABLE`."""
    nbr, deg = graph
    return _track_rows(
        nbr, deg, np.asarray(dist, dtype=np.int64), np.asarray(track, dtype=np.int64)
    )


def obstacle_flags(
    graph: tuple[np.ndarray, np.ndarray], keys: tuple[AbstractSet[int], AbstractSet[int]], span: int
) -> tuple[np.ndarray, np.ndarray]:
    """Dense flags of the encoded moving obstacles ``keys`` (vertex keys, move keys) for
    steps ``0 .. span``: what an environment makes once and every search reads."""
    return _flags(graph, (_keys(keys[0]), _keys(keys[1])), span + 1)


def _forbid(
    scratch: Scratch,
    graph: tuple[np.ndarray, np.ndarray],
    inputs: SearchInputs,
    obstacles: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[tuple, int]:
    """Mark one search's forbidden keys in ``scratch`` under a new generation: only the
    keys beyond the obstacles when their flags come with them, else all."""
    nbr = graph[0]
    n, width = nbr.shape
    scratch.ensure((inputs.horizon + 1) * n, width)
    gen = scratch.next_generation()
    if obstacles is not None and inputs.vertex_extra is not None and inputs.edge_extra is not None:
        keys = (_keys(inputs.vertex_extra), _keys(inputs.edge_extra))
        flags = obstacles
    else:
        keys = (_keys(inputs.vertex_forbidden), _keys(inputs.edge_forbidden))
        flags = (np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.bool_))
    _mark((scratch.vmark, scratch.emark), graph, keys, gen)
    return (scratch.vmark, scratch.emark, *flags), gen


def _keys(keys: AbstractSet[int]) -> np.ndarray:
    """The encoded keys of a forbidden set as an int64 array."""
    return np.fromiter(keys, dtype=np.int64, count=len(keys))


def _walk_back(parent: np.ndarray, key: int, n: int) -> list[int]:
    """Vertices from the start to the state ``key`` along ``parent``."""
    rev = []
    while key >= 0:
        rev.append(key % n)
        key = int(parent[key])
    rev.reverse()
    return rev
