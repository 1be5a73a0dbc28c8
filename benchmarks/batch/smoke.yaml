# Tiny batch for the tests and a quick look: 2 densities x 2 methods x 3 seeds = 12 runs
# of a few tenths of a second each.
name: smoke
description: Smoke test of filmplan batch (12 x 12 maps, 6 s shots).
grid:
  drones: 2
  actors: 2
  density: [0.0, 0.05]
  size: 12
seeds: [0, 1, 2]
time:
  duration: 6.0
methods:
  - name: ilp
    planner: {assignment: ilp}
  - name: ring-greedy
    planner: {assignment: ring-greedy}
