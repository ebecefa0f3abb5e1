# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# Run the monocular ATRV pipeline (stereo from motion, Eq. 8) on photos instead of the simulator:
# one camera's images plus the robot's pose at each one, which gives the baseline between captures.
# Per-frame ranges go to <report>/ranges.jsonl.
#   navflow run pipelines/atrv_monocular.yaml --overlay pipelines/overlays/image_folder_monocular.yaml \
#     --set "camera.params.pattern=/photos/img*.png" --set "camera.params.poses=/photos/poses.csv" \
#     --report runs/photos_mono
# poses.csv: a header row x,y,theta (optionally file), then one row per image in file order: the
# robot's pose in metres and radians (odometry frame, x forward, y left). The camera's mounting,
# HFOV and width come from the pipeline's robot profile.
nodes:
  sim: null
  motion: null
  camera:
    plugin: source.image_folder
    params: {pattern: "img*.png", poses: "poses.csv"}
  threshold:
    inputs: {image: camera/image}
  mono:
    inputs: {odom: camera/odom}
