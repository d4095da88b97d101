# Estimator parameters of the Racer AI. Any field of racer/estimation/params.py can be set
# here; unset fields keep their defaults. `racer fit-drag LOG... --out FILE` writes the fitted
# drag into a copy of this file.
name: racer_ai
odometry:
  model: alpha
  # racer fit-drag --model alpha on 3 austin flights, objective gates (truth objective: 0.41, 0.39; on the 16 flights named below, gates: 0.39, 0.42)
  drag_x_per_s: 0.39
  drag_y_per_s: 0.41
  # racer fit-drag --model rotor_plane, objective gates, on 16 austin vision flights (seeds 100-130 even; truth objective: 0.51, 0.53)
  rotor_drag_x_per_s: 0.50
  rotor_drag_y_per_s: 0.51
  alpha: 0.85
