# Fourteen drones and one goal whose 6 m arrival ring holds far fewer drones at 7 m spacing
# from distinct directions: valid input, no feasible assignment (exit 3).
name: crowded-goal
bounds: [0, 0, 400, 400]
zones: []
drones:
- id: D1
  start: [20, 20]
- id: D2
  start: [35, 20]
- id: D3
  start: [50, 20]
- id: D4
  start: [65, 20]
- id: D5
  start: [80, 20]
- id: D6
  start: [95, 20]
- id: D7
  start: [110, 20]
- id: D8
  start: [125, 20]
- id: D9
  start: [140, 20]
- id: D10
  start: [155, 20]
- id: D11
  start: [20, 35]
- id: D12
  start: [35, 35]
- id: D13
  start: [50, 35]
- id: D14
  start: [65, 35]
goals:
- id: G1
  position: [300, 300]
  arrival_radius: 6.0
