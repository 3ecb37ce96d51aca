"""FMUs in the loop: what an FMU costs on the compiled path, on the fmpy path and in fmpy.

Figure 30's joint step (diagrams/joint_step_ff.toml) with the native robot block; with the
robot swapped for its own exported FMU (diagrams/joint_step_ff_fmu.toml), Model Exchange
called from the fused program (compiled), the same through fmpy from Python (parameter
compiled = false), Co-Simulation at 1 ms; the whole closed loop exported as one FMU
(`export-fmu --all`) run as a one-block diagram and by fmpy.simulate_fmu (ME with CVode at
the diagram's rtol, CS at 1 ms). Every row is timed in turns with its baseline in this
process (benchmarks.timing.in_turns: a warm-up call of each, then `repeats` rounds with the
garbage collector off; a time is the median of its rounds), so that a ratio compares runs
that met the same machine; error = max |qa - native qa| (rad) on the common output grid.

The Reference FMUs (modelica/Reference-FMUs: VanDerPol, BouncingBall, Dahlquist, FMI 2, and
Roberts, FMI 3, stiff) run as one-block Model Exchange diagrams beside fmpy.simulate_fmu
(CVode) at the same rtol and output grid, from REFERENCE_FMUS (COSIM_REFERENCE_FMUS)
(holding b2/fmus/*.fmu and b3/fmus/*.fmu as the Reference FMUs' build makes them; copied
before use); error = max |ours - fmpy| over the FMU's outputs on fmpy's grid. Rows: solver
auto, solver = "CVODE" (the same solver as fmpy's: the comparison of issue 25), the fmpy
path.

`python -m benchmarks.fmu_paths [--quick]` prints the section alone.
"""
import os
import statistics
import sys
import tempfile

import numpy as np

from .timing import in_turns

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HEADER = ["case", "path", "median wall (s)", "native in the same turns (s)", "x native",
          "error (rad)", "RHS calls", "x fmpy"]


def _error(grid, ref_qa, qa, times):
    """max |qa - ref_qa| (rad) on the reference's grid."""
    return float(np.max(np.abs(np.column_stack([np.interp(grid, times, qa[:, j])
                                                for j in range(3)]) - ref_qa)))


def _qa(result, names=("robot.qa[1]", "robot.qa[2]", "robot.qa[3]")):
    return np.column_stack([result[n] for n in names])


def _calls(r):
    return r.info.get("rhs_evaluations", "-") if hasattr(r, "info") else "-"


