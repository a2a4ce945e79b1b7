# A swap: two UGVs 2 m apart on the floor's centre line exchange places, each
# facing the other (exactly symmetric: a head-on meeting at the centre).
name: antipodal2
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles: []
robots:
  - id: ugv0
    marker_id: 0
    start: [1.0, 1.5, 0.0]
    goal: [3.0, 1.5]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv1
    marker_id: 1
    start: [3.0, 1.5, 3.141593]
    goal: [1.0, 1.5]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
