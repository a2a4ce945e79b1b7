"""Shared conventions of the iSpace packages.

Message <-> numpy conversions, geometry, QoS profiles, parameter declaration, the robot
marker, codecs, eq. (1) and the one shim over private rclpy interfaces.
"""
