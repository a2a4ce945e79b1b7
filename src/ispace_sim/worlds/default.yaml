# The default iSpace floor (4 m x 3 m, as in the paper's Table 1): five obstacles of
# different shapes and colours between the UGV's start and its goal.
name: default
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: rectangle, center: [1.30, 1.00], size: [0.30, 1.00], yaw: 0.0, color: red}
  - {type: circle, center: [2.20, 2.15], radius: 0.28, color: blue}
  - {type: polygon, points: [[2.45, 0.35], [3.05, 0.45], [2.80, 1.05]], color: green}
  - {type: rectangle, center: [3.10, 1.65], size: [0.60, 0.25], yaw: 0.5, color: orange}
  - {type: circle, center: [0.75, 2.30], radius: 0.18, color: purple}
robots:
  - id: ugv0
    marker_id: 0
    start: [0.45, 0.45, 0.0]   # x [m], y [m], theta [rad]
    goal: [3.50, 2.55]         # [m]
    body_radius: 0.12          # [m]
    wheel_radius: 0.03         # r [m]
    track_width: 0.20          # W [m]
    max_wheel_speed: 15.0      # [rad/s] (0.45 m/s)
    max_wheel_accel: 40.0      # [rad/s^2]
