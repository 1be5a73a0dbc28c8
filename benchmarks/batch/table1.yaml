# The paper's Table 1: its five (agents, actors, obstacle density) configurations.
# The paper does not give map sizes ("set to accommodate the desired number of agents
# and actors"); these are benchmarks/table1_quick.py's. 5 configurations x 2 methods x
# 20 seeds = 200 runs.
name: table1
description: >-
  The paper's Table 1 configurations, ILP + CBS against the paper's ring-greedy
  assignment, 20 s shots, 20 seeds each. Map sizes are filmplan's choice.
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
