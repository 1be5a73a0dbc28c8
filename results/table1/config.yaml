# The paper's Table 1: its five (agents, actors, obstacle density) configurations.
# The paper does not give map sizes ("set to accommodate the desired number of agents
# and actors"); these are benchmarks/table1_quick.py's. 5 configurations x 2 methods x
# 20 seeds = 200 runs.
name: table1
description: >-
  The paper's Table 1 configurations (agents / actors / obstacle density), ILP + CBS
  against the paper's ring-greedy assignment, 20 s shots, 20 random scenes (seeds) each,
  with filmplan's default planner (smoothed, certified flights). How to read it: the
  paper gives one run per row on maps it does not publish, and its map sizes are not
  stated (filmplan's are 16, 24 and 32 cells a side), so its numbers are single draws
  from distributions like the ones below. Compare where each paper figure falls in
  filmplan's spread (median, p10 to p90, share of runs at or below it), not the gap
  between two numbers. The paper's shot length is not stated either, and the costs and
  node counts grow with it. Agents' cost is the drones' flown path length, actors' cost the
  actors' path length (both metres); nodes expanded are CBS high-level nodes summed over
  the shot's 10 re-plans (a conflict-free re-plan expands 1). Initial viewpoints count
  the candidates surviving the filters at t = 0: the ILP's 576-point lattice per actor
  against the paper's 12-point ring, which ring-greedy uses.
configurations:
  - {drones: 3, actors: 2, density: 0.07, size: 16}
  - {drones: 2, actors: 2, density: 0.05, size: 16}
  - {drones: 3, actors: 3, density: 0.05, size: 16}
  - {drones: 5, actors: 5, density: 0.10, size: 24}
  - {drones: 10, actors: 10, density: 0.15, size: 32}
seeds: {start: 0, count: 20}
time:
  duration: 20.0
methods:
  - name: ilp
    planner: {assignment: ilp}
  - name: ring-greedy
    planner: {assignment: ring-greedy}