def fmu_rows(quick, log, out_dir, repeats=5):
    """The rows of HEADER: each FMU path timed in turns with the native joint step (x native),
    the whole loop's rows in turns with fmpy.simulate_fmu on the same FMU (x fmpy)."""
    import cosim
    from cosim.fmi.block import FMU
    from cosim.fmi.export import block_c_model, export_blocks, export_fmu
    diagrams = os.path.join(ROOT, "diagrams")
    t_end = 0.5 if quick else None
    native = cosim.load(os.path.join(diagrams, "joint_step_ff.toml"))
    robot = str(export_fmu(block_c_model(native.blocks["robot"], "robot"),
                           os.path.join(out_dir, "robot.fmu")))
    whole = os.path.join(out_dir, "joint_step.fmu")
    export_blocks(native, None, whole, fmi="2", interface="both")
    settings = native.settings
    t_end = t_end or settings.t_end
    ref = native.simulate(t_end=t_end)
    ref_qa, grid = _qa(ref), ref.time
    native_walls, rows = [], []

    def native_run():
        return native.simulate(t_end=t_end)

    def add(case, label, run, qa_of, baseline=None):
        """The row of `run`, timed in turns with the native run; baseline: (label, run,
        qa_of) of the fmpy run timed in the same turns, and its row after this one."""
        log(f"fmu paths: {case}, {label}")
        runs = [native_run, run] + ([baseline[1]] if baseline else [])
        walls, outs = in_turns(runs, repeats)
        native_walls.append(walls[0])
        r = outs[1]
        if hasattr(r, "info") and "between_points" in r.info:     # the native part's method
            label = f"{label} ({r.info['between_points']} between the points)"
        rows.append([case, label, f"{walls[1]:.4g}", f"{walls[0]:.4g}", f"{walls[1] / walls[0]:.3g}",
                     f"{_error(grid, ref_qa, *qa_of(r)):.2e}", _calls(r),
                     f"{walls[1] / walls[2]:.3g}" if baseline else "-"])
        if baseline:
            rows.append([case, baseline[0], f"{walls[2]:.4g}", f"{walls[0]:.4g}",
                         f"{walls[2] / walls[0]:.3g}",
                         f"{_error(grid, ref_qa, *baseline[2](outs[2])):.2e}", "-", "1"])

    for label, overrides in (("robot ME FMU, compiled", {}),
                             ("robot ME FMU, fmpy path", {"robot.compiled": False}),
                             ("robot CS FMU at 1 ms", {"robot.interface": "cs",
                                                       "robot.step": 1e-3}),
                             (f"robot CS FMU at 1 ms, its tolerance the run's rtol "
                              f"({settings.rtol:g})", {"robot.interface": "cs", "robot.step": 1e-3,
                                                      "robot.tolerance": settings.rtol})):
        d = cosim.load(os.path.join(diagrams, "joint_step_ff_fmu.toml"),
                       {"robot.path": robot, **overrides})
        add("joint step", label, lambda d=d: d.simulate(t_end=t_end), lambda r: (_qa(r), r.time))

    names = ["robot.qa[1]", "robot.qa[2]", "robot.qa[3]"]
    try:
        import fmpy
    except ImportError:
        fmpy = None
    fmpy_runs = {"me": ("fmpy.simulate_fmu, ME, CVode", "ModelExchange",
                        {"solver": "CVode", "relative_tolerance": settings.rtol}),
                 "cs": ("fmpy.simulate_fmu, CS at 1 ms", "CoSimulation",
                        {"output_interval": 1e-3})}       # fmpy's CS step: the interval
    for label, interface in (("whole loop as one ME FMU block, compiled", "me"),
                             ("whole loop as one CS FMU block at 1 ms", "cs")):
        d = cosim.Diagram("whole loop")
        d.add(FMU("loop", path=whole, interface=interface, step=1e-3))
        d.settings.t_end, d.settings.rtol = t_end, settings.rtol
        d.settings.output_interval = settings.output_interval
        ports = {p.name for p in d.blocks["loop"].outputs}
        port = next(p for p in ports if p.startswith("robot") and p.endswith("qa"))
        baseline = None
        if fmpy is not None:
            b_label, kind, extra = fmpy_runs[interface]
            baseline = (b_label, lambda kind=kind, extra=extra: fmpy.simulate_fmu(
                whole, fmi_type=kind, stop_time=t_end, output=names,
                **{"output_interval": settings.output_interval, **extra}),
                lambda r: (np.column_stack([r[n] for n in names]), r["time"]))
        add("whole loop", label, lambda d=d: d.simulate(),
            lambda r, port=port: (np.column_stack([r[f"loop.{port}[{j}]"] for j in (1, 2, 3)]),
                                  r.time), baseline)
    wall_native = statistics.median(native_walls)
    return [["joint step", "native robot block", f"{wall_native:.4g}", "-", "1", "-",
             ref.info.get("rhs_evaluations", "-"), "-"]] + rows


CS_HEADER = ["case", "path", "median wall (s)", "x fmpy", "us per step", "max |diff|"]
# the Reference FMUs (modelica/Reference-FMUs) built from their sources: FMI 2 and 3
REFERENCE_FMUS = os.environ.get("COSIM_REFERENCE_FMUS", "/tmp/fmi-run-ref")
REFERENCE_CASES = (("VanDerPol", 1e-3, 20.0), ("BouncingBall", 1e-3, 10.0),
                   ("Dahlquist", 1e-3, 10.0))


def _one_block(path, step, compiled=True):
    import cosim
    from cosim.fmi.block import FMU
    d = cosim.Diagram("one FMU")
    d.add(FMU("f", path=path, interface="cs", step=step, compiled=compiled, validate=False))
    d.settings.output_interval = step
    return d


