# ATRV-mini, Type I obstacles only (50x60x30 cm, not yellow, within the sonar plane): the
# sonar-only experiment (atrv.md "Robot and sensors").
name: atrv_sonar_only
arena: {length_m: 10.0, width_m: 6.0, centre: [3.5, 0.0]}
lighting: {preset: lab}
variation: {light_scale: 0.1, colour: 0.03, position_m: 0.05, yaw_rad: "3 deg"}
start: [0.0, 0.0, 0.0]
goal: {x: 7.0, y: 0.0, tolerance_m: 0.3}
boxes:
  - {name: type_i_1, preset: type_i, pose: [2.5, -0.2, 0.0]}
  - {name: type_i_2, preset: type_i, pose: [5.0, 0.5, 0.0], rgba: [0.2, 0.5, 0.25, 1.0]}
