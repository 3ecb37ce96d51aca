"""(d) The closed loop in pathsim: ODE blocks for the states, Function blocks for the algebra.

pathsim wires scalar ports: the reference source drives 3 ports, the reference generator
(an ODE whose outputs are its 9 states) is read through a Function giving qm_ref, the
controller is an ODE of its 6 states plus a Function for the limited torque, the plant an
ODE of 12 states. Solver RKDP54 (Dormand-Prince 5(4), as scipy's RK45) at the experiment's
tolerances.
"""
import numpy as np

from .loop_numpy import LoopBlocks


def runner(exp):
    """A callable that simulates once and returns (final qa (rad), rhs evaluations)."""
    from pathsim import Connection, Simulation
    from pathsim.blocks import ODE, Function, Source
    from pathsim.solvers import RKDP54
    b = LoopBlocks(exp)
    calls = [0]

    def plant_rhs(x, u, t):
        calls[0] += 1
        return b.plant_der(x, u[0:3])

    sources = [Source(lambda t, j=j: exp.reference(t)[j]) for j in range(3)]
    refgen = ODE(lambda w, u, t: b.refgen_der(w, u[0:3]), b.w0())
    qm_ref = Function(lambda *w: tuple(np.asarray(w) / b.n))
    ctrl_states = ODE(lambda c, u, t: b.controller_der(c, u[0:3], u[3:6], u[6:9]), b.c0())
    ctrl_tau = Function(lambda *u: tuple(b.controller_out(np.asarray(u[0:6]), np.asarray(u[6:9]),
                                                          np.asarray(u[9:12]), np.asarray(u[12:15]))))
    plant = ODE(plant_rhs, b.x0())
    conns = []
    for j, src in enumerate(sources):
        conns += [Connection(src, refgen[j], ctrl_states[6 + j], ctrl_tau[12 + j])]
    conns += [Connection(refgen[6 + j], qm_ref[j]) for j in range(3)]
    conns += [Connection(qm_ref[j], ctrl_states[j], ctrl_tau[6 + j]) for j in range(3)]
    conns += [Connection(plant[6 + j], ctrl_states[3 + j], ctrl_tau[9 + j]) for j in range(3)]
    conns += [Connection(ctrl_states[j], ctrl_tau[j]) for j in range(6)]
    conns += [Connection(ctrl_tau[j], plant[j]) for j in range(3)]
    blocks = sources + [refgen, qm_ref, ctrl_states, ctrl_tau, plant]
    sim = Simulation(blocks, conns, dt=1e-4, Solver=RKDP54, log=False,
                     tolerance_lte_rel=exp.rtol, tolerance_lte_abs=exp.atol)

    def run():
        calls[0] = 0
        sim.reset()
        sim.run(exp.t_end)
        return np.asarray(plant.engine.get())[0:3].copy(), calls[0]
    return run
