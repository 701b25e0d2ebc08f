# A wall of overlapping zones from the south to the north bound splits the world in two:
# every start is west of it, every goal east.
name: split-world
bounds: [0, 0, 400, 400]
zones:
  - {center: [200, 0], radius: 25}
  - {center: [200, 40], radius: 25}
  - {center: [200, 80], radius: 25}
  - {center: [200, 120], radius: 25}
  - {center: [200, 160], radius: 25}
  - {center: [200, 200], radius: 25}
  - {center: [200, 240], radius: 25}
  - {center: [200, 280], radius: 25}
  - {center: [200, 320], radius: 25}
  - {center: [200, 360], radius: 25}
  - {center: [200, 400], radius: 25}
drones:
  - {id: D1, start: [30, 40]}
  - {id: D2, start: [30, 200]}
goals:
  - {id: G1, position: [350, 350]}
  - {id: G2, position: [350, 60]}
