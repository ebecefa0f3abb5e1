# yaml-language-server: $schema=../schemas/pipeline.schema.json
# ATRV-mini with the parallel stereo rig: Eq. 9 (fields of view overlap from 49.6 cm).
include: [atrv_base.yaml]
name: atrv_parallel
description: ATRV-mini, parallel stereo (Eq. 9) + sonar, two obstacles
robot:
  profile: robots/atrv_mini.yaml
  camera: {rig: parallel, toe_in_rad: 0.0}
