"""The JointController's gain schedule: P, I, D per joint from a table over the joint angles 2 and 3.

The table holds the nine gains [P(3), I(3), D(3)] at every point of a grid
q2 x q3 (rad, ascending; M, C and G do not depend on joint 1's angle) and is
interpolated bilinearly at the arm-angle reference qa_ref, held at the edge
values outside the grid. The kernel parameters of a schedule are
[n2, n3, q2 (n2), q3 (n3), table (n2 * n3 * 9, row-major over q2, q3, gain)].
"""
import numpy as np
from numba import njit

from cosim.errors import ParameterError

GAINS = 9       # P(3), I(3), D(3)


def pack(q2, q3, table, where):
    """The kernel parameters of a schedule; table: n2 x n3 x 3 (P, I, D) x 3 (joints)."""
    q2, q3 = (np.asarray(q, float).ravel() for q in (q2, q3))
    table = np.asarray(table, float)
    for name, q in (("schedule_q2", q2), ("schedule_q3", q3)):
        if q.size < 1 or not np.all(np.isfinite(q)) or np.any(np.diff(q) <= 0):
            raise ParameterError(f"{where}, parameter '{name}': needs ascending finite angles (rad), got {q.tolist()}")
    if table.shape != (q2.size, q3.size, 3, 3):
        raise ParameterError(f"{where}, parameter 'gain_table': needs {q2.size} x {q3.size} x 3 (P, I, D) x 3 "
                             f"(joints) values for the grid, got shape {table.shape}")
    if not np.all(np.isfinite(table)) or np.any(table < 0):
        raise ParameterError(f"{where}, parameter 'gain_table': needs finite gains >= 0")
    return np.concatenate([[q2.size, q3.size], q2, q3, table.ravel()])


@njit(cache=True)
def _cell(grid, q):
    """Index i of the cell [grid[i], grid[i+1]] holding q, its weight w in [0, 1] and dw/dq (1/rad)."""
    n = grid.size
    if n == 1 or q <= grid[0]:
        return 0, 0.0, 0.0
    if q >= grid[n - 1]:
        return n - 2, 1.0, 0.0
    i = 0
    while grid[i + 1] < q:
        i += 1
    width = grid[i + 1] - grid[i]
    return i, (q - grid[i]) / width, 1.0 / width


@njit(cache=True)
def scheduled_gains(s, q2, q3, gains, dgains):
    """Gains (9) at (q2, q3) rad from the schedule parameters s into gains; their partials
    d gains / d [q2, q3] into dgains (9 x 2)."""
    n2, n3 = int(s[0]), int(s[1])
    g2 = s[2:2 + n2]
    g3 = s[2 + n2:2 + n2 + n3]
    table = s[2 + n2 + n3:]
    i, a, da = _cell(g2, q2)
    k, b, db = _cell(g3, q3)
    i1 = min(i + 1, n2 - 1)
    k1 = min(k + 1, n3 - 1)
    for g in range(GAINS):
        v00 = table[(i * n3 + k) * GAINS + g]
        v01 = table[(i * n3 + k1) * GAINS + g]
        v10 = table[(i1 * n3 + k) * GAINS + g]
        v11 = table[(i1 * n3 + k1) * GAINS + g]
        low = v00 + b * (v01 - v00)
        high = v10 + b * (v11 - v10)
        gains[g] = low + a * (high - low)
        dgains[g, 0] = da * (high - low)
        dgains[g, 1] = db * ((1.0 - a) * (v01 - v00) + a * (v11 - v10))
