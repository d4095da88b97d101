# demo: three gates in a gentle right-hand curve, the first track to fly.
#
# Fields: positions are NED metres (north, east, down: negative down is height), yaw_deg is
# the direction of flight through the gate, clockwise from north. Gate geometry is that of
# the AIRR gates: 8 ft (2.4 m) opening, and the inner/outer ratio of about 0.72 seen in the
# race-hall images (our estimate, not an official drawing).
name: demo
description: Three gates in a gentle right-hand curve
gate: {inner_size_m: 2.4, outer_size_m: 3.3, depth_m: 0.2}
podium: {position_ned_m: [0.0, 0.0, -0.1], yaw_deg: 0}
altitude_m: 1.75
gates:
  - {name: g1, position_ned_m: [12.0, 0.0, -1.75], yaw_deg: 0}
  - {name: g2, position_ned_m: [24.0, 4.0, -1.75], yaw_deg: 30}
  - {name: g3, position_ned_m: [33.0, 13.0, -1.75], yaw_deg: 55}
order: [g1, g2, g3]
time_limit_s: 30
