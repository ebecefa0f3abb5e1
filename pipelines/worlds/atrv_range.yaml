# ATRV range experiment (atrv.md "Reported range results", 27-800 cm): one yellow box on the
# optical axis; the experiment moves it with Simulator.set_object_pose("target", x, 0, 0) per run.
# No walls within the range so that the box is the only yellow thing in view.
name: atrv_range
arena: {length_m: 14.0, width_m: 8.0, centre: [5.0, 0.0], walls: true}
# Area lighting (the `diffuse` preset): the top and front faces of the box then differ by ~3 Cb levels,
# inside Eq. 2's +-10 % band, so the whole silhouette is segmented as in the paper's range images.
# Under `lab` the top face is ~30 % brighter (Cb 23 vs 47) and Eq. 1-2 keep the top face alone.
lighting: {preset: diffuse}
start: [0.0, 0.0, 0.0]
boxes:
  - {name: target, preset: type_ii, pose: [2.0, 0.0, 0.0], vary: false}
