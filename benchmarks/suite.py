"""The side-by-side table: every implementation on every experiment, against a tight reference."""
import dataclasses
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import traceback

import numpy as np

from . import baseline_lambdify, baseline_numpy, experiments, impl_engine
from .impl_engine import Missing
from .timing import Row, measure

HERE = os.path.dirname(os.path.abspath(__file__))
BASELINE = "(b) numpy + scipy RK45, M C G lambdified"
PLAIN = "(b') numpy + scipy RK45, M C G in plain Python"
LIMIT = "(l) hand-compiled limit: one numba loop, analytic Jacobian, LSODA"
LIMIT_PAIRS = 9               # interleaved runs of the engine and the limit at each tolerance
LIMIT_TOLERANCES = 16         # tolerances rtol (1 + k TOLERANCE_STEP) of their ratio
TOLERANCE_STEP = 1e-6
AGREEMENT_DEG = 0.01          # issue 6: agree with the tight solution to 0.01 deg
QUICK_T_END = 0.2             # s simulated per experiment in the smoke mode


def _has(module):
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:          # its parent package is missing
        return False


def _need(module, extra):
    if not _has(module):
        raise Missing(f"{module} not installed ({extra})")


def _baseline(exp):
    baseline_lambdify.lambdified()          # sympy's derivation and lambdify: setup, not timed
    return lambda: baseline_lambdify.simulate(exp)


def _plain(exp):
    return lambda: baseline_numpy.simulate(exp)


def _control(exp):
    _need("control", "pip install control")
    from . import impl_control
    return impl_control.runner(exp)


def _bdsim(exp):
    _need("bdsim", "optional extra: pip install bdsim")
    from . import impl_bdsim
    return impl_bdsim.runner(exp)


def _pathsim(exp):
    _need("pathsim", "optional extra: pip install pathsim")
    from . import impl_pathsim
    return impl_pathsim.runner(exp)


def _fmu(exp):
    for module in ("cosim.fmi.export", "cosim_fmus.robot.robot_cmodel"):
        if not _has(module):
            raise Missing(f"{module} not on this branch yet (FMU export, issue 4)")
    from . import impl_fmu
    run = impl_fmu.runner(exp)
    run.compile_time = impl_fmu.build_fmu(exp)[1]
    run.compile_note = "compile cold = FMU build with gcc"
    return run


PEERS = [(BASELINE, _baseline), (PLAIN, _plain), ("(c) python-control", _control),
         ("(d) bdsim", _bdsim), ("(d) pathsim", _pathsim), ("(e) plant FMU in fmpy", _fmu)]


def experiment_list(quick, log=lambda message: None):
    """The experiments as the diagram files define them (the defaults of `experiments` where a
    file is missing), shortened in quick mode, and notes on what was not synchronised."""
    exps, notes = [], []
    for exp in (experiments.joint_step(), experiments.line_move()):
        try:
            exp = impl_engine.experiment_of(impl_engine.load(exp), exp)
            log(f"{exp.name}: the peers simulate the experiment of "
                f"{os.path.relpath(impl_engine.diagram_path(exp), impl_engine.ROOT)}")
        except Missing as exc:
            notes.append(f"{exp.name}: peers use the suite's own experiment definition ({exc})")
        if quick:
            exp = dataclasses.replace(exp, t_end=min(exp.t_end, QUICK_T_END))
        exps.append(exp)
    return exps, notes


def _deg(a, b):
    return float(np.max(np.abs(np.rad2deg(np.asarray(a) - np.asarray(b)))))


def _row(name, exp, factory, reference, repeats, log, compiles=False):
    row = Row(name, exp.name, exp.t_end)
    try:
        run = factory(exp)
        row.first, row.wall, row.runs, (qa, n_rhs) = measure(run, repeats, compiles)
        row.n_rhs = n_rhs
        row.compile_cold = getattr(run, "compile_time", None)
        row.note = getattr(run, "compile_note", "")
        row.agreement = _deg(qa, reference)
        row.ok = row.agreement <= AGREEMENT_DEG
        if not row.ok:
            row.note += f" disagrees with the reference by {row.agreement:.3g} deg"
    except Missing as exc:
        row.note = f"skipped: {exc}"
    except Exception as exc:             # a peer that fails is reported, the suite goes on
        row.ok = False
        row.note = f"failed: {type(exc).__name__}: {exc}"
        log(traceback.format_exc())
    log(f"  {name}: {_brief(row)}")
    return row


