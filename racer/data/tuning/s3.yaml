# S.3: S.2 plus the open-loop boost take-off and the final dive.
name: S.3
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: true, gate_centerline: false, risk_aware_speed: false}
