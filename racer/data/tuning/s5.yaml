# S.5: everything the paper added (Fig. 4): coupled saturation and pitch-for-altitude (S.2),
# boost take-off and final dive (S.3), gate centre-line (S.4), risk-aware speed (S.5).
# Any field of racer/control/tuning.py can be set here; unset fields keep their defaults.
name: S.5
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: true, gate_centerline: true, risk_aware_speed: true}
