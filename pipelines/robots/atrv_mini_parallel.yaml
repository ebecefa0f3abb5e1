# ATRV-mini, parallel stereo rig (fields of view overlap from 49.6 cm). Spec: shared/spec/atrv.md "Robot and sensors".
# From the paper: baseline 45 cm, HFOV 48.8 deg (half 24.4 deg), 320x240 at 14 fps, toe-in 12 deg,
# 24 sonars (front 0-3 left, 20-23 right), reliable within 2 m, max speed 0.6 m/s.
# Not in the paper (approximate RWI ATRV-mini data sheet, used only for collisions and clearance):
# footprint, track width, accelerations, camera height, sonar plane height (chosen between the
# Type II top at 0.2 m and the Type I top at 0.3 m so that Type II is below the sonar plane).
name: atrv_mini_parallel
footprint: {length_m: "78 cm", width_m: "54 cm", height_m: "45 cm"}
drive:
  kind: skid
  max_v: 0.6
  max_omega: 1.5
  max_accel: 0.8
  max_alpha: 3.0
  track_width_m: "46 cm"
  command: twist
  wheel_radius_m: "12.5 cm"
  encoder_noise: 0.01
camera:
  rig: parallel
  baseline_m: "45 cm"
  toe_in_rad: 0.0
  hfov_rad: "48.8 deg"
  width: 320
  height: 240
  x_m: "20 cm"
  z_m: "60 cm"
  tilt_rad: "10 deg"
  fps: 14
sonar:
  count: 24
  ring_radius_m: "30 cm"
  z_m: "25 cm"
  max_range_m: 2.0
  min_range_m: "10 cm"
  beam_width_rad: "30 deg"
  front_left: [0, 1, 2, 3]
  front_right: [20, 21, 22, 23]
