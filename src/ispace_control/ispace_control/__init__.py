"""Quadratic-curve path tracker on the HPF guidance field, with delay compensation."""
