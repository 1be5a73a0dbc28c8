# Two drones, four actors walking as two pairs: each drone should frame a whole pair.
format: filmplan.scene/1
name: fewer-drones-than-actors
seed: 4
map:
  cell_size: 1.0
  rows:
    - "................"
    - "................"
    - "................"
    - "....@@....@@...."
    - "................"
    - "................"
    - "................"
    - "................"
    - "....@@....@@...."
    - "................"
    - "................"
    - "................"
drones:
  starts: [[0.5, 0.5], [15.5, 11.5]]
actors:
  - {id: p1, waypoints: [[0, 2.5, 5.5], [16, 13.5, 5.5]]}
  - {id: p2, waypoints: [[0, 2.5, 6.5], [16, 13.5, 6.5]]}
  - {id: q1, waypoints: [[0, 13.5, 1.5], [16, 2.5, 1.5]]}
  - {id: q2, waypoints: [[0, 13.5, 10.5], [16, 2.5, 10.5]]}
camera: {fov_deg: 100, min_range: 1.0, max_range: 9.0}
time: {duration: 16.0}
