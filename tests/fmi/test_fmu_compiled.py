"""Model-Exchange FMUs called from the fused program (cosim/fmi/kernel.py) against the fmpy
path on the same FMUs, row by row (FMI 2 and 3, with state, time and step events); the
path each run took; the Jacobian from the FMU's directional derivatives against
differences; a call failing inside compiled code quoting the FMU's message."""
import shutil

import numpy as np
import pytest

from cosim import kernels
from cosim import program as pg
from cosim.diagram import Diagram
from cosim.errors import SimulationError
from cosim.fmi import kernel as fmikernel
from cosim.fmi.block import FMU
from cosim.plan import Plan
from cosim_blocks.continuous import Integrator
from cosim_blocks.sources import Step
from tests.fmi.cfmu import Var, build
from tests.fmi.test_import_me_events import ball_fmus  # noqa: F401 (a fixture)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

# -- a pendulum with an input and a nonlinear output; directional derivatives in C -------
PENDULUM_C = r"""
#include <math.h>
#define NX 2
#define NZ 0
#define M_DER_FAILS
enum { X = 0, DX = 2, U = 4, Y = 5, K = 6, LIMIT = 7 };
static void m_start(M *m) { m->r[K] = 2.0; m->r[U] = 0.0; m->r[LIMIT] = 1e9; }
static void m_init(M *m) { m->x[0] = 1.0; m->x[1] = 0.0; }
static void m_eval(M *m) {
    const double *x = m->x;
    m->r[X] = x[0]; m->r[X + 1] = x[1];
    m->r[DX] = x[1];
    m->r[DX + 1] = -m->r[K] * sin(x[0]) - 0.3 * x[1] + m->r[U];
    m->r[Y] = x[0] * x[1] + m->r[U] * m->r[U];
}
static void m_der(M *m, double *dx) { m_eval(m); dx[0] = m->r[DX]; dx[1] = m->r[DX + 1]; }
static int m_der_fails(M *m) {
    if (m->x[0] <= m->r[LIMIT]) return 0;
    mlog(m, 3, "angle above its limit");
    return 1;
}
static void m_ind(M *m, double *z) {}
static void m_event(M *m) { m->next_defined = 0; }
static void m_step(M *m, double t, double h) { m->time = t + h; }
static int m_size(unsigned vr) { return 1; }
static int m_discrete_input(unsigned vr) { return 0; }
static double partial(M *m, unsigned of, unsigned wrt) {       /* d(of)/d(wrt) */
    const double *x = m->x;
    if (of == DX) return wrt == X + 1 ? 1.0 : 0.0;
    if (of == DX + 1) return wrt == X ? -m->r[K] * cos(x[0]) : wrt == X + 1 ? -0.3 : wrt == U;
    if (of == Y) return wrt == X ? x[1] : wrt == X + 1 ? x[0] : wrt == U ? 2.0 * m->r[U] : 0.0;
    return 0.0;
}
static void directional(M *m, const unsigned *of, size_t n_of, const unsigned *wrt, size_t n_wrt,
                        const double *seed, double *out) {
    for (size_t i = 0; i < n_of; i++) {
        out[i] = 0.0;
        for (size_t j = 0; j < n_wrt; j++) out[i] += partial(m, of[i], wrt[j]) * seed[j];
    }
}
#ifdef fmi2Version
#ifdef M_DIRECTIONAL
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference of[], size_t n_of,
    const fmi2ValueReference wrt[], size_t n_wrt, const fmi2Real seed[], fmi2Real out[]) {
    directional(c, of, n_of, wrt, n_wrt, seed, out); return fmi2OK;
}
#endif
#else
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference of[], size_t n_of,
    const fmi3ValueReference wrt[], size_t n_wrt, const fmi3Float64 seed[], size_t n_seed,
    fmi3Float64 out[], size_t n_out) {
#ifdef M_DIRECTIONAL
    directional(c, of, n_of, wrt, n_wrt, seed, out); return fmi3OK;
#else
    return fmi3Error;
#endif
}
#endif
"""

