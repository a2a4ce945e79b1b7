# One gap for two: a wall across the floor at x = 2 m with a single 0.5 m gap at its
# middle (the 0.24 m UGVs pass it one at a time); two UGVs cross it in opposite
# directions, ugv0 0.2 m nearer the gap at the start than ugv1.
name: corridor2
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: rectangle, center: [2.00, 0.625], size: [0.10, 1.25], color: brown}
  - {type: rectangle, center: [2.00, 2.375], size: [0.10, 1.25], color: brown}
robots:
  - id: ugv0
    marker_id: 0
    start: [0.90, 0.90, 0.5]     # west to east, through the gap
    goal: [3.20, 2.10]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv1
    marker_id: 1
    start: [3.30, 0.80, 2.6]     # east to west, through the gap
    goal: [0.80, 2.20]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
