# washington: in the spirit of the AIRR 2019 race in Washington DC (the first track any team
# finished): long, open legs and wide turns. A reconstruction for simulation.
name: washington
description: AIRR 2019 Washington style, 5 gates on long legs with wide turns
gate: {inner_size_m: 2.4, outer_size_m: 3.3, depth_m: 0.2}
podium: {position_ned_m: [0.0, 0.0, -0.1], yaw_deg: 0}
altitude_m: 1.75
gates:
  - {name: g1, position_ned_m: [14.0, 0.0, -1.75], yaw_deg: 0}
  - {name: g2, position_ned_m: [29.0, 3.0, -1.75], yaw_deg: 15}
  - {name: g3, position_ned_m: [40.0, 13.0, -1.75], yaw_deg: 60}
  - {name: g4, position_ned_m: [42.0, 28.0, -1.75], yaw_deg: 100}
  - {name: g5, position_ned_m: [32.0, 39.0, -1.75], yaw_deg: 150}
order: [g1, g2, g3, g4, g5]
time_limit_s: 40
