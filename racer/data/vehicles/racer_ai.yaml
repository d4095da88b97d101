# The Racer AI of the 2019 AI Robotic Racing circuit, as simulated by racer.
# Every parameter: value, unit (checked at load) and where the number comes from.
# "paper" = ../shared/reference/airr2019-mavlab-paper.tex (section "Drone specifications");
# "betaflight" = the real Betaflight dump in shared/reference/tii-racer/BTFL_cli_backup.txt.
name: racer_ai
airframe:
  mass_kg: {value: 3.0, unit: kg, source: "paper: weighed around 3 kg"}
  inertia_kgm2: {value: [0.035, 0.035, 0.06], unit: kg*m^2, source: "estimate: four 0.1 kg motors at 0.35 m plus a compact 2.6 kg body"}
  arm_length_m: {value: 0.35, unit: m, source: "paper: approximately 70 cm in diameter, plus configuration"}
  max_thrust_per_motor_n: {value: 10.7656, unit: N, source: "chosen so hover needs 67 % throttle at sea level (paper); thrust-to-weight 1.46 (paper: about 1.4)"}
  reference_air_density_kgpm3: {value: 1.225, unit: kg/m^3, source: "ISA sea level, where max_thrust_per_motor_n holds"}
  motor_time_constant_s: {value: 0.025, unit: s, source: "estimate for 7-8 inch propellers driven by DShot ESCs"}
  motor_idle_frac: {value: 0.04, unit: fraction, source: "betaflight: dshot_idle_value about 4 %"}
  yaw_torque_per_thrust_m: {value: 0.03, unit: m, source: "estimate: torque-to-thrust ratio of large low-pitch propellers"}
  rotor_drag_kgps: {value: 0.9, unit: kg/s, source: "estimate: rotor drag 0.3 1/s at hover thrust (blade flapping, linear in speed)"}
  body_drag_area_m2: {value: [0.10, 0.12, 0.25], unit: m^2, source: "estimate: Cd*A of frame, cameras and battery per body axis; top speed about 14 m/s at 45 deg"}
  rotational_damping_nmsprad: {value: 0.005, unit: N*m*s/rad, source: "estimate: small aerodynamic rate damping"}
rate_controller:
  loop_rate_hz: {value: 1000.0, unit: Hz, source: "Betaflight PID loop runs at 1-8 kHz; 1 kHz simulated"}
  p_gain: {value: [110, 120, 120], unit: betaflight, source: "tuned on this airframe by the step-response test (tests/test_rate_controller.py); the dump's 63/75/63 (a lighter quad) overshoots 30 % here"}
  i_gain: {value: [40, 45, 60], unit: betaflight, source: "tuned as p_gain; the dump has 67/81/67"}
  d_gain: {value: [90, 95, 0], unit: betaflight, source: "tuned as p_gain; the dump has 46/47 and, like it, no yaw D"}
  max_rate_degps: {value: [404, 404, 404], unit: deg/s, source: "betaflight: rc_rate 202, super rate 0 -> 404 deg/s at full stick"}
  gyro_lowpass_hz: {value: 150.0, unit: Hz, source: "betaflight: gyro_lpf1 about 150 Hz"}
  dterm_lowpass_hz: {value: 100.0, unit: Hz, source: "betaflight: dterm_lpf1 about 100 Hz"}
  iterm_limit_frac: {value: 0.4, unit: fraction, source: "betaflight: iterm_limit 400 of 1000"}
  pidsum_limit_frac: {value: [0.5, 0.5, 0.4], unit: fraction, source: "betaflight: pidsum_limit 500, pidsum_limit_yaw 400"}
imu:
  rate_hz: {value: 430.0, unit: Hz, source: "paper: BMI088 at 430 Hz"}
  accel_range_g: {value: 24.0, unit: g, source: "paper: +-24 g"}
  gyro_range_radps: {value: 34.5, unit: rad/s, source: "paper: +-34.5 rad/s"}
  accel_resolution_g: {value: 0.0007, unit: g, source: "paper: 7e-4 g"}
  gyro_resolution_radps: {value: 0.001, unit: rad/s, source: "paper: 1e-3 rad/s"}
  accel_noise_std_mps2: {value: 0.025, unit: m/s^2, source: "BMI088 datasheet: 175 ug/sqrt(Hz) over 215 Hz"}
  gyro_noise_std_radps: {value: 0.0036, unit: rad/s, source: "BMI088 datasheet: 0.014 deg/s/sqrt(Hz) over 215 Hz"}
  accel_bias_std_mps2: {value: 0.1, unit: m/s^2, source: "BMI088 datasheet: zero-g offset +-20 mg"}
  gyro_bias_std_radps: {value: 0.005, unit: rad/s, source: "BMI088 datasheet: zero-rate offset +-1 deg/s after calibration"}
  vibration_accel_mps2: {value: 2.0, unit: m/s^2, source: "estimate: soft-mounted IMU on a 3 kg quad at full thrust"}
  vibration_gyro_radps: {value: 0.05, unit: rad/s, source: "estimate"}
  vibration_freq_hz: {value: 250.0, unit: Hz, source: "estimate: rotor speed at full thrust, about 15000 rpm"}
range_finder:
  rate_hz: {value: 120.0, unit: Hz, source: "paper: LIDAR-Lite v3 at 120 Hz"}
  min_range_m: {value: 1.0, unit: m, source: "paper: range 1-40 m"}
  max_range_m: {value: 40.0, unit: m, source: "paper: range 1-40 m"}
  resolution_m: {value: 0.01, unit: m, source: "paper: 0.01 m"}
  noise_std_m: {value: 0.025, unit: m, source: "LIDAR-Lite v3 datasheet: +-2.5 cm above 1 m"}
  boot_delay_s: {value: 0.0, unit: s, source: "paper: up to 1.5 s on the real drone, none in the AIRR simulator"}
environment:
  gravity_mps2: {value: 9.80665, unit: m/s^2, source: "standard gravity"}
  wind_ned_mps: {value: [0.0, 0.0, 0.0], unit: m/s, source: "indoor race hall"}
  gust_std_mps: {value: 0.3, unit: m/s, source: "estimate: draughts in an indoor race hall"}
  gust_time_constant_s: {value: 1.0, unit: s, source: "estimate"}
integration:
  max_physics_step_s: {value: 0.0005, unit: s, source: "2 kHz physics; also stops at every sensor and rate-loop instant"}
  truth_rate_hz: {value: 200.0, unit: Hz, source: "ground-truth samples for the referee and the log"}
