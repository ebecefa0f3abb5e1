# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# Range study, monocular stereo from motion (Eq. 8/18): the shipped mono pipeline without the motion
# node. The study drives the robot by B between the two captures through Simulator.step (so the
# encoder odometry, with its noise, measures B) and ticks the graph only at the captures.
include: [../atrv_monocular.yaml]
name: study_atrv_range_monocular
description: ATRV-mini range experiment, one camera, stereo from motion (Eq. 8), no motion node
robot: {profile: ../robots/atrv_mini.yaml}
nodes:
  sim:
    params:
      world: ../worlds/atrv_range.yaml
      camera_rate_hz: 20
      max_time_s: 100000
      distortion: false         # uncalibrated camera: the paper's equations assume a pinhole
      msaa_samples: 4           # anti-aliased colour images (edge pixels blend, as on a real sensor); gt stays exact
    inputs: {cmd_vel: null}
  mono:                         # the capture's image, for refine=radial (epipolar rays from the focus of expansion)
    inputs: {image: sim/image}
    # measurements only: no dead-reckoned range between them; one value per pose, as the paper's
    # range table (one obstacle: drop min and max, average the rest; navigation uses combine: auto)
    params: {track_max_travel_m: 0, combine: single}
  motion: null
  threshold:                    # Eq. 1's h = 50 px: boxes out to 8 m count (the navigation base uses 200)
    params: {h: 50}
