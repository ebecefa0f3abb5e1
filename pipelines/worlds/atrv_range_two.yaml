# ATRV two-obstacle range experiment (atrv.md §Distance, "two obstacles -> two values"): two yellow
# Type II boxes side by side; `navflow reproduce atrv --only two` moves them with
# Simulator.set_object_pose("left_box" / "right_box", x, y, 0) per pose. Lit like atrv_range.yaml.
name: atrv_range_two
arena: {length_m: 14.0, width_m: 8.0, centre: [5.0, 0.0], walls: true}
lighting: {preset: diffuse}
start: [0.0, 0.0, 0.0]
boxes:
  - {name: left_box, preset: type_ii, pose: [2.0, 0.5, 0.0], vary: false}
  - {name: right_box, preset: type_ii, pose: [3.0, -0.5, 0.0], vary: false}
