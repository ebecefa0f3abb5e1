# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# Colour-space study (atrv.md "Reported segmentation results", Fig. 29): the four-colour obstacle seen
# by one camera, thresholded for red, green, blue and yellow (Eq. 1-3, 19-22), then the 5x5 Gauss.
# The study sets threshold.params.space (ycbcr | hsi | cmyk) and the world (lighting preset) per run.
include: [../atrv_base.yaml]
name: study_atrv_colours
description: ATRV-mini colour segmentation of the four-colour obstacle, one camera
robot:
  profile: ../robots/atrv_mini.yaml
  camera: {rig: mono, toe_in_rad: 0.0}
nodes:
  sim:
    params:
      world: ../worlds/atrv_colours.yaml
      camera_rate_hz: 20
      max_time_s: 100000
      distortion: false
    inputs: {cmd_vel: null}
  threshold:
    plugin: colour.threshold
    params: {space: ycbcr, colours: [red, green, blue, yellow], h: 50}
    inputs: {stereo: null, image: sim/image}
  gauss:
    plugin: features.gauss
    inputs: {masks: null, mask: threshold/mask}
  moravec: null
  correspond: null
  range: null
  motion: null
  ranges: null
