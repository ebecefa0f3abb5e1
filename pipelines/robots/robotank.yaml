# Robotank, hydraulic tracked vehicle. Spec: shared/spec/robotank.md "Robot and sensors", "Kinematics".
# From the thesis: +-10 V servo-valve inputs, potentiometer odometry (sawtooth, one ramp per pulley
# revolution), two webcams with 78 deg field of view (taken as horizontal: interpretation), ~60 mm
# baseline (T = [59.94, -1.84, -4.87] mm), parallel axes, 320x240.
# Not in the thesis (chosen, used by the simulator only): footprint, track separation L, deadband,
# saturation, volts->speed gain, pulley radius, potentiometer range and noise.
name: robotank
footprint: {length_m: "70 cm", width_m: "50 cm", height_m: "40 cm"}
drive:
  kind: tracks
  max_v: 0.4
  max_omega: 1.2
  max_accel: 0.5
  max_alpha: 2.0
  track_width_m: "42 cm"
  command: track_voltage
  volt_max: 10.0
  volt_deadband: 1.0
  volt_saturation: 9.0
  speed_per_volt: 0.05
  pulley_radius_m: "3 cm"
  pot_v_max: 5.0
  pot_noise_v: 0.03
  wheel_radius_m: "8 cm"
camera:
  rig: parallel
  baseline_m: "60 mm"
  hfov_rad: "78 deg"
  width: 320
  height: 240
  x_m: "25 cm"
  z_m: "50 cm"
  tilt_rad: "5 deg"
  k1: -0.08
  k2: 0.01
  fps: 15
