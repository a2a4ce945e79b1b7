"""Overhead camera of the iSpace: renders the simulated floor, or reads a real camera."""
