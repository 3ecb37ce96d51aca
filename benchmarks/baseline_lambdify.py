"""(b) The careful baseline: the loop of `baseline_numpy` (numpy, scipy RK45), with M, C and
G lambdified from the symbolic model (common subexpressions shared, evaluated on floats),
what a careful user of sympy, numpy and scipy writes."""
from functools import lru_cache

import numpy as np
import sympy as sp

from cosim_blocks.robot.derivation import P as SYMBOLS
from cosim_blocks.robot.derivation import Q, QD, derive
from cosim_blocks.robot.parameters import PARAM_NAMES


@lru_cache(maxsize=1)
def lambdified():
    """(rigid_terms(*qa, *qad, *p) -> 15 floats [M (9, row-major), C (3), G (3)],
    gravity(*qa, *p) -> 3 floats)."""
    d = derive()
    params = [SYMBOLS[name] for name in PARAM_NAMES]
    terms = [*d.M, *d.C, *d.G]
    return (sp.lambdify([*Q, *QD, *params], terms, modules="math", cse=True),
            sp.lambdify([*Q, *params], list(d.G), modules="math", cse=True))


def blocks(exp):
    """The loop's blocks with the lambdified M, C, G (writing into the blocks' buffers)."""
    from .loop_numpy import LoopBlocks
    terms, gravity = lambdified()
    p = [float(v) for v in exp.p]

    def rigid_terms(qa, qad, _, M, C, G):
        values = terms(*qa.tolist(), *qad.tolist(), *p)
        M[:] = values[0:9]
        C[:] = values[9:12]
        G[:] = values[12:15]

    def gravity_into(qa, _, G):
        G[:] = gravity(*qa.tolist(), *p)
    return LoopBlocks(exp, rigid_terms, gravity_into)


def simulate(exp, method="RK45", rtol=None, atol=None):
    """Integrate the closed loop; returns (final arm angles qa (rad), rhs evaluations)."""
    from . import baseline_numpy
    return baseline_numpy.simulate(exp, method, rtol, atol, blocks=blocks(exp))
