# PatrolBot cluttered room (patrolbot.md "Reported behaviour"): a pink ball that moves during the
# approach, boxes for the sonar avoidance, dim-ish lab lighting.
name: patrolbot_clutter
arena: {length_m: 9.0, width_m: 7.0, centre: [3.0, 0.0]}
lighting: {preset: lab, intensity: 0.9}
variation: {light_scale: 0.15, colour: 0.03, position_m: 0.1, yaw_rad: "10 deg"}
start: [0.0, 0.0, 0.0]
goal: {x: 5.5, y: 0.5, tolerance_m: 0.5}
balls:
  - name: pink_ball
    radius_m: "10 cm"
    position: [5.5, 0.5]
    waypoints: [[5.5, -1.0], [4.5, -1.5]]
    speed_mps: 0.05
    loop: true
boxes:
  - {name: box_1, size: [0.5, 0.4, 0.5], pose: [2.0, 0.2, 0.3], rgba: [0.45, 0.35, 0.3, 1.0]}
  - {name: box_2, size: [0.4, 0.6, 0.4], pose: [3.5, -0.8, 0.0], rgba: [0.3, 0.45, 0.35, 1.0]}
  - {name: box_3, size: [0.6, 0.3, 0.6], pose: [3.2, 1.5, 0.8], rgba: [0.35, 0.35, 0.5, 1.0]}
  - {name: box_4, size: [0.4, 0.4, 0.3], pose: [1.2, -1.6, 0.0], rgba: [0.5, 0.45, 0.3, 1.0]}
