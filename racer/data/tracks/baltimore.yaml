# baltimore: in the spirit of the AIRR 2019 race in Baltimore, the track of the paper's map
# perturbation study: about 12 m between gates, an S-bend with turns both ways.
name: baltimore
description: AIRR 2019 Baltimore style, 6 gates about 12 m apart in an S-bend
gate: {inner_size_m: 2.4, outer_size_m: 3.3, depth_m: 0.2}
podium: {position_ned_m: [0.0, 0.0, -0.1], yaw_deg: 0}
altitude_m: 1.75
gates:
  - {name: g1, position_ned_m: [12.0, 0.0, -1.75], yaw_deg: 0}
  - {name: g2, position_ned_m: [23.0, 4.0, -1.75], yaw_deg: 30}
  - {name: g3, position_ned_m: [32.0, 11.0, -1.75], yaw_deg: 35}
  - {name: g4, position_ned_m: [43.0, 14.0, -1.75], yaw_deg: 0}
  - {name: g5, position_ned_m: [54.0, 10.0, -1.75], yaw_deg: -30}
  - {name: g6, position_ned_m: [64.0, 4.0, -1.75], yaw_deg: -25}
order: [g1, g2, g3, g4, g5, g6]
time_limit_s: 40
