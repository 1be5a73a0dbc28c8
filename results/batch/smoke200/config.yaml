# The batch runner's own benchmark: 200 smoke-size runs (2 densities x 2 methods x 50
# seeds, 12 x 12 maps, 2 drones filming 2 actors, 6 s shots). See results/batch/README.md.
# Straight-line trajectories (planner.trajectory: linear) keep each run ~0.1 s, so the
# numbers measure the runner (processes, store, resume) rather than the smoother.
name: smoke200
description: Smoke-size scenes for timing filmplan batch itself (12 x 12 maps, 6 s shots).
grid:
  drones: 2
  actors: 2
  density: [0.0, 0.05]
  size: 12
seeds: {start: 0, count: 50}
time:
  duration: 6.0
methods:
  - name: ilp
    planner: {assignment: ilp, trajectory: linear}
  - name: ring-greedy
    planner: {assignment: ring-greedy, trajectory: linear}
