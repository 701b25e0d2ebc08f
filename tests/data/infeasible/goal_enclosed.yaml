# Goal G1 is enclosed by a ring of overlapping zones: no path reaches it.
name: goal-enclosed
bounds: [0, 0, 400, 400]
zones:
  - {center: [340.00, 300.00], radius: 12}
  - {center: [334.64, 320.00], radius: 12}
  - {center: [320.00, 334.64], radius: 12}
  - {center: [300.00, 340.00], radius: 12}
  - {center: [280.00, 334.64], radius: 12}
  - {center: [265.36, 320.00], radius: 12}
  - {center: [260.00, 300.00], radius: 12}
  - {center: [265.36, 280.00], radius: 12}
  - {center: [280.00, 265.36], radius: 12}
  - {center: [300.00, 260.00], radius: 12}
  - {center: [320.00, 265.36], radius: 12}
  - {center: [334.64, 280.00], radius: 12}
drones:
  - {id: D1, start: [30, 40]}
  - {id: D2, start: [30, 120]}
goals:
  - {id: G1, position: [300, 300]}
  - {id: G2, position: [350, 60]}
