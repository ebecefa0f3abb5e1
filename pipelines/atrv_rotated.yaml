# yaml-language-server: $schema=../schemas/pipeline.schema.json
# ATRV-mini with the rotated (toed-in, alpha = 12 deg) stereo rig: Eq. 10-12. The paper's best rig.
include: [atrv_base.yaml]
name: atrv_rotated
description: ATRV-mini, toed-in stereo (Eq. 10-12) + sonar, two obstacles
robot: robots/atrv_mini.yaml
