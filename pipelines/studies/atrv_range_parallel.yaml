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
      distortion: false
    inputs: {cmd_vel: null}
  motion: null
