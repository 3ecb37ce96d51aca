"""Values that blow up: not finite, or past OVERFLOW in magnitude.

A state, derivative or signal beyond 1e300 is no physical quantity but a run on its way
to inf, and it must stop there: ODEPACK (LSODA) takes an error estimate that overflowed
to NaN for a success (NaN > 1 is false), so a state growing like exp(700 t) froze just
below the float limit (2.5e305) while time went on, and a live run streamed that value
for ever. The run loop checks states at every accepted step, and logged signals at every
recorded row, with `bounded`; `where` names the first element that is not.
"""
import math

import numpy as np
from numba import njit
from scipy.linalg.blas import ddot

OVERFLOW = 1e300        # largest magnitude a state, derivative or signal may take
DOT_MAX = 4096          # elements up to which one BLAS dot product is the fast path


@njit(cache=True)
def within(a):
    """`bounded` in compiled code, element by element (for the compiled loops)."""
    for i in range(a.size):
        if not abs(a[i]) <= OVERFLOW:
            return False
    return True


def bounded(a):
    """Whether every element of the float array `a` is finite and within +-OVERFLOW.

    The fast path is one BLAS dot product (no temporary, no numpy warning when it
    overflows): a finite sum of squares means every |a_i| < 1.4e154; otherwise, and for
    arrays past DOT_MAX (where a threaded BLAS is slower than numpy), the extremes are
    compared with OVERFLOW."""
    v = a.ravel()
    if 0 < v.size <= DOT_MAX and math.isfinite(ddot(v, v)):
        return True
    return v.size == 0 or bool(-OVERFLOW <= v.min() and v.max() <= OVERFLOW)


def first(a):
    """Index (flat) of the first element of `a` that is not finite or beyond OVERFLOW."""
    return int(np.flatnonzero(~(np.abs(a.ravel()) <= OVERFLOW))[0])


def what(value):
    """'is not finite' or 'overflows (2.56e+305, beyond 1e+300)' for one element."""
    if not math.isfinite(value):
        return "is not finite"
    return f"overflows ({value:.3g}, beyond {OVERFLOW:g})"
