# Robotank indoor run (robotank.md "Navigation"): a textured room with boxes between start and
# goal; floor and wall noise textures give SSD block matching something to match.
name: robotank_room
arena: {length_m: 8.0, width_m: 5.0, centre: [3.0, 0.0], floor_texture: noise, wall_texture: noise}
lighting: {preset: lab}
variation: {light_scale: 0.1, colour: 0.03, position_m: 0.05, yaw_rad: "5 deg"}
start: [0.0, 0.0, 0.0]
goal: {x: 5.5, y: 0.5, tolerance_m: 0.3}
boxes:
  - {name: box_1, size: [0.4, 0.5, 0.5], pose: [2.0, 0.1, 0.2], rgba: [0.7, 0.4, 0.2, 1.0]}
  - {name: box_2, size: [0.5, 0.4, 0.6], pose: [3.8, 0.9, 0.0], rgba: [0.3, 0.5, 0.7, 1.0]}
  - {name: box_3, size: [0.4, 0.4, 0.4], pose: [3.5, -1.2, 0.0], rgba: [0.5, 0.6, 0.3, 1.0]}
