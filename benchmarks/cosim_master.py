"""Co-Simulation coupling: accuracy against wall time per scheme and communication step.

On the robot swapped for its Co-Simulation FMU (joint step, line move; error = max |qa|
against the native block at rtol 1e-6), on Figure 30's SSP archive (controller, robot and
kinematics, all Co-Simulation FMUs; against the native diagram) and on the two-mass
oscillator (two CS FMUs coupled force/displacement, tests/fmi/two_mass.py; error = max |x1|
against the exact solution),
with fmpy's own Co-Simulation loop (fmpy.ssp.simulate_ssp: Jacobi, hold) and libcosim
(libcosimpy, its fixed-step algorithm) running the same two FMUs at the same step.  The
robot's controller is a native block, which neither can run: they have no robot rows.

`python -m benchmarks.cosim_master [--quick]` prints the section alone.
"""
import math
import os
import sys
import tempfile
import time
import zipfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TIGHT = {"rtol": 1e-6, "atol": 1e-9}
NEWTON = {"scheme": "implicit", "iteration": "newton"}
SCHEMES = [("hold (no coupling set)", None),
           ("explicit, Gauss-Seidel, linear", {"scheme": "explicit", "order": "gauss-seidel",
                                               "extrapolation": "linear"}),
           ("implicit, fixed-point", {"scheme": "implicit"}),
           ("implicit, Newton", NEWTON)]
STEP_CONTROL = ("implicit, Newton, step control (rtol 1e-4)",
                NEWTON | {"step_control": True, "extrapolation": "linear"})
HEADER = ["experiment", "scheme", "step (ms)", "error", "wall (s)", "x hold", "macro steps",
          "rejected", "iterations", "rollbacks", "compiled passes"]
REPEATS = 3             # the robot's rounds in turns (benchmarks.timing.in_turns)


def _row(experiment, scheme, step, err, wall, info, x_hold=None):
    cells = [info.get(k, "-") for k in ("macro_steps", "rejected_steps", "coupling_iterations",
                                        "rollbacks")]
    cells.append(info["passes"]["compiled"] if "passes" in info else "-")
    return [experiment, scheme, f"{step * 1e3:g}", "diverged" if not math.isfinite(err) or err > 1e3
            else f"{err:.2e}", f"{wall:.3g}", "-" if x_hold is None else f"{x_hold:.2f}"] + [
        str(c) for c in cells]


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


# -- the robot ------------------------------------------------------------------------------
def robot_rows(quick, log, out_dir):
    """Each case's runs timed warm, in turns (REPEATS rounds), x hold: against the hold at the
    same communication step."""
    import cosim
    from cosim.fmi.export import block_c_model, export_fmu

    from .timing import in_turns
    diagrams = os.path.join(ROOT, "diagrams")
    base = cosim.load(os.path.join(diagrams, "joint_step_ff.toml"))
    fmu = str(export_fmu(block_c_model(base.blocks["robot"], "robot"), os.path.join(out_dir, "robot.fmu")))
    rows = []
    cases = [("joint step", "joint_step_ff.toml", "joint_step_ff_fmu.toml", 0.1 if quick else None),
             ("line move", "trajectory_ab.toml", "trajectory_ab_fmu.toml", 0.6 if quick else None)]
    steps = (1e-3,) if quick else (1e-3, 5e-3)
    schemes = SCHEMES[::3] if quick else SCHEMES
    for name, native_file, fmu_file, t_end in cases:
        ref = cosim.load(os.path.join(diagrams, native_file)).simulate(t_end=t_end, **TIGHT)
        runs = [(label, c, h, TIGHT) for h in steps for label, c in schemes]
        runs.append((STEP_CONTROL[0], STEP_CONTROL[1], 1e-3, {"rtol": 1e-4, "atol": 1e-9}))
        calls = []
        for label, coupling, h, tol in runs:
            d = cosim.load(os.path.join(diagrams, fmu_file),
                           {"robot.path": fmu, "robot.interface": "cs", "robot.step": h})
            options = dict(tol, solver="LSODA") if t_end else dict(tol)
            calls.append(lambda d=d, c=coupling, o=options: d.simulate(t_end=t_end, coupling=c,
                                                                       **o))
        walls, outs = in_turns(calls, REPEATS)
        hold = {h: wall for (_, c, h, _), wall in zip(runs, walls) if c is None}
        for (label, coupling, h, tol), wall, r in zip(runs, walls, outs):
            err = float(np.max(np.abs(r["robot.qa"] - ref["robot.qa"])))
            log(f"  master: {name}, {label}, {h * 1e3:g} ms: {err:.2e} rad, {wall:.3f} s "
                f"({wall / hold[h]:.2f} x hold)")
            rows.append(_row(name, label, h, err, wall, r.info, wall / hold[h]))
    return rows


