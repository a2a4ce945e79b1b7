"""A run's measures and pictures (no ROS): the metrics of DESIGN.md, the overlay, plots."""
