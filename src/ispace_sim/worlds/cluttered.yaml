# Twelve obstacles for a UGV of 0.24 m diameter: the gaps between them measure 0.28 to
# 0.45 m (the narrowest, 0.28 m, leaves it 2 cm a side); five stand 0.15 to 0.25 m off the walls.
name: cluttered
workspace: {width: 4.0, height: 3.0}
floor: {color: [196, 190, 178], texture: 0.04}
obstacles:
  - {type: rectangle, center: [0.95, 0.60], size: [0.25, 0.70], color: red}
  - {type: circle, center: [0.95, 1.75], radius: 0.22, color: blue}
  - {type: rectangle, center: [0.95, 2.65], size: [0.45, 0.20], color: green}
  - {type: polygon, points: [[1.55, 1.05], [1.95, 1.10], [1.75, 1.45]], color: orange}
  - {type: circle, center: [1.70, 0.35], radius: 0.18, color: purple}
  - {type: rectangle, center: [1.75, 2.20], size: [0.30, 0.50], yaw: 0.3, color: teal}
  - {type: circle, center: [2.45, 1.65], radius: 0.20, color: yellow}
  - {type: rectangle, center: [2.50, 0.75], size: [0.50, 0.22], yaw: -0.4, color: brown}
  - {type: polygon, points: [[2.40, 2.45], [2.85, 2.40], [2.95, 2.80], [2.50, 2.85]], color: red}
  - {type: rectangle, center: [3.20, 1.25], size: [0.22, 0.70], color: blue}
  - {type: circle, center: [3.30, 0.40], radius: 0.16, color: green}
  - {type: circle, center: [3.25, 2.05], radius: 0.17, color: orange}
robots:
  - id: ugv0
    marker_id: 0
    start: [0.35, 0.35, 0.0]
    goal: [3.65, 2.65]
