# ATRV range experiment (atrv.md "Reported range results", 27-800 cm): one yellow box on the
# optical axis; the experiment moves it with Simulator.set_object_pose("target", x, 0, 0) per run.
# No walls within the range so that the box is the only yellow thing in view.
name: atrv_range
arena: {length_m: 14.0, width_m: 8.0, centre: [5.0, 0.0], walls: true}
lighting: {preset: lab}
start: [0.0, 0.0, 0.0]
boxes:
  - {name: target, preset: type_ii, pose: [2.0, 0.0, 0.0], vary: false}
