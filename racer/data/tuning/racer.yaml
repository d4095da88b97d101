# ours: S.5 with what racer adds for tracks unlike the AIRR ones (racer track generate): each
# gate flown at its own height, and the speed capped so that the S-turn into the next gate
# stays within a lateral acceleration. On austin-like tracks of one height it is S.5 but for the cap.
name: racer
additions: {coupled_saturation: true, pitch_for_altitude: true, boost: true, final_dive: true, gate_centerline: true, risk_aware_speed: true, lookahead_speed: true}
planner: {altitude_source: gate}
