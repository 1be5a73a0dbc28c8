"""Benchmark: FCL certification of 10 s trajectories at 10 Hz on 32x32 grids, 10 % obstacles.

Usage: ``python benchmarks/collision_certify.py [SEED]``; prints the median time per drone.
"""

import statistics
import sys
import time

import numpy as np

from filmplan.collision import ObstacleWorld, certify
from filmplan.grid import Grid


def walk(g, rng, steps=10):
    free = g.free_vertices()
    while True:
        v = int(rng.choice(free))
        path = [v]
        for _ in range(steps):
            nb = g.neighbours(path[-1])
            if not nb:
                break
            path.append(int(rng.choice(nb)))
        if len(path) == steps + 1:
            return np.array([g.center(u) for u in path])


def traj(g, rng, z=1.5):
    c = walk(g, rng)
    t = np.linspace(0, 10, 101)
    x = np.interp(t, np.arange(11), c[:, 0])
    y = np.interp(t, np.arange(11), c[:, 1])
    return np.column_stack([t, x, y, np.full_like(t, z)])


rng = np.random.default_rng(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
times = []
q = []
oks = 0
bt = []
for _rep in range(50):
    g = Grid.random(32, 32, 0.10, rng)
    t0 = time.perf_counter()
    w = ObstacleWorld.from_grid(g)
    bt.append(time.perf_counter() - t0)
    d = traj(g, rng)[None]
    for _ in range(5):
        c = certify(w, d, 0.2)
        times.append(c.runtime_s)
        q.append(c.n_fcl_queries)
        oks += c.ok
print(
    f"boxes median {np.median([w.n_boxes]):.0f}, build median {statistics.median(bt) * 1e3:.2f} ms"
)
print(
    f"certify 1 drone x 100 segments: median {statistics.median(times) * 1e3:.3f} ms, "
    f"p90 {np.percentile(times, 90) * 1e3:.3f} ms, "
    f"fcl queries median {statistics.median(q)}, ok {oks}/{len(times)}"
)
# 10 drones + 5 actors
ts = []
for _rep in range(20):
    g = Grid.random(32, 32, 0.10, rng)
    w = ObstacleWorld.from_grid(g)
    d = np.stack([traj(g, rng, z=1.0 + 0.5 * i) for i in range(10)])
    a = np.stack([traj(g, rng)[:, :3] for _ in range(5)])
    c = certify(w, d, 0.2, a, 0.3)
    ts.append(c.runtime_s)
print(
    f"certify 10 drones + 5 actors: median {statistics.median(ts) * 1e3:.2f} ms "
    f"({statistics.median(ts) * 1e2:.3f} ms per drone)"
)
print("drones | median total [ms] | per drone [ms]   (no actors, 32x32, 10 %)")
for m in (10, 20, 50):
    ts = []
    for _rep in range(10):
        g = Grid.random(32, 32, 0.10, rng)
        w = ObstacleWorld.from_grid(g)
        d = np.stack([traj(g, rng, z=1.0 + 0.5 * i) for i in range(m)])
        ts.append(certify(w, d, 0.2).runtime_s)
    med = statistics.median(ts) * 1e3
    print(f"{m:6d} | {med:8.2f} | {med / m:.3f}")
