"""(c) The closed loop in python-control: three nlsys blocks, interconnect, input_output_response.

The reference qa_ref enters as the interconnected system's external input on the time
grid of its breakpoints (python-control interpolates inputs linearly between them).
"""
import numpy as np

from .loop_numpy import LoopBlocks


def _names(stem):
    return [f"{stem}[{i}]" for i in range(3)]


def build(exp):
    """The interconnected closed loop and a counter of plant right-hand-side calls."""
    import control
    b = LoopBlocks(exp)
    calls = [0]

    def refgen_upd(t, w, u, params):
        return b.refgen_der(w, u)

    def refgen_out(t, w, u, params):
        return b.refgen_out(w, u)[0]

    def ctrl_upd(t, c, u, params):
        return b.controller_der(c, u[0:3], u[3:6], u[6:9])

    def ctrl_out(t, c, u, params):
        return b.controller_out(c, u[0:3], u[3:6], u[6:9])

    def plant_upd(t, x, u, params):
        calls[0] += 1
        return b.plant_der(x, u)

    def plant_out(t, x, u, params):
        return np.concatenate([x[0:3], x[6:9]])

    refgen = control.nlsys(refgen_upd, refgen_out, name="refgen", inputs=_names("qa_ref"),
                           outputs=_names("qm_ref"), states=9)
    ctrl = control.nlsys(ctrl_upd, ctrl_out, name="controller",
                         inputs=_names("qm_ref") + _names("qm") + _names("qa_ref"),
                         outputs=_names("tau"), states=6)
    plant = control.nlsys(plant_upd, plant_out, name="robot", inputs=_names("tau"),
                          outputs=_names("qa") + _names("qm"), states=12)
    loop = control.interconnect([refgen, ctrl, plant], inplist=_names("qa_ref"),
                                outlist=_names("qa"), name="loop")
    x0 = np.concatenate([b.w0(), b.c0(), b.x0()])
    return loop, x0, calls


def _grid(exp):
    times = [0.0] + [t for t in exp.reference.breakpoints if 0.0 < t < exp.t_end] + [exp.t_end]
    return np.array(times), np.array([exp.reference(t) for t in times]).T


def runner(exp):
    """A callable that simulates once and returns (final qa (rad), rhs evaluations)."""
    import control
    loop, x0, calls = build(exp)
    T, U = _grid(exp)

    def run():
        calls[0] = 0
        resp = control.input_output_response(
            loop, T, U, x0, solve_ivp_method="RK45",
            solve_ivp_kwargs={"rtol": exp.rtol, "atol": exp.atol})
        return np.asarray(resp.outputs)[:, -1].copy(), calls[0]
    return run
