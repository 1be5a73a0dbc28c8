# Five drones, two actors: the spare drones must take distinct, diverse viewpoints.
format: filmplan.scene/1
name: more-drones-than-actors
seed: 3
map:
  cell_size: 1.0
  rows:
    - "................"
    - "................"
    - "......@@........"
    - "......@@........"
    - "................"
    - "................"
    - "..........@@...."
    - "................"
    - "................"
    - "................"
drones:
  starts: [[0.5, 0.5], [15.5, 0.5], [0.5, 9.5], [15.5, 9.5], [8.5, 0.5]]
actors:
  - {id: a1, waypoints: [[0, 3.5, 4.5], [15, 12.5, 4.5]]}
  - {id: a2, waypoints: [[0, 12.5, 8.5], [15, 3.5, 8.5]]}
planner: {min_yaw_separation_deg: 60}
time: {duration: 16.0}
