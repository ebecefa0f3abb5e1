# yaml-language-server: $schema=../schemas/pipeline.schema.json
# ATRV-mini (Tsalatsanis et al. 2007), the part every rig shares: simulator, colour threshold, 5x5 Gauss,
# Moravec interest points, and the sonar + vision motion algorithm with a fuzzy goal controller (Fig. 1, 10).
# The rig-specific files (atrv_rotated.yaml, atrv_parallel.yaml, atrv_monocular.yaml) include this one.
# Compare colour spaces with one flag:   --set threshold.params.space=hsi   (ycbcr | hsi | cmyk)
# Sonar only / vision only:              --set motion.params.use_vision=false   /   --set motion.params.use_sonar=false
include: [params/atrv_colour_bounds.yaml]   # the paper's fixed colour bounds, to retune per camera
name: atrv_base
description: ATRV-mini vision + sonar navigation (shared base)
robot: robots/atrv_mini.yaml
clock: {rate_hz: 20}            # must equal 1 / sim.params.dt
nodes:
  sim:
    plugin: sim.mujoco
    params:
      world: worlds/atrv_two_obstacles.yaml
      dt: 0.05
      camera_rate_hz: 10        # the paper's cameras gave 14 fps; a 20 Hz clock ticks only divisors of 20
      sonar_rate_hz: 10
      max_time_s: 90
    inputs: {cmd_vel: motion/cmd_vel}
  threshold:
    plugin: colour.threshold_stereo
    # h = 200 px for navigation: Eq. 1 takes the lowest Cb bin holding more than h pixels, so with the
    # 50 px default a far box's small sunlit top face can set T and its +-10 % band then hides a
    # nearer yellow box (seen in atrv_vision_only, seed 1). 200 px is a Type II face at ~4 m; the
    # range study (pipelines/studies/) keeps 50 px to measure out to 8 m.
    params: {space: ycbcr, colours: [yellow], h: 200}
    inputs: {stereo: sim/stereo}
  gauss:
    plugin: features.gauss_stereo
    inputs: {masks: threshold/masks}
  moravec:
    plugin: features.moravec_stereo
    inputs: {masks: gauss/filtered}
  correspond:
    plugin: stereo.correspond
    # The range studies add epipolar_check_px: 2.0 (drop a region pair > 2 rows off the epipolar line:
    # two different physical corners). Not here: under the worlds' `lab` lighting the mask is often the
    # box's thin sunlit top face, whose quadrant maxima are 2-5 rows apart, and the check then keeps
    # the wrong pairs (atrv_vision_only collided with it on).
    params: {method: regions}
    inputs: {points: moravec/points, masks: gauss/filtered}
  range:
    plugin: stereo.range
    inputs: {correspondences: correspond/correspondences, masks: gauss/filtered}
  motion:
    plugin: navigation.atrv_motion
    inputs: {odom: sim/odom, goal: sim/goal, sonar: sim/sonar, range: range/range}
  ranges:                       # per-frame ranges as JSON lines: <report>/ranges.jsonl
    plugin: core.recorder
    inputs: {msg: range/range}