def _brief(row):
    if row.wall is None:
        return row.note
    return f"{row.wall:.4g} s median, {row.agreement:.2g} deg from the reference {row.note}"


def _count(row, exp, diagram, **options):
    """Fill the engine row's rhs count and solver; Jacobians go to the note."""
    row.n_rhs, n_jac, row.solver, _ = impl_engine.count_rhs(exp, diagram, **options)
    if n_jac:
        row.note = (row.note + f" +{n_jac} exact Jacobians (block partials chained by the fused program)").strip()


def _engine_rows(exp, reference, repeats, quick, log):
    """(a) with the diagram's own settings and with the fastest agreeing solver.

    At least one warm run is timed even in quick mode: the first one loads the caches."""
    rows, repeats = [], max(repeats, 1)
    try:
        diagram = impl_engine.load(exp)
    except Missing as exc:
        for label in ("(a) engine, default settings", "(a) engine, best settings"):
            rows.append(Row(label, exp.name, exp.t_end, note=f"skipped: {exc}"))
            log(f"  {label}: skipped: {exc}")
        return rows
    default = _row("(a) engine, default settings", exp,
                   lambda e: impl_engine.runner(e, diagram), reference, repeats, log, True)
    if default.wall is not None:
        _count(default, exp, diagram)
    rows.append(default)
    best = None
    candidates = impl_engine.SOLVER_CANDIDATES[:1] if quick else impl_engine.SOLVER_CANDIDATES
    for solver in candidates:
        trial = _row(f"(a) engine, {solver}", exp,
                     lambda e, s=solver: impl_engine.runner(e, diagram, solver=s),
                     reference, repeats, log, True)
        trial.impl, trial.solver = "(a) engine, best settings", solver
        if trial.wall is not None and trial.ok and (best is None or trial.wall < best.wall):
            best = trial
    if best is None:
        rows.append(Row("(a) engine, best settings", exp.name, exp.t_end, ok=False,
                        note="no solver candidate ran and agreed"))
        return rows
    _count(best, exp, diagram, solver=best.solver)
    best.note = (best.note + f" fastest of {', '.join(candidates)}").strip()
    rows.append(best)
    rows.append(_limit_row(exp, diagram, default, reference, repeats, log))
    return rows


def _limit_row(exp, diagram, default, reference, repeats, log):
    """(l) the hand-compiled limit, and the engine's default run against it, interleaved in
    this process; the ratio goes into both notes.

    LSODA's step count on these experiments swings by up to 40 % (joint step 550 to 1035
    steps) under a relative change of rtol by 1e-6, for the limit and the engine alike: a
    single tolerance compares two draws of that chance. So the ratio is taken over
    LIMIT_TOLERANCES tolerances rtol (1 + k 1e-6), the same for both: the sum of the
    medians of LIMIT_PAIRS interleaved pairs at each. The ratio at rtol itself is given too."""
    from . import limit_numba
    row = _row(LIMIT, exp, limit_numba.runner, reference, repeats, log)
    if row.wall is None or default.wall is None:
        return row
    pairs, n = (LIMIT_PAIRS, LIMIT_TOLERANCES) if repeats > 1 else (1, 1)
    sums, steps, single = [0.0, 0.0], [0, 0], None
    for k in range(n):
        trial = dataclasses.replace(exp, rtol=exp.rtol * (1.0 + k * TOLERANCE_STEP))
        runs = (limit_numba.runner(trial), impl_engine.runner(trial, diagram))
        times = [[], []]
        for _ in range(pairs):
            for spent, run in zip(times, runs):
                t0 = time.perf_counter()
                run()
                spent.append(time.perf_counter() - t0)
        medians = [statistics.median(t) for t in times]
        for i in (0, 1):
            sums[i] += medians[i]
        steps[0] += runs[0].steps()
        steps[1] += impl_engine.count_rhs(trial, diagram)[3]
        if k == 0:
            single = medians[1] / medians[0]
    ratio = sums[1] / sums[0]
    row.note = (f"solver LSODA; engine default / limit = {ratio:.2f} over {n} tolerances "
                f"rtol (1 + k {TOLERANCE_STEP:g}), k < {n} (steps in all: engine {steps[1]}, limit "
                f"{steps[0]}; sums of the medians of {pairs} interleaved pairs each; target 1.2); "
                f"{single:.2f} at rtol itself")
    default.note = (default.note + f"; {ratio:.2f} x the limit (l) over {n} tolerances").strip()
    log(f"  engine / limit: {ratio:.3g} over {n} tolerances ({single:.3g} at rtol itself)")
    return row


