# ATRV segmentation test (atrv.md "Reported segmentation results"): a four-colour obstacle
# (red, green, blue, yellow faces) turned 45 deg so that two faces are in view, and single-colour boxes.
name: atrv_colours
arena: {length_m: 8.0, width_m: 6.0, centre: [3.0, 0.0]}
lighting: {preset: lab}
variation: {light_scale: 0.15, colour: 0.0}
start: [0.0, 0.0, 0.0]
boxes:
  - {name: four_colour, preset: four_colour, pose: [2.0, 0.0, "225 deg"]}
  - {name: red_box, size: [0.3, 0.3, 0.3], pose: [3.0, 1.0, 0.0], rgba: [0.85, 0.1, 0.1, 1.0]}
  - {name: green_box, size: [0.3, 0.3, 0.3], pose: [3.2, -1.0, 0.0], rgba: [0.1, 0.7, 0.15, 1.0]}
  - {name: blue_box, size: [0.3, 0.3, 0.3], pose: [4.0, 0.3, 0.0], rgba: [0.1, 0.2, 0.85, 1.0]}
