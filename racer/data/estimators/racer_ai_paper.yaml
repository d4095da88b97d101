# The Racer AI's estimator with the paper's odometry (alpha, drag in the flat-body frame) in
# place of racer's rotor-plane model; everything else as racer_ai.yaml. racer fly --estimator racer_ai_paper
name: racer_ai_paper
odometry:
  model: alpha
  drag_x_per_s: 0.39
  drag_y_per_s: 0.41
  alpha: 0.85
