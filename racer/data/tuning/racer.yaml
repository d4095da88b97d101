# ours: S.5's loops and risk-aware idea on a path through every gate, with the speed planned for
# the whole track from what the drone can do (racer/control/follow.py). Made for tracks unlike
# the AIRR ones (racer track generate): turns either way, gates at their own heights.
name: racer
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: false, gate_centerline: true, risk_aware_speed: true, lookahead_speed: false, path_following: true}
velocity: {min_pitch_down_deg: -30.0, max_bank_deg: 40.0}
# ours: closer than 2.2 m to a gate the camera turns to the gate after it (the paper holds it there): on
# generated tracks on vision, seeds 3000-3015, 71/80 finish against 52/80 holding
# ours: yaw also yields from 85 % throttle: at 90-98 % a yaw command of 2-4 rad/s made airmode take half the
# collective in slaloms and the drone sank (the paper's tunings keep yielding at saturation only)
heading: {next_gate_when_close: true, yaw_yields_above_throttle_frac: 0.85}
