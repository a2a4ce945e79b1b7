"""Harmonic potential field planner on the raw edge map, and the fast marching baseline."""
