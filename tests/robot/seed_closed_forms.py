"""Appendix C's closed forms MSim and GSim, transcribed by hand from the seed.

The seed's text is OCR-garbled (e.g. `Gz3*L2 2*m3`, `L L 2*m3`, `oos(qa2)`);
each term below was read from both copies of MSim in the seed (Appendix C and
Appendix E) and the matrix rebuilt symmetrically: the seed writes row 2 col 1
identical to row 1 col 2, and row 3 cols 1, 2 identical to col 3 rows 1, 2.
Written independently of blocks/robot/derivation.py, on purpose.
"""
from math import cos, sin

import numpy as np


def _unpack(p):
    from blocks.robot.parameters import PARAM_INDEX
    return {name: p[i] for name, i in PARAM_INDEX.items()}


def seed_M(qa, p):
    """MSim of Appendix C (kg.m2)."""
    v = _unpack(p)
    m1, m2, m3 = v["m1"], v["m2"], v["m3"]
    Gx1, Gy1 = v["Gx1"], v["Gy1"]
    Gx2, Gy2, Gz2 = v["Gx2"], v["Gy2"], v["Gz2"]
    Gx3, Gy3, Gz3 = v["Gx3"], v["Gy3"], v["Gz3"]
    Ixx2, Ixx3, Iyy2, Iyy3 = v["Ixx2"], v["Ixx3"], v["Iyy2"], v["Iyy3"]
    Izz1, Izz2, Izz3 = v["Izz1"], v["Izz2"], v["Izz3"]
    Ixy2, Ixy3, Ixz2, Ixz3, Iyz2, Iyz3 = v["Ixy2"], v["Ixy3"], v["Ixz2"], v["Ixz3"], v["Iyz2"], v["Iyz3"]
    L2 = v["L2"]
    qa2, qa3 = qa[1], qa[2]

    M11 = (Ixx2 / 2 + Ixx3 / 2 + Iyy2 / 2 + Iyy3 / 2 + Izz1
           - (Ixx3 * cos(2 * qa2 + 2 * qa3)) / 2 + (Iyy3 * cos(2 * qa2 + 2 * qa3)) / 2
           - Ixy3 * sin(2 * qa2 + 2 * qa3) + Gx1 ** 2 * m1 + Gy1 ** 2 * m1 + (Gx2 ** 2 * m2) / 2
           + (Gy2 ** 2 * m2) / 2 + (Gx3 ** 2 * m3) / 2 + Gz2 ** 2 * m2 + (Gy3 ** 2 * m3) / 2 + Gz3 ** 2 * m3
           + (L2 ** 2 * m3) / 2 - (Ixx2 * cos(2 * qa2)) / 2 + (Iyy2 * cos(2 * qa2)) / 2
           - Ixy2 * sin(2 * qa2) + (Gx2 ** 2 * m2 * cos(2 * qa2)) / 2 - (Gy2 ** 2 * m2 * cos(2 * qa2)) / 2
           + (L2 ** 2 * m3 * cos(2 * qa2)) / 2 + (Gx3 ** 2 * m3 * cos(2 * qa2 + 2 * qa3)) / 2
           - (Gy3 ** 2 * m3 * cos(2 * qa2 + 2 * qa3)) / 2 + Gx3 * L2 * m3 * cos(qa3)
           - Gy3 * L2 * m3 * sin(qa3) + Gx3 * L2 * m3 * cos(2 * qa2 + qa3)
           - Gy3 * L2 * m3 * sin(2 * qa2 + qa3) - Gx2 * Gy2 * m2 * sin(2 * qa2)
           - Gx3 * Gy3 * m3 * sin(2 * qa2 + 2 * qa3))
    M12 = (- Iyz3 * cos(qa2 + qa3) - Ixz3 * sin(qa2 + qa3) - Iyz2 * cos(qa2) - Ixz2 * sin(qa2)
           - Gy3 * Gz3 * m3 * cos(qa2 + qa3) - Gx3 * Gz3 * m3 * sin(qa2 + qa3)
           - Gy2 * Gz2 * m2 * cos(qa2) - Gx2 * Gz2 * m2 * sin(qa2) - Gz3 * L2 * m3 * sin(qa2))
    M13 = (- Iyz3 * cos(qa2 + qa3) - Ixz3 * sin(qa2 + qa3)
           - Gy3 * Gz3 * m3 * cos(qa2 + qa3) - Gx3 * Gz3 * m3 * sin(qa2 + qa3))
    M22 = (m2 * Gx2 ** 2 + m3 * Gx3 ** 2 + 2 * m3 * cos(qa3) * Gx3 * L2 + m2 * Gy2 ** 2 + m3 * Gy3 ** 2
           - 2 * m3 * sin(qa3) * Gy3 * L2 + m3 * L2 ** 2 + Izz2 + Izz3)
    M23 = m3 * Gx3 ** 2 + L2 * m3 * cos(qa3) * Gx3 + m3 * Gy3 ** 2 - L2 * m3 * sin(qa3) * Gy3 + Izz3
    M33 = m3 * Gx3 ** 2 + m3 * Gy3 ** 2 + Izz3
    return np.array([[M11, M12, M13], [M12, M22, M23], [M13, M23, M33]])


def seed_G(qa, p):
    """GSim of Appendix C (N.m)."""
    v = _unpack(p)
    g, m2, m3 = v["g"], v["m2"], v["m3"]
    Gx2, Gy2, Gx3, Gy3, L2 = v["Gx2"], v["Gy2"], v["Gx3"], v["Gy3"], v["L2"]
    qa2, qa3 = qa[1], qa[2]
    return np.array([
        0.0,
        g * m2 * (Gx2 * cos(qa2) - Gy2 * sin(qa2))
        + g * m3 * (Gx3 * cos(qa2 + qa3) - Gy3 * sin(qa2 + qa3) + L2 * cos(qa2)),
        g * m3 * (Gx3 * cos(qa2 + qa3) - Gy3 * sin(qa2 + qa3)),
    ])
