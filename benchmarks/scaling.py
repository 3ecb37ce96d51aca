"""The scaling report: simulated duration, robots per diagram, and the generic path's
cost per block per call against bdsim and python-control."""
import contextlib
import importlib.util
import io
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy import stats

from . import impl_engine
from .impl_engine import Missing
from .timing import measure

CHAIN_T_END = 10.0        # s of x' = -x through the gain chain
CHAIN_RTOL = 1e-3
REPEATS = 5               # timed runs (median) per duration and robot count; quick mode: 1


def _calls(n_rhs, n_jac):
    return f"{n_rhs} + {n_jac} Jacobians" if n_jac else str(n_rhs)


# -- duration -----------------------------------------------------------------------------
def duration_rows(exp, factors, solvers, log, repeats=REPEATS):
    """(label, factor, t_end, wall, n_rhs) of the engine at each duration factor."""
    diagram = impl_engine.load(exp)
    rows = []
    for label, options in solvers:
        for factor in factors:
            longer = exp.scaled(factor)
            n_rhs, n_jac, solver, _ = impl_engine.count_rhs(longer, diagram, **options)  # warms up too
            _, wall, _, _ = measure(impl_engine.runner(longer, diagram, **options), repeats)
            rows.append((f"{label} ({solver})", factor, longer.t_end, wall, _calls(n_rhs, n_jac)))
            log(f"  duration x{factor:g}, {label}: {wall:.4g} s, {_calls(n_rhs, n_jac)} rhs")
    return rows


# -- robots per diagram -------------------------------------------------------------------
def robots_diagram(exp, count):
    """`count` independent copies of the experiment's diagram, as subsystems of one diagram."""
    from cosim.diagram import Diagram, Subsystem
    one = impl_engine.load(exp)
    top = Diagram(f"{count} x {one.name}")
    top.settings = one.settings
    top.add(Subsystem("r1", one))
    for i in range(2, count + 1):
        top.add(Subsystem(f"r{i}", impl_engine.load(exp)))
    return top


def robots_rows(exp, counts, solvers, reference, log, repeats=REPEATS):
    """(label, robots, states, wall, n_rhs, worst disagreement (deg)) per robot count."""
    rows = []
    for count in counts:
        diagram = robots_diagram(exp, count)
        n_states = diagram.compile(fast=False).n_states
        for label, options in solvers:
            options = dict(options, rtol=exp.rtol, atol=exp.atol)

            def run(options=options):
                return diagram.simulate(t_end=exp.t_end, **options)
            n_rhs, n_jac, solver, _ = impl_engine.count_rhs(exp, diagram, **options)  # warms up too
            _, wall, _, result = measure(run, repeats)
            worst = max(float(np.max(np.abs(np.rad2deg(result[f"r{i}/robot.qa"][-1] - reference))))
                        for i in range(1, count + 1))
            rows.append((f"{label} ({solver})", count, n_states, wall, _calls(n_rhs, n_jac), worst))
            log(f"  {count} robots, {label}: {wall:.4g} s, {_calls(n_rhs, n_jac)} rhs, "
                f"worst {worst:.2g} deg")
    return rows


# -- gain chain: cost per block per call ----------------------------------------------------
def _engine_chain(n, fast):
    from cosim_blocks.continuous import Integrator
    from cosim_blocks.math import Gain
    from cosim.diagram import Diagram
    d = Diagram(f"chain of {n} gains")
    d.add(Integrator("x", x0=1.0))
    src = "x.y"
    for i in range(1, n + 1):
        d.add(Gain(f"g{i}", k=-1.0 if i == n else 1.0))
        d.connect(src, f"g{i}.u")
        src = f"g{i}.y"
    d.connect(src, "x.u")
    d.log("x.y")
    plan = d.compile(fast=fast)

    def run():
        from cosim.simulate import simulate
        return simulate(d, t_end=CHAIN_T_END, plan=plan, solver="RK45", rtol=CHAIN_RTOL, atol=1e-9)

    def count():
        return run().info["rhs_evaluations"]
    return run, count


def _control_chain(n):
    import control
    calls = [0]

    def integ(t, x, u, params):
        calls[0] += 1
        return u

    systems = [control.nlsys(integ, lambda t, x, u, params: x, name="x", inputs=[f"s{n}"],
                             outputs=["s0"], states=1)]
    for i in range(1, n + 1):
        k = -1.0 if i == n else 1.0
        systems.append(control.nlsys(None, lambda t, x, u, params, k=k: k * u, name=f"g{i}",
                                     inputs=[f"s{i - 1}"], outputs=[f"s{i}"]))
    loop = control.interconnect(systems, inplist=[], outlist=["s0"])

    def run():
        return control.input_output_response(loop, [0.0, CHAIN_T_END], 0.0, [1.0],
                                             solve_ivp_method="RK45",
                                             solve_ivp_kwargs={"rtol": CHAIN_RTOL, "atol": 1e-9})

    def count():
        calls[0] = 0
        run()
        return calls[0]
    return run, count


