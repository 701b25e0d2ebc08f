# Drone D2 starts inside a ring of overlapping zones: it cannot leave.
name: drone-enclosed
bounds: [0, 0, 400, 400]
zones:
  - {center: [140.00, 200.00], radius: 12}
  - {center: [134.64, 220.00], radius: 12}
  - {center: [120.00, 234.64], radius: 12}
  - {center: [100.00, 240.00], radius: 12}
  - {center: [80.00, 234.64], radius: 12}
  - {center: [65.36, 220.00], radius: 12}
  - {center: [60.00, 200.00], radius: 12}
  - {center: [65.36, 180.00], radius: 12}
  - {center: [80.00, 165.36], radius: 12}
  - {center: [100.00, 160.00], radius: 12}
  - {center: [120.00, 165.36], radius: 12}
  - {center: [134.64, 180.00], radius: 12}
  - {center: [250, 250], radius: 30}
drones:
  - {id: D1, start: [30, 40]}
  - {id: D2, start: [100, 200]}
goals:
  - {id: G1, position: [350, 350]}
