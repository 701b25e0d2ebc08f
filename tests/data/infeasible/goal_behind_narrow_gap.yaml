# Goal G1 sits in a pocket of overlapping zones whose two openings are 4 m wide, less
# than the 6 m a drone of radius 3 needs.
name: goal-behind-narrow-gap
bounds: [0, 0, 400, 400]
zones:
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
  - {center: [340.0, 300.0], radius: 4.7}
drones:
  - {id: D1, start: [30, 40]}
goals:
  - {id: G1, position: [300, 300]}
