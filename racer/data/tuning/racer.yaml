# ours: S.5's loops and risk-aware idea on a path through every gate, with the speed planned for
# the whole track from what the drone can do (racer/control/follow.py). Made for tracks unlike
# the AIRR ones (racer track generate): turns either way, gates at their own heights.
name: racer
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: false, gate_centerline: true, risk_aware_speed: true, lookahead_speed: false, path_following: true}
velocity: {min_pitch_down_deg: -30.0, max_bank_deg: 40.0}
