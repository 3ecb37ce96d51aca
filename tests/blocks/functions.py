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


def raises(t, u):
    raise RuntimeError("the user's bug\nsecond line")


def exits(t, u):
    import sys
    sys.exit(3)


def returns_text(t, u):
    return "five"


def returns_three(t, u):
    return np.ones(3)


def slow_after_marker(t, u):
    """u, 2 ms per call; from t = 0.2 s on it creates the file $COSIM_TEST_MARKER (to know
    that a run is well under way before it is interrupted)."""
    import os
    import time
    if t >= 0.2:
        marker = os.environ.get("COSIM_TEST_MARKER")
        if marker and not os.path.exists(marker):
            open(marker, "w").close()
    time.sleep(0.002)
    return u


def slow(t, u):
    """u, 1 ms per call."""
    import time
    time.sleep(0.001)
    return u
