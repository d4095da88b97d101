# ours: S.5 flying each gate at its own height (tracks whose gates stand at several heights:
# racer track generate --kind climb); on a track of one height it is S.5.
name: S.5-heights
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: true, gate_centerline: true, risk_aware_speed: true}
planner: {altitude_source: gate}
