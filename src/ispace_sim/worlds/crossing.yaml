# A crossroads: two UGVs whose straight paths cross at right angles at (1.6, 1.5), each
# 1.15 m from the crossing at the start (they reach it together), with a block in two
# opposite corners of the crossing that hides each from the other until it is close.
name: crossing
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: rectangle, center: [0.85, 0.75], size: [0.60, 0.60], yaw: 0.0, color: red}
  - {type: rectangle, center: [2.45, 2.30], size: [0.80, 0.50], yaw: 0.0, color: blue}
robots:
  - id: ugv0
    marker_id: 0
    start: [0.45, 1.50, 0.0]     # west to east
    goal: [3.55, 1.50]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv1
    marker_id: 1
    start: [1.60, 0.35, 1.5708]  # south to north
    goal: [1.60, 2.65]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
