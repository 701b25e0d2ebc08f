# Two groups of drones trade sides of a field of keep-out zones: every path of one group crosses
# every path of the other, in space and in time.
name: crossing
bounds: [0, 0, 600, 400]
zones:
  - {center: [300, 200], radius: 40}
  - {center: [200, 90], radius: 30}
  - {center: [400, 310], radius: 30}
  - {center: [180, 300], radius: 25}
  - {center: [420, 100], radius: 25}
drones:
  - {id: W1, start: [30, 120], radius: 3.0}
  - {id: W2, start: [30, 200], radius: 3.0}
  - {id: W3, start: [30, 280], radius: 3.0}
  - {id: E1, start: [570, 120], radius: 3.0}
  - {id: E2, start: [570, 200], radius: 3.0}
  - {id: E3, start: [570, 280], radius: 3.0}
goals:
  - {id: EAST, position: [560, 350], arrival_radius: 10.0}
  - {id: WEST, position: [40, 50], arrival_radius: 10.0}
limits: {cruise_speed: 8.0, max_speed: 12.0, max_acceleration: 3.0}