def _cs_case(rows, log, case, path, step, t_end, repeats, fmpy_path=True):
    """Rows of one Co-Simulation FMU as a one-block diagram (output at every step), timed in
    turns: fmpy.simulate_fmu, the compiled hit loop, the fmpy path; diff: max |value - fmpy's|."""
    import fmpy
    steps = round(t_end / step)
    paths = (("compiled hit loop", True), ("fmpy path (compiled = false)", False))
    paths = paths[:2 if fmpy_path else 1]
    runs = [lambda: fmpy.simulate_fmu(path, fmi_type="CoSimulation", step_size=step,
                                      stop_time=t_end, output_interval=step, validate=False)]
    runs += [lambda d=_one_block(path, step, compiled): d.simulate(t_end=t_end)
             for _, compiled in paths]
    log(f"fmu paths: {case}, fmpy and {len(paths)} paths in turns")
    walls, outs = in_turns(runs, repeats)
    ref = outs[0]
    for (label, _), wall, r in zip(paths, walls[1:], outs[1:]):
        names = [n for n in ref.dtype.names if f"f.{n}" in r.columns]
        diff = max(float(np.max(np.abs(np.interp(ref["time"], r.time, r[f"f.{n}"]) - ref[n])))
                   for n in names)
        rows.append([case, label, f"{wall:.4g}", f"{wall / walls[0]:.3g}",
                     f"{wall / steps * 1e6:.3g}", f"{diff:.1e}"])
    rows.append([case, "fmpy.simulate_fmu", f"{walls[0]:.4g}", "1",
                 f"{walls[0] / steps * 1e6:.3g}", "-"])


def cs_rows(quick, log, repeats=5):
    """The Reference FMUs VanDerPol, BouncingBall, Dahlquist (FMI 2 and 3) as one-block
    Co-Simulation diagrams, and one stepped 1e6 times (1e5 in quick mode; at the FMU's fixed
    solver step: with a communication step near its time tolerance, 1e-5 s, fmpy's summed
    time and cosim's t0 + k h put an internal step on different points)."""
    rows = []
    for fmi in (2, 3):
        for name, step, t_end in REFERENCE_CASES:
            path = os.path.join(REFERENCE_FMUS, f"b{fmi}", "fmus", f"{name}.fmu")
            t_end = t_end / 10 if quick else t_end
            if os.path.exists(path):
                _cs_case(rows, log, f"{name} (FMI {fmi}), {round(t_end / step)} steps", path,
                         step, t_end, repeats)
    path = os.path.join(REFERENCE_FMUS, "b2", "fmus", "BouncingBall.fmu")
    if os.path.exists(path):           # at its own fixed solver step, 1 ms
        n = 10**5 if quick else 10**6
        _cs_case(rows, log, f"BouncingBall (FMI 2), {n:.0e} steps", path, 1e-3, n * 1e-3, 1,
                 fmpy_path=quick)
    return rows


def cs_report(quick, log):
    """The Co-Simulation section as (title, header, rows, notes)."""
    title = "Co-Simulation FMUs: compiled hit loop, fmpy path, fmpy"
    notes = ["compiled hit loop: set inputs / doStep / get outputs through the FMU's function "
             "pointers, every communication point in one compiled loop (cosim/fmi/costep.py, "
             "hits.py); fmpy path: parameter compiled = false; every run records every step",
             f"Reference FMUs from {REFERENCE_FMUS}/b2 and b3 (modelica/Reference-FMUs built "
             f"from source; COSIM_REFERENCE_FMUS sets the folder); x fmpy = wall / "
             f"fmpy.simulate_fmu's, timed in turns with it; max |diff| against fmpy's values at its times"]
    rows = cs_rows(quick, log, repeats=1 if quick else 5)
    if not rows:
        notes.append(f"skipped: no Reference FMUs in {REFERENCE_FMUS}")
    return [(title, CS_HEADER, rows, notes)]