def _bdsim_chain(n):
    from .impl_bdsim import _quiet_import
    bdsim, ContinuousBlock, _, _ = _quiet_import()

    class CountingIntegrator(ContinuousBlock):
        nin, nout = 1, 1

        def __init__(self, **kw):
            super().__init__(nstates=1, x0=np.array([1.0]), **kw)
            self.calls = 0

        def output(self, t, u, x):
            return [x[0]]

        def deriv(self, t, u, x):
            self.calls += 1
            return np.array([u[0]])

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        sim = bdsim.BDSim(animation=False, graphics=False, progress=False, verbose=False)
    bd = sim.blockdiagram()
    x = CountingIntegrator()
    bd.add_block(x)
    src = x
    for i in range(1, n + 1):
        g = bd.GAIN(-1.0 if i == n else 1.0)
        bd.connect(src, g)
        src = g
    bd.connect(src, x)
    with contextlib.redirect_stdout(io.StringIO()):
        bd.compile()

    def run():
        with contextlib.redirect_stdout(io.StringIO()):
            return sim.run(bd, T=CHAIN_T_END, max_step=CHAIN_T_END, solver="RK45",
                           solver_args={"rtol": CHAIN_RTOL, "atol": 1e-9})

    def count():
        x.calls = 0
        run()
        return x.calls
    return run, count


def chain_tools():
    """The tools of the chain comparison."""
    tools = [("engine generic (fast=False)", lambda n: _engine_chain(n, False)),
             ("engine fused (fast=True)", lambda n: _engine_chain(n, True)),
             ("python-control", _control_chain)]
    if importlib.util.find_spec("bdsim") is not None:
        tools.append(("bdsim", _bdsim_chain))
    return tools


CHAIN_BUDGET_S = 10.0     # a tool whose run takes longer stops growing its chain there


def chain_rows(sizes, repeats, log):
    """(tool, {n: us per call}, us per block per call) from a fit of call cost against n.

    A tool whose run at some n takes longer than CHAIN_BUDGET_S skips the larger chains."""
    rows = []
    for name, make in chain_tools():
        per_call = {}
        for n in sizes:
            run, count = make(n)
            _, wall, _, _ = measure(run, repeats, compiles=name.startswith("engine"))
            calls = count()
            per_call[n] = 1e6 * wall / calls
            if wall > CHAIN_BUDGET_S:
                break
        fit = stats.linregress(list(per_call), list(per_call.values())) if len(per_call) > 1 else None
        slope = fit.slope if fit is not None else float("nan")
        rows.append((name, per_call, slope))
        log(f"  chain, {name}: " + ", ".join(f"N={n}: {c:.3g} us/call" for n, c in per_call.items())
            + f"; {slope:.3g} us per block per call")
    return rows


# -- loading: a chain of N Gain blocks in one file -------------------------------------------
LOAD_BUDGET_S = 120.0     # a file whose load, check and plan take longer ends the series


def chain_file(n, path):
    """A diagram file: an Integrator fed back through a chain of n Gain blocks."""
    lines = ['name = "chain"', "connections = [", '  "x.y -> g1.u",']
    lines += [f'  "g{i}.y -> g{i + 1}.u",' for i in range(1, n)]
    lines += [f'  "g{n}.y -> x.u",', "]", 'log = ["x.y"]', "", "[blocks.x]",
              'type = "Integrator"', "x0 = 1.0"]
    for i in range(1, n + 1):
        lines += [f"[blocks.g{i}]", 'type = "Gain"', f"k = {-1.0 if i == n else 1.0}"]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return os.path.getsize(path)