# -- Figure 30's SSP archive ---------------------------------------------------------------
NODES = {"outputs": "nodes"}
ARCHIVE_SCHEMES = [SCHEMES[0], SCHEMES[1],
                   ("explicit, Gauss-Seidel, linear, outputs at the nodes", SCHEMES[1][1] | NODES),
                   SCHEMES[3], ("implicit, Newton, outputs at the nodes", NEWTON | NODES)]


def archive_rows(quick, log, out_dir):
    """The joint step's first 0.5 s as an SSP archive of three CS FMUs (tests/ssp/test_groups.py:
    planner, reference generator and controller as 'ctrl', the robot, the kinematics) at 1 ms;
    error = max over the joints of max |qa - native qa| on the 1 ms grid (rows interpolated there)."""
    import cosim
    from cosim.ssp.exporter import export_ssp
    diagram = cosim.load(os.path.join(ROOT, "diagrams", "joint_step_ff.toml"))
    diagram.settings.t_end = 0.5
    archive = str(export_ssp(diagram, os.path.join(out_dir, "ff.ssp"),
                             {"ctrl": ["planner", "refgen", "controller"]}))
    options = {"rtol": 1e-6, "atol": 1e-8, "output_interval": 1e-3}
    native = diagram.simulate(**options)
    rows = []
    runs = [(label, coupling, options) for label, coupling in
            (ARCHIVE_SCHEMES[2::2] if quick else ARCHIVE_SCHEMES)]
    if not quick:                     # step control from 1 ms at rtol 1e-4
        runs.append((ARCHIVE_SCHEMES[2][0] + ", step control (rtol 1e-4)",
                     ARCHIVE_SCHEMES[2][1] | {"step_control": True}, options | {"rtol": 1e-4}))
    for label, coupling, tol in runs:
        r, wall = _timed(lambda: cosim.load(archive).simulate(coupling=coupling, **tol))
        errs = [float(np.max(np.abs(np.interp(native.time, r.time, r[f"robot.qa[{j}]"])
                                    - native[f"robot.qa[{j}]"]))) for j in (1, 2, 3)]
        log(f"  master: archive, {label}: {' / '.join(f'{e:.2e}' for e in errs)} rad, {wall:.2f} s")
        rows.append(_row("Figure 30 archive (3 CS FMUs)", label, 1e-3, max(errs), wall, r.info))
    return rows


# -- the two-mass oscillator ----------------------------------------------------------------
def oscillator_rows(quick, log, out_dir):
    sys.path.insert(0, ROOT)
    from tests.fmi import two_mass
    paths = two_mass.build(out_dir)
    t_end = 0.5 if quick else 5.0
    steps = (5e-3,) if quick else (1e-3, 5e-3, 1e-2)
    schemes = SCHEMES[::3] if quick else SCHEMES
    rows = []
    name = "two-mass oscillator"
    runs = [(label, c, h, TIGHT) for h in steps for label, c in schemes + [ARCHIVE_SCHEMES[4]]]
    if not quick:
        runs.append((STEP_CONTROL[0], STEP_CONTROL[1] | {"extrapolation": "quadratic"}, 1e-2,
                     {"rtol": 1e-4, "atol": 1e-7}))
    for label, coupling, h, tol in runs:
        d = two_mass.diagram(paths, h)
        try:
            r, wall = _timed(lambda: d.simulate(t_end=t_end, coupling=coupling, **tol))
            err, info = float(np.max(np.abs(r["mass1.x1"] - two_mass.reference(r.time)))), r.info
        except Exception as exc:          # an explicit run that blew up past the float range
            log(f"  master: {name}, {label}: {exc}")
            err, wall, info = math.inf, math.nan, {}
        log(f"  master: {name}, {label}, {h * 1e3:g} ms: {err:.2e} m, {wall:.2f} s")
        rows.append(_row(name, label, h, err, wall, info))
    notes = []
    for label, fn in (("fmpy simulate_ssp (Jacobi, hold)", _fmpy_ssp),
                      ("libcosim fixed-step", _libcosim)):
        for h in steps:
            try:
                (t, x1), wall = _timed(lambda: fn(paths, h, t_end, out_dir))
                err = float(np.max(np.abs(x1 - two_mass.reference(t))))
                log(f"  master: {name}, {label}, {h * 1e3:g} ms: {err:.2e} m, {wall:.2f} s")
                rows.append(_row(name, label, h, err, wall, {"macro_steps": len(t)}))
            except ImportError as exc:
                notes.append(f"{label}: skipped: {exc}")
                break
    return rows, notes


def _fmpy_ssp(paths, h, t_end, out_dir):
    """fmpy's own master loop over an SSP of the two FMUs; x1 at the end of each step."""
    from fmpy.ssp.simulation import simulate_ssp
    ssp = os.path.join(out_dir, "two_mass.ssp")
    if not os.path.exists(ssp):
        with zipfile.ZipFile(ssp, "w") as z:
            z.writestr("SystemStructure.ssd", SSD)
            for name, path in paths.items():
                z.write(path, f"resources/{name}.fmu")
    rows = simulate_ssp(ssp, stop_time=t_end, step_size=h)
    return rows["time"] + h, rows["mass1.x1"]


