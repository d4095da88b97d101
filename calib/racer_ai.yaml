# The Racer AI camera set: one "average calibration" used on every drone, as in the paper
# (GateNet section: the team calibrated once and flew that calibration on every Racer AI).
#
# Fields follow ROS sensor_msgs/CameraInfo where they can: image_width, image_height,
# distortion_model ("equidistant" is ROS's name for the Kannala-Brandt fisheye model that
# OpenCV's cv2.fisheye implements), distortion_coefficients (k1..k4 of
# theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)) and camera_matrix
# (K, row-major 3x3, pixels).
#
# Source of the numbers: ../shared/reference/tii-racer/calib_a-trackRATM.json (MIT), a
# 1280x720 wide-angle camera stored at 640x480 (fx 286.7 px = 573.4 px at full width,
# fy 383.2 px = 574.8 px at full height: square pixels). We cropped 40 px off each side to
# reach the IMX264's 1200x720 and fitted k1, k2 of the fisheye model to its 5-coefficient
# radial-tangential model over 0..55 deg off axis (largest difference 2.0 px). The radial-
# tangential model folds back beyond about 60 deg, the fisheye fit stays monotonic to 100 deg,
# which the image corners (about 65 deg) need. Horizontal field of view about 115 deg.
#
# Extrapolated (ours, the paper gives no numbers): the cameras look 30 deg up from the body's
# x axis, so at the controller's cruise pitch (-14 to -45 deg) the camera axis stays within
# 16 deg up / 15 deg down of the horizon; stereo baseline 0.10 m; mounted 0.12 m ahead of the
# centre of mass and 0.05 m above it.
average_calibration: &average
  image_width: 1200
  image_height: 720
  distortion_model: equidistant
  distortion_coefficients: [0.05638, -0.01622, 0.0, 0.0]
  camera_matrix: [574.0, 0.0, 594.0,
                  0.0, 574.0, 310.0,
                  0.0, 0.0, 1.0]

rate_hz: 60.0
shutter: global
exposure_s: 0.004
timing:
  # Frame to processing delay: fixed part plus a uniformly distributed variable part.
  # The AIRR hardware-in-the-loop simulator had delays up to 0.5 s; the real drone about 0.03 s.
  fixed_delay_s: 0.03
  variable_delay_s: 0.01
  drop_probability: 0.0

cameras:
  - name: left_outer
    calibration: *average
    body_from_camera: {translation_m: [0.12, -0.10, -0.05], yaw_deg: -30.0, tilt_up_deg: 30.0}
  - name: left_centre
    calibration: *average
    body_from_camera: {translation_m: [0.12, -0.03, -0.05], yaw_deg: -30.0, tilt_up_deg: 30.0}
  - name: right_centre
    calibration: *average
    body_from_camera: {translation_m: [0.12, 0.03, -0.05], yaw_deg: 30.0, tilt_up_deg: 30.0}
  - name: right_outer
    calibration: *average
    body_from_camera: {translation_m: [0.12, 0.10, -0.05], yaw_deg: 30.0, tilt_up_deg: 30.0}
