"""Appendix C's closed forms MSim, GSim and CSim, transcribed by hand from the seed.

The seed's text is OCR-garbled (e.g. `Gz3*L2 2*m3`, `L L 2*m3`, `oos(qa2)`);
each term below was read from both copies of MSim in the seed (Appendix C and
Appendix E) and the matrix rebuilt symmetrically: the seed writes row 2 col 1
identical to row 1 col 2, and row 3 cols 1, 2 identical to col 3 rows 1, 2.
Written independently of blocks/robot/derivation.py, on purpose.
"""
from math import cos, sin

import numpy as np


def _unpack(p):
    from cosim_blocks.robot.parameters import PARAM_INDEX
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


def seed_C(qa, qad, p):
    """CSim of Appendix C (N.m), transcribed from Appendix E's cleaner copy.

    Grouped by speed products as the seed writes them (C1 = -q3d (q1d A1 + q2d B3 +
    q3d B3) - q2d (q2d B23 + q3d B23h + q1d A2), ...). Its squared-speed
    (centrifugal) terms equal the Christoffel derivation; its cross (Coriolis)
    terms do not, see tests/robot/test_derivation.py."""
    v = _unpack(p)
    m2, m3, L2 = v["m2"], v["m3"], v["L2"]
    Gx2, Gy2, Gz2, Gx3, Gy3, Gz3 = v["Gx2"], v["Gy2"], v["Gz2"], v["Gx3"], v["Gy3"], v["Gz3"]
    Ixx2, Ixx3, Iyy2, Iyy3 = v["Ixx2"], v["Ixx3"], v["Iyy2"], v["Iyy3"]
    Ixy2, Ixy3, Ixz2, Ixz3, Iyz2, Iyz3 = v["Ixy2"], v["Ixy3"], v["Ixz2"], v["Ixz3"], v["Iyz2"], v["Iyz3"]
    q2, q3 = qa[1], qa[2]
    q1d, q2d, q3d = qad
    c22, s22 = cos(2*q2), sin(2*q2)
    c2233, s2233 = cos(2*q2+2*q3), sin(2*q2+2*q3)
    c23, s23 = cos(q2+q3), sin(q2+q3)
    c2, s2, c3, s3 = cos(q2), sin(q2), cos(q3), sin(q3)
    c223, s223 = cos(2*q2+q3), sin(2*q2+q3)
    A1 = (Ixy3*c2233 - Ixx3*s2233/2 + Iyy3*s2233/2 + Ixz3*c23/2 - Iyz3*s23/2 + Gx3**2*m3*s2233/2
          - Gy3**2*m3*s2233/2 + Gx3*Gz3*m3*c23/2 - Gy3*Gz3*m3*s23/2 + Gy3*L2*m3*c3/2 + Gx3*L2*m3*s3/2
          + Gy3*L2*m3*c223/2 + Gx3*L2*m3*s223/2 + Gx3*Gy3*m3*c2233)
    B3 = Ixz3*c23 - Iyz3*s23 + Gx3*Gz3*m3*c23 - Gy3*Gz3*m3*s23
    B23 = (Ixz3*c23 - Iyz3*s23 + Ixz2*c2 - Iyz2*s2 + Gx3*Gz3*m3*c23 - Gy3*Gz3*m3*s23
           + Gx2*Gz2*m2*c2 + Gz3*L2*m3*c2 - Gy2*Gz2*m2*s2)
    B23h = (Ixz3*c23 - Iyz3*s23 + Ixz2*c2/2 - Iyz2*s2/2 + Gx3*Gz3*m3*c23 - Gy3*Gz3*m3*s23
            + Gx2*Gz2*m2*c2/2 + Gz3*L2*m3*c2/2 - Gy2*Gz2*m2*s2/2)
    A2 = (m2*s22*Gx2**2/2 + m2*c22*Gx2*Gy2 + Gz2*m2*c2*Gx2/2 + m3*s2233*Gx3**2/2 + m3*c2233*Gx3*Gy3
          + m3*s223*Gx3*L2 + Gz3*m3*c23*Gx3/2 - m2*s22*Gy2**2/2 - Gz2*m2*s2*Gy2/2 - m3*s2233*Gy3**2/2
          + m3*c223*Gy3*L2 - Gz3*m3*s23*Gy3/2 + m3*s22*L2**2/2 + Gz3*m3*c2*L2/2 + Ixy3*c2233
          - Ixx3*s2233/2 + Iyy3*s2233/2 + Ixz3*c23/2 - Iyz3*s23/2 + Ixz2*c2/2 - Iyz2*s2/2
          + Ixy2*c22 - Ixx2*s22/2 + Iyy2*s22/2)
    C1 = -q3d*(q1d*A1 + q2d*B3 + q3d*B3) - q2d*(q2d*B23 + q3d*B23h + q1d*A2)
    A3 = (m2*s22*Gx2**2/2 + m2*c22*Gx2*Gy2 + m3*s2233*Gx3**2/2 + m3*c2233*Gx3*Gy3 + m3*s223*Gx3*L2
          - m2*s22*Gy2**2/2 - m3*s2233*Gy3**2/2 + m3*c223*Gy3*L2 + m3*s22*L2**2/2 + Ixy3*c2233
          - Ixx3*s2233/2 + Iyy3*s2233/2 + Ixy2*c22 - Ixx2*s22/2 + Iyy2*s22/2)
    B4 = (Ixz3*c23/2 - Iyz3*s23/2 + Ixz2*c2/2 - Iyz2*s2/2 + Gx3*Gz3*m3*c23/2 - Gy3*Gz3*m3*s23/2
          + Gx2*Gz2*m2*c2/2 + Gz3*L2*m3*c2/2 - Gy2*Gz2*m2*s2/2)
    B5 = Ixz3*c23/2 - Iyz3*s23/2 + Gx3*Gz3*m3*c23/2 - Gy3*Gz3*m3*s23/2
    E1 = Gy3*L2*m3*c3/2 + Gx3*L2*m3*s3/2
    C2 = q1d*(q1d*A3 + q2d*B4 + q3d*B5) - q3d*(q1d*E1 + q2d*3*E1 + q3d*2*E1)
    A4 = (Ixy3*c2233 - Ixx3*s2233/2 + Iyy3*s2233/2 + Gx3**2*m3*s2233/2 - Gy3**2*m3*s2233/2
          + Gy3*L2*m3*c3/2 + Gx3*L2*m3*s3/2 + Gy3*L2*m3*c223/2 + Gx3*L2*m3*s223/2 + Gx3*Gy3*m3*c2233)
    C3 = q1d*(q1d*A4 + q2d*B5 + q3d*B5) + q2d*(q2d*2*E1 + q3d*E1)
    return np.array([C1, C2, C3])
