# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# Navigation study (atrv.md "Motion algorithm", Fig. 13-22): the shipped rotated-rig pipeline; the
# study sets sim.params.world and motion.params.use_sonar / use_vision per run.
include: [../atrv_rotated.yaml]
name: study_atrv_nav
description: ATRV-mini navigation, toed-in stereo + sonar (Fig. 13-22)
robot: {profile: ../robots/atrv_mini.yaml}
nodes:
  sim:
    # the study taps every output (for the collision messages), which would also turn on the
    # ground-truth renders it never reads
    params: {world: ../worlds/atrv_two_obstacles.yaml, ground_truth: false}