def _libcosim(paths, h, t_end, out_dir):
    """libcosim's fixed-step master; its FMI Library prints to fd 1: sent to stderr here, so
    that stdout stays the report."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        return _libcosim_run(paths, h, t_end)
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _libcosim_run(paths, h, t_end):
    import fmpy
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.WARNING)
    vr = {name: {v.name: v.valueReference for v in fmpy.read_model_description(p).modelVariables}
          for name, p in paths.items()}
    step_ns = int(round(h * 1e9))
    execution = CosimExecution.from_step_size(step_size=step_ns)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    s1 = execution.add_local_slave(CosimLocalSlave(fmu_path=paths["mass1"], instance_name="mass1"))
    s2 = execution.add_local_slave(CosimLocalSlave(fmu_path=paths["mass2"], instance_name="mass2"))
    execution.connect_real_variables(s2, vr["mass2"]["F"], s1, vr["mass1"]["F"])
    execution.connect_real_variables(s1, vr["mass1"]["x1"], s2, vr["mass2"]["x1"])
    execution.connect_real_variables(s1, vr["mass1"]["v1"], s2, vr["mass2"]["v1"])
    n = int(round(t_end / h))
    t, x1 = np.arange(1, n + 1) * h, np.empty(n)
    for k in range(n):
        execution.step()
        x1[k] = observer.last_real_values(s1, [vr["mass1"]["x1"]])[0]
    return t, x1


SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="two_mass">
  <ssd:System name="root">
    <ssd:Elements>
      <ssd:Component name="mass1" source="resources/mass1.fmu" type="application/x-fmu-sharedlibrary">
        <ssd:Connectors>
          <ssd:Connector name="F" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="x1" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="v1" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="mass2" source="resources/mass2.fmu" type="application/x-fmu-sharedlibrary">
        <ssd:Connectors>
          <ssd:Connector name="x1" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="v1" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="F" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="mass2" startConnector="F" endElement="mass1" endConnector="F"/>
      <ssd:Connection startElement="mass1" startConnector="x1" endElement="mass2" endConnector="x1"/>
      <ssd:Connection startElement="mass1" startConnector="v1" endElement="mass2" endConnector="v1"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def master_report(quick, log):
    """The section as (title, header, rows, notes) tuples for benchmarks.report.document."""
    title = "Co-Simulation coupling: accuracy against wall time"
    notes = ["error: robot max |qa - native qa| (rad) at rtol 1e-6 (step control: rtol 1e-4), "
             "the archive's the largest over the three joints; "
             "oscillator max |x1 - exact| (m), amplitude 0.1 m; 'diverged' above 1e3",
             "iterations = passes over the macro step (native part integrated, every FMU "
             "stepped); rollbacks = passes repeated from the saved state; compiled passes = "
             "those run as one compiled call (cosim.fmi.passes: every FMU compiled, the "
             "native part compiled between the nodes, Gauss-Seidel, outputs at the ends, no "
             "native event inside the step), the others Python's",
             "between the nodes: auto's method, as the hold's (result.info['between_nodes']): "
             "ROS34PW2 on the robot's full runs (the reference generator's mode -1e4 1/s, its "
             "Jacobian kept across nodes and passes), LSODA in the quick mode (short runs)",
             "implicit Newton starts each step from the outputs extrapolated quadratically: "
             "most steps converge in their first pass",
             f"robot rows: wall = the median of {REPEATS} warm runs timed in turns with the "
             "case's other runs (benchmarks.timing.in_turns), x hold = against the hold at the "
             "same step; the archive's and the oscillator's: one cold run"]
    if quick:
        notes.append("quick mode: short runs, the first and last scheme only")
    with tempfile.TemporaryDirectory(prefix="cosim_master_") as out_dir:
        rows = []
        try:
            rows += robot_rows(quick, log, out_dir)
            rows += archive_rows(quick, log, out_dir)
            osc, extra = oscillator_rows(quick, log, out_dir)
            rows += osc
            notes += extra
        except FileNotFoundError as exc:          # no gcc: nothing to build the FMUs with
            return [(title, [], [], [f"skipped: {exc}"])]
    return [(title, HEADER, rows, notes)]


def main(argv=None):
    from .report import table
    quick = "--quick" in (argv if argv is not None else sys.argv[1:])
    for title, header, rows, notes in master_report(quick, lambda m: print(m, file=sys.stderr)):
        print(f"## {title}\n")
        print("\n".join(table(header, rows)) + "\n" if rows else "")
        print("\n".join(f"- {n}" for n in notes))


if __name__ == "__main__":
    main()
