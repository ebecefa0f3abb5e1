# Stereo calibration target (robotank.md "Stereo chain": calibration before rectification): a
# 10x7-square chessboard (9x6 inner corners, 6 cm squares) 1.2 m ahead, facing the robot; the
# calibration script moves the robot (set_robot_pose) to view it from several poses.
name: calibration_chessboard
arena: {length_m: 6.0, width_m: 5.0, centre: [1.5, 0.0], floor_texture: plain, wall_texture: plain}
lighting: {preset: bright}
start: [0.0, 0.0, 0.0]
chessboards:
  - {name: chessboard, squares: [10, 7], square_m: "6 cm", pose: [1.2, 0.0, 0.5, "180 deg"]}
