# yaml-language-server: $schema=../schemas/pipeline.schema.json
# ATRV-mini with one camera: stereo from motion (Eq. 8/18). The robot's odometry gives the baseline B
# between two captures while it drives straight; the image-subtraction + line-scan variant (Fig. 24) is
#   --set mono.params.method=subtraction
include: [atrv_base.yaml]
name: atrv_monocular
description: ATRV-mini, monocular stereo from motion (Eq. 8) + sonar, two obstacles
robot:
  profile: robots/atrv_mini.yaml
  camera: {rig: mono, toe_in_rad: 0.0}
nodes:
  threshold:
    plugin: colour.threshold
    inputs: {stereo: null, image: sim/image}
  gauss:
    plugin: features.gauss
    inputs: {masks: null, mask: threshold/mask}
  moravec:
    plugin: features.moravec
    inputs: {masks: null, mask: gauss/filtered}
  correspond: null
  range: null
  mono:
    plugin: stereo.monocular
    params: {min_baseline_m: 0.4, min_shift_px: 2.0}   # B = 0.4 m: ~1 px of Moravec jitter is < 10 % at 2 m
    inputs: {mask: gauss/filtered, points: moravec/points, odom: sim/odom}
  motion:
    inputs: {range: mono/range}
  ranges:
    inputs: {msg: mono/range}
