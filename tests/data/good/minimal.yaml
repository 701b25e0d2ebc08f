# The smallest valid scenario: one drone, one goal, no zones.
bounds: [0, 0, 100, 100]
drones:
  - {id: A, start: [10, 10]}
goals:
  - {id: G, position: [90, 90]}