PENDULUM_VARS = [Var("x", "Float64", 0, "local", "continuous"),
                 Var("v", "Float64", 1, "local", "continuous"),
                 Var("der(x)", "Float64", 2, "local", "continuous", derivative=0),
                 Var("der(v)", "Float64", 3, "local", "continuous", derivative=1),
                 Var("u", "Float64", 4, "input", "continuous", 0.0),
                 Var("y", "Float64", 5, "output", "continuous"),
                 Var("k", "Float64", 6, "parameter", "fixed", 2.0),
                 Var("limit", "Float64", 7, "parameter", "fixed", 1e9)]


@pytest.fixture(scope="module")
def pendulums(tmp_path_factory):
    """{(fmi, directional): path} of the pendulum FMU."""
    out = tmp_path_factory.mktemp("pendulum")
    return {(fmi, directional): build(out, f"Pendulum{fmi}{'D' if directional else ''}", fmi,
                                      ("#define M_DIRECTIONAL\n" if directional else "")
                                      + PENDULUM_C, PENDULUM_VARS,
                                      directional=directional)
            for fmi in (2, 3) for directional in (False, True)}


def _loop(path, **params):
    """The pendulum with its output integrated and fed back: u = integral of y."""
    d = Diagram("pendulum loop")
    d.add(FMU("p", path=path, **params))
    d.add(Integrator("integ", x0=0.2))
    d.connect("p.y", "integ.u")
    d.connect("integ.y", "p.u")
    return d


def _initialized(d):
    """The plan of d with its FMU instantiated and in continuous-time mode."""
    plan = Plan(d)
    fmu = d.blocks["p"]
    fmu.call_path(plan.fused is not None)
    fmu.initialize(0.0)
    fmu.leave_initialization(0.0, [np.array([0.2])])
    return plan, fmu


def _differences(plan, t, x, h=1e-6):
    J = np.empty((x.size, x.size))
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        J[:, j] = (plan.rhs(t, x + e) - plan.rhs(t, x - e)) / (2 * h)
    return J


@pytest.mark.parametrize("fmi", (2, 3))
def test_directional_derivatives_give_the_jacobian(pendulums, fmi):
    """The FMU's columns of the chained Jacobian come from its directional derivatives (a
    JAC row of the program), else from differences of the FMU alone (a DIFF row); both
    equal central differences of the whole right-hand side."""
    for directional in (True, False):
        d = _loop(pendulums[(fmi, directional)], interface="me")
        plan, fmu = _initialized(d)
        try:
            rows = {(int(op), int(entry)) for op, entry in plan.fused.prog[1:, :2]}
            jac = (pg.JAC, kernels.address(fmikernel.me_jacobian, matrix=True))
            diff = (pg.DIFF, kernels.address(fmikernel.me_output))
            assert (jac in rows, diff in rows) == (directional, not directional)
            for t, x in ((0.0, [1.0, 0.0, 0.2]), (0.3, [0.4, -1.2, 0.7]), (1.1, [-2.0, 0.5, -0.3])):
                x = np.array(x)
                J = plan.jacobian(t, x)
                np.testing.assert_allclose(J, _differences(plan, t, x), rtol=1e-6, atol=1e-7)
                assert J[1, 0] == pytest.approx(-2.0 * np.cos(x[0]), rel=1e-6 if directional else 1e-5)
        finally:
            fmu.finalize()


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_loop_with_directional_derivatives_matches_the_fmpy_path(pendulums, fmi):
    """An implicit solver on the exact Jacobian, on the differenced one, and the fmpy path."""
    runs = {}
    for key, path, compiled in (("directional", pendulums[(fmi, True)], True),
                                ("differences", pendulums[(fmi, False)], True),
                                ("fmpy", pendulums[(fmi, False)], False)):
        r = _loop(path, compiled=compiled, interface="me").simulate(t_end=3.0, solver="BDF", rtol=1e-10,
                                                    atol=1e-12, output_interval=0.05)
        runs[key] = r
    assert runs["directional"].info["fmu_calls"] == {"p": "compiled"}
    assert runs["directional"].info["jacobian"].startswith("exact")
    for key in ("differences", "fmpy"):
        np.testing.assert_allclose(runs[key].data, runs["directional"].data, rtol=1e-6, atol=1e-9)