REFERENCE = (("VanDerPol", "b2", 1e-6), ("BouncingBall", "b2", 1e-6), ("Dahlquist", "b2", 1e-6),
             ("Roberts", "b3", 1e-4))
REFERENCE_HEADER = ["Reference FMU", "path", "median wall (ms)", "x fmpy", "error vs fmpy",
                    "vs compiled", "solver", "RHS calls"]


def _copy_once(source, path):
    """Copy the archive with each member once (a local build of Roberts.fmu lists its
    extra/ folder twice, which the FMU block refuses as a hostile archive)."""
    import zipfile
    with zipfile.ZipFile(source) as z, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as out:
        seen = set()
        for member in z.infolist():
            if member.filename not in seen:
                seen.add(member.filename)
                out.writestr(member, z.read(member))
    return path


def reference_rows(log, out_dir, repeats=5):
    """The Reference FMUs' Model Exchange rows (REFERENCE_HEADER) of those in REFERENCE_FMUS."""
    import fmpy
    import cosim
    from cosim.fmi.block import FMU
    rows = []
    for name, build, rtol in REFERENCE:
        source = os.path.join(REFERENCE_FMUS, build, "fmus", f"{name}.fmu")
        if not os.path.isfile(source):
            continue
        path = _copy_once(source, os.path.join(out_dir, f"{name}.fmu"))
        md = fmpy.read_model_description(path)
        e = md.defaultExperiment
        t0, t1 = float(e.startTime or 0.0), float(e.stopTime)
        interval = (t1 - t0) / 500 if name == "Roberts" else float(e.stepSize)
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        cases = (("one ME FMU block, compiled, auto", True, "auto"),
                 ("one ME FMU block, compiled, CVODE", True, "CVODE"),
                 ("one ME FMU block, fmpy path, auto", False, "auto"))
        runs = [lambda: fmpy.simulate_fmu(
            path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=rtol,
            start_time=t0, stop_time=t1, output_interval=interval, output=outputs,
            record_events=False)]
        for _, compiled, solver in cases:
            d = cosim.Diagram(name)
            d.add(FMU("m", path=path, interface="me", compiled=compiled))
            d.log(*(f"m.{o}" for o in outputs))
            runs.append(lambda d=d, solver=solver: d.simulate(
                t_start=t0, t_end=t1, rtol=rtol, output_interval=interval, solver=solver))
        log(f"fmu paths: {name}, fmpy and {len(cases)} paths in turns")
        walls, outs = in_turns(runs, repeats)
        ref, wall_fmpy = outs[0], walls[0]
        rows.append([name, "fmpy.simulate_fmu, CVode", f"{wall_fmpy * 1e3:.4g}", "1", "-", "-",
                     "CVode", "-"])
        compiled_rows = None
        for (label, _, _), wall, r in zip(cases, walls[1:], outs[1:]):
            n = min(len(ref), len(r.time)) - 1            # the grid before t_end
            err = max(float(np.max(np.abs(r[f"m.{o}"][:n] - ref[o][:n])) /
                            max(np.max(np.abs(ref[o][:n])), 1e-300)) for o in outputs)
            ours = np.column_stack([r[f"m.{o}"] for o in outputs])
            if compiled_rows is None:
                compiled_rows, same = ours, "-"
            else:
                scale = np.maximum(np.abs(compiled_rows), 1e-12)
                same = f"{float(np.max(np.abs(ours - compiled_rows) / scale)):.1e}"
            rows.append([name, label, f"{wall * 1e3:.4g}", f"{wall / wall_fmpy:.3g}", f"{err:.2e}",
                         same, r.info.get("solver", "-"), r.info.get("rhs_evaluations", "-")])
    return rows


