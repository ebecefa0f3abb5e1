# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# Range study, parallel rig (Eq. 9): the shipped parallel pipeline without the motion node.
include: [../atrv_parallel.yaml]
name: study_atrv_range_parallel
description: ATRV-mini range experiment, parallel rig (Eq. 9), no motion
robot: {profile: ../robots/atrv_mini.yaml}
nodes:
  sim:
    params:
      world: ../worlds/atrv_range.yaml
      camera_rate_hz: 20
      max_time_s: 100000
      distortion: false         # uncalibrated rig: the paper's equations assume a pinhole
      msaa_samples: 4           # anti-aliased colour images (edge pixels blend, as on a real sensor); gt stays exact
    inputs: {cmd_vel: null}
  correspond:                   # the colour pair, for the sub-pixel variant (refine: face_edge, image: grey)
    inputs: {stereo: sim/stereo}
    # drop region pairs whose left point is > 2 rows off the right point's epipolar line: two different
    # physical corners (a side face seen by one camera only, a corner cut by the image border)
    params: {epipolar_check_px: 2.0}
  range:                        # the paper's range table scores one value per pose (one obstacle: drop the
    params: {combine: single}   # min and max, average the rest); the navigation pipelines use combine: auto
  motion: null
  threshold:                    # Eq. 1's h = 50 px: boxes out to 8 m count (the navigation base uses 200)
    params: {h: 50}
