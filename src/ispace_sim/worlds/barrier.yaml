# Paper Fig. 25: a wall splits the workspace in two; a goal on the far side is unreachable.
name: barrier
workspace: {width: 4.0, height: 3.0}
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: rectangle, center: [2.00, 1.50], size: [0.10, 3.00], color: brown}
  - {type: circle, center: [1.00, 2.20], radius: 0.20, color: blue}
robots:
  - id: ugv0
    marker_id: 0
    start: [0.60, 1.20, 0.0]
    goal: [3.40, 1.50]
