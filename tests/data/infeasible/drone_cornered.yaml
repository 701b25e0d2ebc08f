# One zone overlaps both the west and the south bound and walls drone D1 into the corner.
name: drone-cornered
bounds: [0, 0, 400, 400]
zones:
  - {center: [30, 30], radius: 35}
drones:
  - {id: D1, start: [2.5, 2.5]}
  - {id: D2, start: [30, 200]}
goals:
  - {id: G1, position: [350, 350]}
