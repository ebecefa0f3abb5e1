# ATRV-mini, two obstacles between start and goal (atrv.md "Motion algorithm", Fig. 13-23):
# one Type I (sonar, not yellow) and one Type II (yellow, below the sonar plane).
name: atrv_two_obstacles
arena: {length_m: 10.0, width_m: 6.0, centre: [3.5, 0.0], wall_height_m: 1.0}
lighting: {preset: lab}
variation: {light_scale: 0.1, colour: 0.03, position_m: 0.05, yaw_rad: "3 deg"}
start: [0.0, 0.0, 0.0]
goal: {x: 7.0, y: 0.0, tolerance_m: 0.3}
boxes:
  - {name: type_i_1, preset: type_i, pose: [2.5, 0.2, 0.0]}
  - {name: type_ii_1, preset: type_ii, pose: [5.0, -0.3, 0.0]}
