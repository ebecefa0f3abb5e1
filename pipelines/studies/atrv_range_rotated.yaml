# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# Range study (atrv.md "Reported range results"), rotated (toed-in) rig: the shipped pipeline without
# the motion node; `navflow reproduce atrv` moves the yellow Type II box `target` between ticks and
# reads range/range, correspond/correspondences and the sim's gt_depth / gt_mask.
# Sub-pixel variant (the study's RANGE_METHODS["stereo"]["subpixel"]): --set correspond.params.refine=face_edge
#   --set correspond.params.image=grey --set correspond.params.subpixel=true --set correspond.params.zero_mean=true
#   --set correspond.params.refine_radius=2 --set correspond.params.refine_max_shift_px=1.0
#   --set correspond.params.refine_rows_below_top=1
include: [../atrv_rotated.yaml]
name: study_atrv_range_rotated
description: ATRV-mini range experiment, toed-in rig (Eq. 10-12), no motion
robot: {profile: ../robots/atrv_mini.yaml}
nodes:
  sim:
    params:
      world: ../worlds/atrv_range.yaml
      camera_rate_hz: 20        # a frame every tick: one tick = one range measurement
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
