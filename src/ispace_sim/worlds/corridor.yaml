# A zig-zag corridor: three parallel walls whose 0.5 m gaps alternate between the top and
# the bottom, 0.5 m apart, for a UGV of 0.24 m diameter (0.13 m of clearance on each side).
name: corridor
workspace: {width: 4.0, height: 1.5}
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: rectangle, center: [1.45, 0.50], size: [0.10, 1.00], color: brown}
  - {type: rectangle, center: [2.05, 1.00], size: [0.10, 1.00], color: teal}
  - {type: rectangle, center: [2.65, 0.50], size: [0.10, 1.00], color: blue}
robots:
  - id: ugv0
    marker_id: 0
    start: [1.15, 0.60, 1.5708]
    goal: [2.95, 0.60]
    body_radius: 0.12
