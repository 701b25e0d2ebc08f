# Eight drones on a ring of radius 150 m; four goals across the ring, so paths converge on and
# cross the centre, where one keep-out zone sits.
name: ring
bounds: [-250, -250, 250, 250]
zones:
  - {center: [0, 0], radius: 30}
  - {center: [90, 60], radius: 15}
  - {center: [-80, -70], radius: 15}
drones:
  - {id: R0, start: [150.0, 0.0]}
  - {id: R1, start: [106.07, 106.07]}
  - {id: R2, start: [0.0, 150.0]}
  - {id: R3, start: [-106.07, 106.07]}
  - {id: R4, start: [-150.0, 0.0]}
  - {id: R5, start: [-106.07, -106.07]}
  - {id: R6, start: [0.0, -150.0]}
  - {id: R7, start: [106.07, -106.07]}
goals:
  - {id: G0, position: [-170, 60]}
  - {id: G1, position: [60, -170]}
  - {id: G2, position: [170, -60]}
  - {id: G3, position: [-60, 170]}
limits: {cruise_speed: 6.0, max_speed: 10.0, max_acceleration: 3.0}
