# yaml-language-server: $schema=../schemas/pipeline.schema.json
# The rotated ATRV-mini pipeline split over two hosts with Eclipse Zenoh: the robot runs the simulator
# (or its drivers) and the motion algorithm; a laptop runs the vision chain. Start one process per host:
#   navflow run pipelines/atrv_rotated_split.yaml --host robot  --report runs/split_robot
#   navflow run pipelines/atrv_rotated_split.yaml --host laptop --report runs/split_laptop
# On two machines, point the endpoints at the robot's address: --set "hosts.robot.listen=[tcp/0.0.0.0:7447]"
# and --set "hosts.laptop.connect=[tcp/<robot ip>:7447]". If the laptop dies, the robot stops (exit 1).
include: [atrv_rotated.yaml]
name: atrv_rotated_split
description: ATRV-mini, toed-in stereo + sonar; simulator and motion on the robot, vision on a laptop
executor: zenoh
hosts:
  robot: {listen: ["tcp/127.0.0.1:7447"], description: "the robot computer: drivers and motion"}
  laptop: {connect: ["tcp/127.0.0.1:7447"], description: "an offboard computer: vision"}
nodes:
  sim: {host: robot}
  motion: {host: robot}
  threshold: {host: laptop}
  gauss: {host: laptop}
  moravec: {host: laptop}
  correspond: {host: laptop}
  range: {host: laptop}
  ranges: {host: laptop}
