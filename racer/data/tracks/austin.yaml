# austin: in the spirit of the AIRR 2019 championship track (Austin, Texas): about 74 m from
# the podium through the last gate, gates close together (about 9-10 m), the next gate often
# in front of the current one in the camera's view, and several approached at shallow angles.
# A reconstruction for simulation, not the surveyed track.
name: austin
description: AIRR 2019 championship style, 7 gates in a tight right-hand sweep, about 74 m
gate: {inner_size_m: 2.4, outer_size_m: 3.3, depth_m: 0.2}
podium: {position_ned_m: [-5.0, 0.0, -0.1], yaw_deg: 0}
altitude_m: 1.75
gates:
  - {name: g1, position_ned_m: [9.0, 1.0, -1.75], yaw_deg: 5}
  - {name: g2, position_ned_m: [18.0, 4.0, -1.75], yaw_deg: 25}
  - {name: g3, position_ned_m: [26.0, 10.0, -1.75], yaw_deg: 45}
  - {name: g4, position_ned_m: [31.0, 19.0, -1.75], yaw_deg: 80}
  - {name: g5, position_ned_m: [32.0, 29.0, -1.75], yaw_deg: 100}
  - {name: g6, position_ned_m: [27.0, 37.0, -1.75], yaw_deg: 140}
  - {name: g7, position_ned_m: [18.0, 42.5, -1.75], yaw_deg: 165}
order: [g1, g2, g3, g4, g5, g6, g7]
time_limit_s: 40