def _ball(path, compiled, **start):
    d = Diagram("ball")
    d.add(FMU("ball", path=path, compiled=compiled, start=start))
    return d


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_compiled_path_matches_the_fmpy_path_row_by_row(ball_fmus, fmi):  # noqa: F811
    """State events (the bounces), a time event (the kick), step events (every 5th
    completedIntegratorStep) and an output grid: the same rows, the same values."""
    runs = [_ball(ball_fmus[fmi], compiled, step_event_every=5).simulate(
        t_end=2.5, solver="RK45", rtol=1e-9, atol=1e-12, max_step=0.01) for compiled in (True, False)]
    fast, slow = runs
    assert fast.info["fmu_calls"] == {"ball": "compiled"}
    assert slow.info["fmu_calls"] == {"ball": "fmpy (parameter compiled = false)"}
    assert fast.columns == slow.columns and fast.time.size == slow.time.size
    np.testing.assert_allclose(fast.time, slow.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.data, slow.data, rtol=1e-6, atol=1e-9)
    assert fast["ball.bounces"][-1] >= 3 and fast["ball.events"][-1] > fast["ball.bounces"][-1] + 1


def test_the_run_says_which_path_each_fmu_took(pendulums):
    path = pendulums[(2, False)]
    assert _loop(path, interface="me").simulate(t_end=0.1).info["fmu_calls"] == {"p": "compiled"}
    d = _loop(path, interface="me")
    d.settings.fast = False
    assert d.simulate(t_end=0.1).info["fmu_calls"] == {"p": "fmpy (the plan is not fused)"}
    cs = FMU("p", path=path, interface="cs", step=0.01)
    assert cs.call_path(False) == "compiled"        # a CS step is compiled in any plan
    cs = FMU("p", path=path, interface="cs", step=0.01, compiled=False)
    assert cs.call_path(True) == "fmpy (parameter compiled = false)"


def test_a_call_failing_in_compiled_code_quotes_the_fmus_message(pendulums):
    """getDerivatives fails once the angle passes its limit: the run ends with the FMU's
    message, as on the fmpy path, and keeps the rows computed before."""
    messages = {}
    for compiled in (True, False):
        d = Diagram("swing")
        d.add(FMU("p", path=pendulums[(2, False)], compiled=compiled, interface="me",
                  start={"limit": 1.2}))
        d.add(Step("push", step_time=0.0, initial=0.0, final=3.0))
        d.connect("push.y", "p.u")
        with pytest.raises(SimulationError) as failed:
            d.simulate(t_end=5.0, output_interval=0.01)
        messages[compiled] = str(failed.value)
        assert failed.value.partial.time.size > 10
        assert "block 'p'" in messages[compiled]
        assert "getDerivatives failed with status error: angle above its limit" in messages[compiled]


def test_an_fmu_that_can_have_no_event_integrates_as_its_native_block(tmp_path):
    """An exported FMU (FMI 2 completedIntegratorStepNotNeeded, no event indicator, no time
    event) takes no step hook and no time-event indicator: LSODA integrates whole segments
    (info counts 'steps') as on the native diagram, with the same rows."""
    from cosim.fmi.export import export_blocks
    from cosim_blocks.math import Gain
    native = Diagram("lag")
    native.add(Step("u", step_time=0.0, initial=0.0, final=1.0))
    native.add(Integrator("integ", x0=0.5))
    native.add(Gain("k", k=-3.0))
    native.connect("u.y", "integ.u")
    native.connect("integ.y", "k.u")
    path = export_blocks(native, ["integ"], tmp_path / "integ.fmu", fmi="2", interface="me")
    swapped = Diagram("lag")
    swapped.add(Step("u", step_time=0.0, initial=0.0, final=1.0))
    fmu = swapped.add(FMU("integ", path=str(path)))
    assert fmu.wants_step_completed is False and fmu.n_zero_crossings == 0
    swapped.connect("u.y", f"integ.{fmu.inputs[0].name}")
    options = dict(t_end=2.0, solver="LSODA", rtol=1e-9, atol=1e-12, output_interval=0.1)
    a, b = native.simulate(**options), swapped.simulate(**options)
    assert "steps" in a.info and "steps" in b.info
    np.testing.assert_allclose(b[f"integ.{fmu.outputs[0].name}"], a["integ.y"], rtol=1e-6)
