# A hall one UGV wide with a side opening (a T-junction): the lane from x = 1 to 3 m is
# the only way between the floor's west and east ends (0.5 m between its walls: two 0.24 m
# bodies cannot pass in it); the opening, as wide, leads north from its middle to the
# floor's edge. Two UGVs swap ends through the lane, a third comes down the opening and
# leaves by the west end. Someone has to give way: with --traffic filter the higher marker
# id steps aside (into the opening, or back out of the lane).
name: hall
workspace: {width: 4.0, height: 3.0}   # [m]
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: rectangle, center: [2.00, 0.625], size: [2.00, 1.25], color: brown}   # south block
  - {type: rectangle, center: [1.375, 2.375], size: [0.75, 1.25], color: brown}  # north, west
  - {type: rectangle, center: [2.625, 2.375], size: [0.75, 1.25], color: brown}  # north, east
robots:
  - id: ugv0
    marker_id: 0
    start: [0.40, 1.50, 0.0]     # west to east, through the lane
    goal: [3.60, 1.50]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv1
    marker_id: 1
    start: [3.60, 1.50, 3.1416]  # east to west, through the lane
    goal: [0.40, 1.50]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
  - id: ugv2
    marker_id: 2
    start: [2.00, 2.60, -1.5708] # down through the opening, out by the west end
    goal: [0.50, 0.55]
    body_radius: 0.12
    wheel_radius: 0.03
    track_width: 0.20
    max_wheel_speed: 15.0
    max_wheel_accel: 40.0
