# MobileRobots PatrolBot. Spec: shared/spec/patrolbot.md "Robot and sensors", "Sonar obstacle avoidance".
# From the paper: differential drive, 59x48x38 cm, turns in place, 16 sonars in two arrays of 8,
# 5000 mm max range, six front sonars as FRONT-LEFT 3 / FRONT-RIGHT 3, 640x480 camera at 25 fps.
# Sonar angles follow the usual MobileRobots 8-sonar array layout (90, 50, 30, 10, -10, -30, -50,
# -90 deg front; mirrored rear) - not given in the paper. The default firing schedule s1..s6 fires
# the six front sonars one at a time (crosstalk avoidance), then the rest.
name: patrolbot
footprint: {length_m: "59 cm", width_m: "48 cm", height_m: "38 cm"}
drive:
  kind: diff
  max_v: 0.7
  max_omega: 1.7
  max_accel: 1.0
  max_alpha: 3.0
  track_width_m: "40 cm"
  command: twist
  wheel_radius_m: "9.5 cm"
camera:
  rig: mono
  hfov_rad: "48 deg"
  width: 640
  height: 480
  x_m: "20 cm"
  z_m: "45 cm"
  fps: 25
sonar:
  count: 16
  max_range_m: "5000 mm"
  min_range_m: "15 cm"
  beam_width_rad: "30 deg"
  z_m: "25 cm"
  poses:
    - [0.23, 0.20, 1.5708]
    - [0.28, 0.14, 0.8727]
    - [0.30, 0.08, 0.5236]
    - [0.31, 0.03, 0.1745]
    - [0.31, -0.03, -0.1745]
    - [0.30, -0.08, -0.5236]
    - [0.28, -0.14, -0.8727]
    - [0.23, -0.20, -1.5708]
    - [-0.23, -0.20, -1.5708]
    - [-0.28, -0.14, -2.2689]
    - [-0.30, -0.08, -2.6180]
    - [-0.31, -0.03, -2.9671]
    - [-0.31, 0.03, 2.9671]
    - [-0.30, 0.08, 2.6180]
    - [-0.28, 0.14, 2.2689]
    - [-0.23, 0.20, 1.5708]
  front_left: [1, 2, 3]
  front_right: [4, 5, 6]
  schedule: [[1], [2], [3], [4], [5], [6], [0, 7, 8, 9, 10, 11, 12, 13, 14, 15]]
