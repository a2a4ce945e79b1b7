"""Two hosts on one machine: Linux network namespaces joined by a veth pair (no ROS)."""
