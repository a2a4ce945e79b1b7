# An empty floor: for calibration, the analytic-arc tests and controller tuning.
name: empty
workspace: {width: 4.0, height: 3.0}
floor: {color: [196, 190, 178], texture: 0.04}
obstacles: []
robots:
  - id: ugv0
    marker_id: 0
    start: [1.00, 1.00, 0.0]
    goal: [3.00, 2.00]