def load_rows(sizes, log):
    """(blocks, file MB, load s, check s, plan s, peak MB) per chain length, each in a fresh
    process (`load_probe`)."""
    rows = []
    probe = os.path.join(os.path.dirname(os.path.abspath(__file__)), "load_probe.py")
    with tempfile.TemporaryDirectory(prefix="cosim-load-") as tmp:
        for n in sizes:
            path = os.path.join(tmp, f"chain{n}.toml")
            size = chain_file(n, path)
            proc = subprocess.run([sys.executable, probe, path], capture_output=True, text=True,
                                  cwd=impl_engine.ROOT)
            if proc.returncode != 0:
                raise RuntimeError(f"load probe failed at n = {n}: {proc.stderr.strip()[-300:]}")
            data = json.loads(proc.stdout.strip().splitlines()[-1])
            rows.append((n + 1, size / 1e6, data["load"], data["check"], data["plan"],
                         data["fused plan"], data["peak_mb"]))
            log(f"  load {n + 1} blocks: {data}")
            if data["load"] + data["check"] + data["plan"] + data["fused plan"] > LOAD_BUDGET_S:
                break
    return rows


def scaling_report(table_rows, experiments_, quick, log):
    """The three scaling sections as (title, header, rows, notes) tuples."""
    sections = []
    joint = next((e for e in experiments_ if e.name == "joint step"), None)
    best = next((r for r in table_rows if r.impl == "(a) engine, best settings"
                 and r.experiment == "joint step" and r.wall is not None), None)
    solvers = [("default", {})]
    if best is not None:
        solvers.append(("best", {"solver": best.solver}))
    factors = (1, 2) if quick else (1, 10, 100)
    counts = (1, 2) if quick else (1, 4, 16)
    t0 = time.perf_counter()
    try:
        rows = duration_rows(joint, factors, solvers, log, 1 if quick else REPEATS)
        sections.append(("Time against simulated duration (engine, joint step)",
                         ["settings", "duration", "simulated (s)", "wall (s)", "rhs calls",
                          "wall per simulated s"],
                         [[lab, f"{f:g}x", f"{t:g}", f"{w:.4g}", n, f"{w / t:.3g}"]
                          for lab, f, t, w, n in rows],
                         [f"wall: the median of {1 if quick else REPEATS} runs after a warm-up"]))
    except Missing as exc:
        sections.append(("Time against simulated duration", [], [], [f"skipped: {exc}"]))
    try:
        from .baseline_numpy import reference_solution
        reference = reference_solution(joint)
        rows = robots_rows(joint, counts, solvers, reference, log, 1 if quick else REPEATS)
        sections.append(("Time against independent robots in one diagram (engine, joint step)",
                         ["settings", "robots", "states", "wall (s)", "rhs calls",
                          "wall per robot (s)", "worst agreement (deg)"],
                         [[lab, str(c), str(s), f"{w:.4g}", n, f"{w / c:.4g}", f"{a:.2g}"]
                          for lab, c, s, w, n, a in rows],
                         [f"wall: the median of {1 if quick else REPEATS} runs after a warm-up"]))
    except Missing as exc:
        sections.append(("Time against independent robots in one diagram", [], [], [f"skipped: {exc}"]))
    lengths = (100, 1000) if quick else (1000, 10000, 100000)
    rows = load_rows(lengths, log)
    per_block = [(lo + ch + fu) / n * 1e6 for n, _, lo, ch, _, fu, _ in rows]
    sections.append(("Loading, checking and planning a chain of N Gain blocks from one file",
                     ["blocks", "file (MB)", "load (s)", "check (s)", "generic plan (s)",
                      "fused plan (s)", "peak memory (MB)", "us per block (load, check, fused)"],
                     [[str(n), f"{mb:.3g}", f"{lo:.3g}", f"{ch:.3g}", f"{pl:.3g}", f"{fu:.3g}",
                       f"{pk:.0f}", f"{u:.3g}"]
                      for (n, mb, lo, ch, pl, fu, pk), u in zip(rows, per_block)],
                     ["each size in a fresh process (import not counted), warm kernel caches; "
                      "generic plan: fast=False; fused plan: the default, a program of the "
                      "blocks' compiled kernels (nothing compiles per plan); linear scaling: "
                      "constant us per block"]))
    sizes = (1, 10) if quick else (1, 10, 100, 300, 1000)
    rows = chain_rows(sizes, 1 if quick else 3, log)
    sections.append((f"Cost per block per call: x' = -x through a chain of N Gain blocks "
                     f"(RK45, rtol {CHAIN_RTOL:g}, {CHAIN_T_END:g} s)",
                     ["tool"] + [f"N={n} (us/call)" for n in sizes] + ["us per block per call"],
                     [[name] + [f"{per[n]:.3g}" if n in per else "-" for n in sizes]
                      + [f"{slope:.3g}"] for name, per, slope in rows],
                     [f"slope of a least-squares line through the measured points; '-': skipped "
                      f"after a run longer than {CHAIN_BUDGET_S:g} s"]))
    log(f"scaling report: {time.perf_counter() - t0:.1f} s")
    return sections
