"""LaCAM on the 3 x 6 corridor instance with 5 agents (CBS's optimum: 26) that once
took it 427,577 expansions: its time through the Python API (50 runs) and through
``filmplan mapf`` on temporary MovingAI files (one process, interpreter start included).

Usage::

    python benchmarks/lacam_instance.py
"""

import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from filmplan.grid import Grid
from filmplan.mapf.cbs import solve_cbs
from filmplan.mapf.env import GridEnvironment
from filmplan.mapf.lacam import solve_lacam

rows = ["...", "@@.", "@..", "...", "..@", "..."]
starts, goals = [12, 7, 17, 16, 2], [[5], [1], [11], [10], [2]]
grid = Grid.from_rows(rows)
env = GridEnvironment(grid, starts, goals)
print("cbs optimum", solve_cbs(env, time_limit=None).soc)
times = []
for _ in range(50):
    env = GridEnvironment(grid, starts, goals)
    t = time.perf_counter()
    r = solve_lacam(env, time_limit=10)
    times.append(time.perf_counter() - t)
print(
    f"python api: status {r.status} soc {r.soc} expansions {r.stats.nodes_expanded}; "
    f"median {1e3 * statistics.median(times):.2f} ms, max {1e3 * max(times):.2f} ms over 50 runs"
)
d = pathlib.Path(tempfile.mkdtemp())
(d / "m.map").write_text(
    f"type octile\nheight {len(rows)}\nwidth 3\nmap\n" + "\n".join(rows) + "\n"
)
w = 3
lines = ["version 1"]
for s, g in zip(starts, goals, strict=True):
    sx, sy = s % w, s // w
    gx, gy = g[0] % w, g[0] // w
    lines.append(f"0\tm.map\t3\t{len(rows)}\t{sx}\t{sy}\t{gx}\t{gy}\t0")
(d / "m.scen").write_text("\n".join(lines) + "\n")
cmd = [
    sys.executable,
    "-m",
    "filmplan",
    "mapf",
    str(d / "m.map"),
    str(d / "m.scen"),
    "--agents",
    "5",
    "--solver",
    "lacam",
    "--time-limit",
    "10",
]
t = time.perf_counter()
out = subprocess.run(cmd, capture_output=True, text=True)
wall = time.perf_counter() - t
print(
    "cli:",
    out.stdout.strip().splitlines()[-6:],
    f"process wall {wall:.2f} s (interpreter start and imports included)",
)
