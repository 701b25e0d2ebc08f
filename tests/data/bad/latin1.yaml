name: café
bounds: [0, 0, 400, 400]
zones:
  - {center: [200, 200], radius: 40}
  - {center: [120, 300], radius: 25}
drones:
  - {id: D1, start: [30, 40]}
  - {id: D2, start: [30, 120], radius: 3.0}
  - {id: D3, start: [30, 200]}
goals:
  - {id: G1, position: [360, 350]}
  - {id: G2, position: [350, 60], arrival_radius: 10.0}
limits: {cruise_speed: 8.0, max_speed: 12.0, max_acceleration: 3.0}
