# The Racer AI's estimator with racer's rotor-plane odometry (racer/estimation/odometry.py) in
# place of the paper's alpha model; everything else as racer_ai.yaml.
# racer fly --estimator racer_ai_rotor_plane
name: racer_ai_rotor_plane
odometry:
  model: rotor_plane
  drag_x_per_s: 0.39
  drag_y_per_s: 0.41
  rotor_drag_x_per_s: 0.50
  rotor_drag_y_per_s: 0.51
  alpha: 0.85
