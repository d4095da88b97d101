# ours: S.5 with each gate flown at its own height and the speed capped so that the S-turn into
# the next gate stays within a lateral acceleration (racer's first tuning for generated tracks,
# kept for comparison; racer.yaml's path following finishes more of them).
name: s5-lookahead
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: true, gate_centerline: true, risk_aware_speed: true, lookahead_speed: true}
planner: {altitude_source: gate}
