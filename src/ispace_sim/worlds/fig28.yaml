# The paper's Fig. 28 (Sec. VI.F) as a layout: five UGVs, each from its start S to its
# target T across the floor among four obstacles, their straight S-T lines crossing near
# the middle: ugv0, ugv1, ugv2 from the west side to the east side (the outer two swapping
# rows), ugv3 from south to north around the central disc, ugv4 from the east to the west.
name: fig28
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: circle, center: [2.00, 1.50], radius: 0.25, color: blue}
  - {type: rectangle, center: [1.10, 2.35], size: [0.50, 0.25], yaw: 0.3, color: red}
  - {type: rectangle, center: [2.95, 0.65], size: [0.50, 0.25], yaw: 0.3, color: orange}
  - {type: polygon, points: [[2.75, 2.05], [3.20, 2.15], [2.95, 2.55]], color: green}
  - {type: circle, center: [0.95, 0.80], radius: 0.15, color: purple}
robots:
  - id: ugv0
    marker_id: 0
    start: [0.40, 0.40, 0.6]
    goal: [3.60, 2.60]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv1
    marker_id: 1
    start: [0.40, 1.50, 0.0]
    goal: [3.60, 1.50]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv2
    marker_id: 2
    start: [0.40, 2.60, -0.6]
    goal: [3.60, 0.40]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv3
    marker_id: 3
    start: [2.00, 0.35, 1.5708]
    goal: [2.00, 2.65]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv4
    marker_id: 4
    start: [3.60, 1.00, 2.8]
    goal: [0.40, 2.00]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
