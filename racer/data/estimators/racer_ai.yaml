# Estimator parameters of the Racer AI. Any field of racer/estimation/params.py can be set
# here; unset fields keep their defaults. `racer fit-drag LOG... --out FILE` writes the fitted
# drag into a copy of this file.
name: racer_ai
odometry: {drag_x_per_s: 0.39, drag_y_per_s: 0.41, alpha: 0.85}  # racer fit-drag on 3 austin flights, objective gates (truth objective: 0.41, 0.39)
