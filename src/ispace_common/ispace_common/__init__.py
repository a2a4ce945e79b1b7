"""Shared conventions of the iSpace packages: message <-> numpy conversions, QoS profiles,
parameter declaration, robot marker geometry.
"""
