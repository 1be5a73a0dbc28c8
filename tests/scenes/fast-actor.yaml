# One actor runs at 3 m/s, faster than the drones' 2 m/s: the drones cannot keep up on the
# grid, and must still never collide with it.
format: filmplan.scene/1
name: fast-actor
seed: 5
map:
  cell_size: 1.0
  rows:
    - "........................"
    - "........................"
    - "........................"
    - ".....@@.........@@......"
    - "........................"
    - "........................"
    - "........................"
    - "........................"
drones:
  max_speed: 2.0
  starts: [[0.5, 0.5], [23.5, 7.5], [11.5, 0.5]]
actors:
  - {id: runner, waypoints: [[0, 1.5, 4.5], [7, 22.5, 4.5], [14, 1.5, 5.5]]}
  - {id: walker, waypoints: [[0, 10.5, 6.5], [14, 14.5, 6.5]]}
time: {duration: 14.0}
