"""rosbag2 bags without rosbag2: ``ispace record``, ``ispace replay``, ``ispace bag info``."""
