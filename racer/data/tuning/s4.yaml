# S.4: S.3 plus the gate centre-line approach (no risk-aware speed: constant cruise speed).
name: S.4
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: true, gate_centerline: true, risk_aware_speed: false}
