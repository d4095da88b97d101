# S.2: the classical scheme with coupled bank saturation and pitch-for-altitude.
name: S.2
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: false, final_dive: false, gate_centerline: false, risk_aware_speed: false}
