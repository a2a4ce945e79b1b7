# Four UGVs on a circle of 1 m radius about the floor's centre, 90 degrees apart,
# each to the antipodal point: every goal is another UGV's start, and the four
# straight paths meet at the centre (exactly symmetric).
name: antipodal4
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles: []
robots:
  - id: ugv0
    marker_id: 0
    start: [3.0, 1.5, 3.141593]
    goal: [1.0, 1.5]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv1
    marker_id: 1
    start: [2.0, 2.5, -1.570796]
    goal: [2.0, 0.5]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv2
    marker_id: 2
    start: [1.0, 1.5, 0.0]
    goal: [3.0, 1.5]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv3
    marker_id: 3
    start: [2.0, 0.5, 1.570796]
    goal: [2.0, 2.5]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
