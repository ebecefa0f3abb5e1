# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# Run a stereo ATRV pipeline's vision chain on photos instead of the simulator (no motion: a folder
# cannot be driven). Per-frame ranges go to <report>/ranges.jsonl.
#   navflow run pipelines/atrv_rotated.yaml --overlay pipelines/overlays/image_folder.yaml \
#     --set "camera.params.pattern=/photos/left*.png" --set "camera.params.right_pattern=/photos/right*.png" \
#     --report runs/photos
# The rig (toed-in or parallel, baseline, HFOV, width) comes from the pipeline's robot profile; a
# different rig is one more --set, e.g. --set robot.camera.baseline_m=0.3
nodes:
  sim: null
  motion: null
  camera:
    plugin: source.image_folder
    params: {pattern: "left*.png", right_pattern: "right*.png"}
  threshold:
    inputs: {stereo: camera/stereo}