def compile_times(exp, log):
    """(cold, warm) compile seconds of the engine in fresh processes with private caches."""
    path = impl_engine.diagram_path(exp)
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba"),
                   COSIM_CACHE=os.path.join(tmp, "cosim"),
                   PYTHONPATH=os.pathsep.join([str(impl_engine.ROOT)] + (
                       [os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
        out = []
        for label in ("cold", "warm"):
            proc = subprocess.run([sys.executable, os.path.join(HERE, "compile_probe.py"), str(path),
                                   repr(exp.t_end)], capture_output=True, text=True, env=env,
                                  cwd=impl_engine.ROOT)
            if proc.returncode != 0:
                raise RuntimeError(f"compile probe ({label}) failed: {proc.stderr.strip()[-300:]}")
            data = json.loads(proc.stdout.strip().splitlines()[-1])
            log(f"  engine {label} start: {data}")
            out.append(data["import"] + data["load"] + data["compile"])
        return tuple(out)


def cli_wall(path, repeats=3):
    """Median wall time (s) of the whole process `python -m cosim run PATH --quiet` (warm caches)."""
    times = []
    cmd = [sys.executable, "-m", "cosim", "run", str(path), "--quiet"]
    subprocess.run(cmd, capture_output=True, cwd=impl_engine.ROOT)      # warm the caches
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=impl_engine.ROOT)
        times.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()[-300:]}")
    return statistics.median(times)


def cli_cold_warm(path):
    """Wall times (s) of `python -m cosim run PATH --quiet` as a whole process, each set of
    caches private: {"cold": empty caches, "precompile": `cosim precompile` into other empty
    caches, "after precompile": the first run then, "warm": a run with every cache filled}."""
    cmd = [sys.executable, "-m", "cosim", "run", str(path), "--quiet"]

    def timed(args, env):
        t0 = time.perf_counter()
        proc = subprocess.run(args, capture_output=True, text=True, cwd=impl_engine.ROOT, env=env)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(args)} failed: {proc.stderr.strip()[-300:]}")
        return time.perf_counter() - t0
    out = {}
    with tempfile.TemporaryDirectory(prefix="cosim-cli-") as tmp:
        env = dict(os.environ, COSIM_CACHE=os.path.join(tmp, "cold"))
        env.pop("NUMBA_CACHE_DIR", None)
        out["cold"] = timed(cmd, env)
        out["warm"] = timed(cmd, env)
        env["COSIM_CACHE"] = os.path.join(tmp, "precompiled")
        out["precompile"] = timed([sys.executable, "-m", "cosim", "precompile"], env)
        out["after precompile"] = timed(cmd, env)
    return out


def run_table(quick, repeats, log):
    """All rows of the main table, the notes, and the experiments run."""
    exps, notes = experiment_list(quick, log)
    rows = []
    for exp in exps:
        log(f"{exp.name}, {exp.t_end:g} s: reference solution (Radau, rtol 1e-8)")
        reference = baseline_numpy.reference_solution(exp)
        engine = _engine_rows(exp, reference, repeats, quick, log)
        if not quick:
            for row in engine:
                if row.wall is not None:
                    try:
                        row.compile_cold, row.compile_warm = compile_times(exp, log)
                    except Exception as exc:
                        row.note += f" compile probe failed: {exc}"
                    break
        rows += engine
        for name, factory in PEERS:
            rows.append(_row(name, exp, factory, reference, repeats, log))
    return rows, notes, exps
