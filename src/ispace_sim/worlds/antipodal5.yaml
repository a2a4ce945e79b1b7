# Five UGVs on a circle of 1 m radius about the floor's centre, 72 degrees apart,
# each to the antipodal point (between two other starts, 0.62 m from each): the five
# straight paths meet at the centre (exactly symmetric).
name: antipodal5
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles: []
robots:
  - id: ugv0
    marker_id: 0
    start: [2.0, 2.5, -1.570796]
    goal: [2.0, 0.5]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv1
    marker_id: 1
    start: [1.048943, 1.809017, -0.314159]
    goal: [2.951057, 1.190983]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv2
    marker_id: 2
    start: [1.412215, 0.690983, 0.942478]
    goal: [2.587785, 2.309017]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv3
    marker_id: 3
    start: [2.587785, 0.690983, 2.199115]
    goal: [1.412215, 2.309017]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv4
    marker_id: 4
    start: [2.951057, 1.809017, -2.827433]
    goal: [1.048943, 1.190983]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
