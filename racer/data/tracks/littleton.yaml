# littleton: in the spirit of the AIRR 2019 race in Littleton, Colorado: high density
# altitude, so hovering takes about 73 % throttle instead of 67 % (paper). The density
# altitude below is the one at which our thrust model needs exactly that.
name: littleton
description: AIRR 2019 Littleton style, 6 gates, thin air (hover at 73 % throttle)
gate: {inner_size_m: 2.4, outer_size_m: 3.3, depth_m: 0.2}
podium: {position_ned_m: [0.0, 0.0, -0.1], yaw_deg: 0}
altitude_m: 1.75
density_altitude_m: 885
gates:
  - {name: g1, position_ned_m: [12.0, 0.0, -1.75], yaw_deg: 0}
  - {name: g2, position_ned_m: [24.0, 3.0, -1.75], yaw_deg: 20}
  - {name: g3, position_ned_m: [33.0, 11.0, -1.75], yaw_deg: 60}
  - {name: g4, position_ned_m: [35.0, 23.0, -1.75], yaw_deg: 100}
  - {name: g5, position_ned_m: [28.0, 32.0, -1.75], yaw_deg: 150}
  - {name: g6, position_ned_m: [17.0, 34.0, -1.75], yaw_deg: 180}
order: [g1, g2, g3, g4, g5, g6]
time_limit_s: 40
