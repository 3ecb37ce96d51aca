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


def not_finite_after_half_second(t, u):
    """u until t = 0.5 s, then NaN (to test the not-finite message)."""
    return u if t <= 0.5 else np.full_like(u, np.nan)
