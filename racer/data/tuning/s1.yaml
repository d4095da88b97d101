# S.1: the classical cascaded controller: separate pitch and roll limits, straight to the
# gate centre, constant cruise speed, closed-loop take-off.
name: S.1
additions: {coupled_saturation: false, pitch_for_altitude: false, boost: false, final_dive: false, gate_centerline: false, risk_aware_speed: false, yaw_yields_to_thrust: false}
