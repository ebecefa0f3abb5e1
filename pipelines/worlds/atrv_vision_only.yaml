# ATRV-mini, Type II obstacles only (40x30x20 cm, yellow, below the sonar plane): sonar alone
# cannot avoid them (atrv.md "Motion algorithm", reported behaviour).
name: atrv_vision_only
arena: {length_m: 10.0, width_m: 6.0, centre: [3.5, 0.0]}
lighting: {preset: lab}
variation: {light_scale: 0.1, colour: 0.03, position_m: 0.05, yaw_rad: "3 deg"}
start: [0.0, 0.0, 0.0]
goal: {x: 7.0, y: 0.0, tolerance_m: 0.3}
boxes:
  - {name: type_ii_1, preset: type_ii, pose: [2.5, 0.15, 0.0]}
  - {name: type_ii_2, preset: type_ii, pose: [5.0, -0.3, 0.0]}
