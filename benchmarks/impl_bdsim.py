"""(d) The closed loop in bdsim: one block class each for the reference, the reference
generator, the controller and the plant (vector signals on the wires), solved by bdsim's
solve_ivp RK45 at the experiment's tolerances with no step limit.
"""
import contextlib
import io

import numpy as np

from .loop_numpy import LoopBlocks


def _quiet_import():
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        import bdsim
        from bdsim.block import ContinuousBlock, FunctionBlock, SourceBlock
    return bdsim, ContinuousBlock, FunctionBlock, SourceBlock


def block_classes():
    """bdsim block classes built on loop_numpy's equations."""
    bdsim, ContinuousBlock, _, SourceBlock = _quiet_import()

    class Reference(SourceBlock):
        nin, nout = 0, 1

        def __init__(self, reference, **kw):
            super().__init__(**kw)
            self.reference = reference

        def output(self, t, u, x):
            return [self.reference(t)]

    class RefGen(ContinuousBlock):
        nin, nout = 1, 1

        def __init__(self, b, **kw):
            super().__init__(nstates=9, x0=b.w0(), **kw)
            self.b = b

        def output(self, t, u, x):
            return [x[6:9] / self.b.n]

        def deriv(self, t, u, x):
            return self.b.refgen_der(x, np.asarray(u[0]))

    class Controller(ContinuousBlock):
        nin, nout = 3, 1          # qm_ref, qm, qa_ref -> tau

        def __init__(self, b, **kw):
            super().__init__(nstates=6, x0=b.c0(), feedthrough=True, **kw)
            self.b = b

        def output(self, t, u, x):
            return [self.b.controller_out(x, np.asarray(u[0]), np.asarray(u[1]), np.asarray(u[2]))]

        def deriv(self, t, u, x):
            return self.b.controller_der(x, np.asarray(u[0]), np.asarray(u[1]), np.asarray(u[2]))

    class Plant(ContinuousBlock):
        nin, nout = 1, 2          # tau -> qa, qm

        def __init__(self, b, **kw):
            super().__init__(nstates=12, x0=b.x0(), **kw)
            self.b = b
            self.calls = 0

        def output(self, t, u, x):
            return [x[0:3], x[6:9]]

        def deriv(self, t, u, x):
            self.calls += 1
            return self.b.plant_der(x, np.asarray(u[0]))

    return bdsim, Reference, RefGen, Controller, Plant


def runner(exp):
    """A callable that simulates once and returns (final qa (rad), rhs evaluations)."""
    bdsim, Reference, RefGen, Controller, Plant = block_classes()
    b = LoopBlocks(exp)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        sim = bdsim.BDSim(animation=False, graphics=False, progress=False, verbose=False)
    bd = sim.blockdiagram()
    ref, refgen, ctrl, plant = Reference(exp.reference), RefGen(b), Controller(b), Plant(b)
    for blk in (ref, refgen, ctrl, plant):
        bd.add_block(blk)
    bd.connect(ref, refgen)
    bd.connect(refgen, ctrl[0])
    bd.connect(plant[1], ctrl[1])
    bd.connect(ref, ctrl[2])
    bd.connect(ctrl, plant)
    with contextlib.redirect_stdout(io.StringIO()):
        bd.compile()

    def run():
        plant.calls = 0
        with contextlib.redirect_stdout(io.StringIO()):
            out = sim.run(bd, T=exp.t_end, max_step=exp.t_end, solver="RK45",
                          solver_args={"rtol": exp.rtol, "atol": exp.atol})
        x = np.asarray(out.x)[-1]
        return x[_plant_offset(bd, plant):][0:3].copy(), plant.calls
    return run


def _plant_offset(bd, plant):
    """Index of the plant's first state in bdsim's state vector."""
    offset = 0
    for blk in bd.blocklist:
        if blk is plant:
            return offset
        offset += blk.nstates
    raise LookupError("plant block not in the diagram")
