# Coverage and tracking accuracy against obstacle density (the paper reports 100 %
# tracking accuracy up to 15 % density and 78 % at 20 %). 6 densities x 2 methods x
# 20 seeds = 240 runs.
name: density-sweep
description: >-
  10 drones filming 10 actors on 32 x 32 maps, obstacle density 0 to 25 %, 20 s shots,
  20 seeds per density, filmplan's default planner (smoothed, certified flights). The
  paper reports 100 % tracking accuracy up to 15 % density and 78 % at 20 %; filmplan
  reports that measure (tracking accuracy: the share of actor/re-plan pairs given a
  camera) and the stricter coverage of every flown sample (range, field of view and
  line of sight).
grid:
  drones: 10
  actors: 10
  density: [0.0, 0.05, 0.10, 0.15, 0.20, 0.25]
  size: 32
seeds: {start: 0, count: 20}
time:
  duration: 20.0
methods:
  - name: ilp
    planner: {assignment: ilp}
  - name: ring-greedy
    planner: {assignment: ring-greedy}
