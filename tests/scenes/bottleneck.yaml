# Two actors walk through the single gap of a wall; three drones start on the far side.
format: filmplan.scene/1
name: bottleneck
seed: 1
map:
  cell_size: 1.0
  rows:
    - "................"
    - "................"
    - "................"
    - "................"
    - "@@@@@@@.@@@@@@@@"
    - "................"
    - "................"
    - "................"
    - "................"
    - "................"
drones:
  starts: [[1.5, 8.5], [7.5, 9.5], [14.5, 8.5]]
actors:
  - id: a1
    waypoints: [[0, 7.5, 1.5], [4, 7.5, 5.5], [10, 3.5, 8.5]]
  - id: a2
    waypoints: [[0, 9.5, 0.5], [2, 7.5, 1.5], [8, 7.5, 6.5], [14, 12.5, 7.5]]
time: {dt: 0.5, horizon: 6.0, replan_every: 2.0, duration: 16.0}