def export_notes():
    """What the exported FMUs of these rows provide, and where the CS row's time goes."""
    return ["the exported robot and the whole loop give exact partials (the blocks' C Jacobians "
            "chained, fmus/templates/directional.c): the ME importer's Jacobian columns and the CS "
            "FMU's internal ROS34PW2 take them (no differences); an FMU block keeps its binary "
            "loaded between runs",
            "robot CS FMU at 1 ms: the native part (reference generator, controller) is integrated "
            "between the 5000 communication points by compiled ROS34PW2, a Rosenbrock-W method "
            "(auto: the reference generator's mode -K2/D2 = -1e4 1/s would hold RK45 to about 3 "
            "steps per 1 ms, 95 043 RHS calls): about one step per interval, 20 073 RHS calls and "
            "251 Jacobians (kept across the intervals; Rodas3: 20 066 and 5015); the robot FMU's "
            "own ROS34PW2 keeps its Jacobian and LU across doSteps too (5000 doSteps with constant "
            "torques: 18.7 ms against its Rodas3's 32.9 ms, interleaved, loaded machine); "
            "the robot kernels' scratch on the stack (no heap allocation per call), the "
            "interval's first RHS as derivatives alone, triangular solves skipping the LU's zeros: "
            "CPU time of the CS row 53.5-56.8 -> 46.6-48.7 ms (alternating processes, loaded "
            "machine), results unchanged"]


def fmu_report(quick, log):
    """The section as (title, header, rows, notes) tuples for benchmarks.report.document."""
    title = "FMUs in the loop: compiled path, fmpy path, fmpy"
    repeats = 1 if quick else 5
    notes = [f"x native = median wall / the native joint step's median in the same turns (its "
             f"own column; {repeats} rounds after a warm-up, garbage collector off); x fmpy = the same "
             f"against fmpy.simulate_fmu on the same FMU, timed in the same turns; the native row: the "
             f"median of its times over all rows; error = max |qa - native qa| (rad) on the "
             f"native run's output grid",
             "compiled: the FMU's C functions called from the fused program (cosim/fmi/kernel.py); "
             "fmpy path: the same FMU through fmpy from Python (FMU parameter compiled = false)"]
    notes += export_notes()
    if quick:
        notes.append("quick mode: 0.5 s simulated")
    with tempfile.TemporaryDirectory(prefix="cosim_fmu_paths_") as out_dir:
        try:
            rows = fmu_rows(quick, log, out_dir, repeats)
        except FileNotFoundError as exc:          # no gcc: nothing to build the FMUs with
            return [(title, [], [], [f"skipped: {exc}"])] + cs_report(quick, log)
        reference = reference_rows(log, out_dir, repeats)
    me_title = "Reference FMUs as one-block Model Exchange diagrams, beside fmpy"
    me_notes = ["x fmpy = median wall / fmpy.simulate_fmu's (CVode) at the same rtol and output "
                "grid; error vs fmpy = max |ours - fmpy| / max |fmpy| over the outputs on the "
                "grid before t_end; vs compiled = max relative difference of the row's "
                "results from the first (compiled, auto) row's; solver: the one the run took "
                "(auto's choice), CVODE: solver = \"CVODE\" (cosim/cvode_loop.py)",
                "the target row (issue 25) is compiled, CVODE: the solver fmpy runs (BDF at "
                "the same rtol); auto takes CVODE only on a stiff plan (Roberts, stiff at its "
                "start) and keeps RK45 on the others, which at the same rtol is "
                "more accurate than either CVode (against CVode at 1e-4 times the rtol: "
                "VanDerPol 2.0e-05 against 4.7e-05, BouncingBall 1.2e-08 against 1.9e-04, "
                "Dahlquist 1.2e-07 against 4.4e-06)"]
    if not reference:
        me_notes = [f"skipped: no Reference FMUs in {REFERENCE_FMUS}"]
    return ([(title, HEADER, rows, notes), (me_title, REFERENCE_HEADER, reference, me_notes)]
            + cs_report(quick, log))


def main(argv=None):
    from .report import table
    quick = "--quick" in (argv if argv is not None else sys.argv[1:])
    for title, header, rows, notes in fmu_report(quick, lambda m: print(m, file=sys.stderr)):
        print(f"## {title}\n")
        print("\n".join(table(header, rows)) + "\n" if rows else "")
        print("\n".join(f"- {n}" for n in notes))


if __name__ == "__main__":
    main()
