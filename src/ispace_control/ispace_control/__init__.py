"""Quadratic-curve path tracker in goal-seeking mode on the HPF guidance field, with delay
compensation.
"""
