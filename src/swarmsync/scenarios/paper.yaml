# The reference paper's simulation set-up (Section 6, Fig. 10): an 800 x 800 m field, five
# drones of safety radius 3 m (d1 = 6 m) starting along one side, three goals across a field
# of circular keep-out zones.
name: paper-800
bounds: [0, 0, 800, 800]
zones:
  - {center: [180, 150], radius: 45}
  - {center: [330, 110], radius: 35}
  - {center: [150, 340], radius: 55}
  - {center: [300, 270], radius: 40}
  - {center: [470, 200], radius: 60}
  - {center: [620, 120], radius: 30}
  - {center: [270, 470], radius: 50}
  - {center: [430, 390], radius: 45}
  - {center: [600, 310], radius: 40}
  - {center: [120, 560], radius: 35}
  - {center: [360, 600], radius: 70}
  - {center: [530, 520], radius: 35}
  - {center: [700, 450], radius: 25}
  - {center: [480, 700], radius: 40}
  - {center: [620, 640], radius: 30}
drones:
  - {id: UAV1, start: [40, 60], radius: 3.0}
  - {id: UAV2, start: [60, 200], radius: 3.0}
  - {id: UAV3, start: [40, 330], radius: 3.0}
  - {id: UAV4, start: [200, 40], radius: 3.0}
  - {id: UAV5, start: [340, 30], radius: 3.0}
goals:
  - {id: TA1, position: [700, 720], arrival_radius: 10.0}
  - {id: TA2, position: [740, 560], arrival_radius: 10.0}
  - {id: TA3, position: [580, 750], arrival_radius: 10.0}
limits: {cruise_speed: 10.0, max_speed: 15.0, max_acceleration: 4.0}
altitude: 30.0
origin: {lat: 47.397, lon: 8.545, alt: 488.0}
