# The scene `filmplan demo` plans: two groups of actors cross a courtyard with pillars and
# a wall; four camera drones film them. Written from docs/formats/scene.md only.
format: filmplan.scene/1
name: demo-courtyard
seed: 7
map:
  cell_size: 1.0
  rows:
    - "........................"
    - "........................"
    - "...@@..........@@......."
    - "...@@..........@@......."
    - "........................"
    - "........@@@@@@.........."
    - "........................"
    - "........................"
    - "..@@.................@@."
    - "..@@.................@@."
    - "........................"
    - ".........@@@@@@........."
    - "........................"
    - "....@@...........@@....."
    - "....@@...........@@....."
    - "........................"
drones:
  radius: 0.25
  max_speed: 2.5
  max_accel: 3.0
  altitude: [2.0, 6.0]
  starts: [[0.5, 0.5], [23.5, 0.5], [0.5, 15.5], [23.5, 15.5]]
actors:
  - id: a1
    radius: 0.3
    waypoints: [[0, 2.5, 6.5], [12, 12.5, 6.5], [24, 20.5, 3.5]]
  - id: a2
    radius: 0.3
    waypoints: [[0, 21.5, 10.5], [12, 12.5, 9.5], [24, 3.5, 12.5]]
  - id: a3
    radius: 0.3
    waypoints: [[0, 12.5, 1.5], [10, 12.5, 4.0], [20, 6.5, 7.5], [30, 6.5, 14.5]]
camera:
  fov_deg: 90
  min_range: 1.0
  max_range: 8.0
time:
  dt: 0.5
  horizon: 10.0
  replan_every: 2.0
  duration: 30.0
