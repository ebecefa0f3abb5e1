# ATRV-mini, three obstacles (atrv.md "Motion algorithm", reported behaviour Fig. 13-23).
name: atrv_three_obstacles
arena: {length_m: 10.0, width_m: 6.0, centre: [3.5, 0.0]}
lighting: {preset: lab}
variation: {light_scale: 0.1, colour: 0.03, position_m: 0.05, yaw_rad: "3 deg"}
start: [0.0, 0.0, 0.0]
goal: {x: 7.0, y: 0.0, tolerance_m: 0.3}
boxes:
  - {name: type_i_1, preset: type_i, pose: [2.2, 0.3, 0.0]}
  - {name: type_ii_1, preset: type_ii, pose: [4.0, -0.6, 0.0]}
  - {name: type_i_2, preset: type_i, pose: [5.6, 0.4, 0.3], rgba: [0.2, 0.3, 0.8, 1.0]}
