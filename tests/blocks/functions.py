"""Callables for the Function block tests, referenced by import path."""
import numpy as np


def polar(t, xy):
    """(x, y) -> radius and angle (rad)."""
    return np.hypot(xy[0], xy[1]), np.arctan2(xy[1], xy[0])


def scaled_time(t, u):
    """t * u, one output."""
    return t * u


def two_values(t, u):
    return u, u
