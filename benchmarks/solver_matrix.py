"""Every solver on every shipped diagram at rtol 1e-3 .. 1e-9: finished, refused or timed out.

`python -m benchmarks.solver_matrix [--diagrams PATH ...] [--rtols R ...] [--out FILE]`
writes benchmarks/solver_matrix.md (issue 15, item 5: every solver finishes within FACTOR
times the best solver's time, or the engine says why it refuses). Each (diagram, solver)
runs in its own worker process, which loads the diagram and warms up (one short run: the
caches loaded, the kernels compiled) before its runs are timed, so that the timed runs are
warm; a run that exceeds its wall-clock limit is killed with its worker. Per diagram and
rtol the implicit solvers run first: the limit of each further run is FACTOR times the best
time so far (at least FLOOR_S). Tolerances: atol keeps the diagram's atol/rtol ratio at an
rtol tighter than the diagram's (the diagram's atol 1e-6 would make rtol 1e-9 no tighter
than 1e-6 on states of size 1), else the diagram's atol.
"""
import argparse
import glob
import json
import logging
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HERE = os.path.join(ROOT, "benchmarks")
SOLVERS = ("LSODA", "BDF", "Radau", "auto", "RK45", "RK23", "DOP853")   # implicit ones first
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
FACTOR = 20.0        # the bound: within 20 times the best solver's time
FLOOR_S = 2.0        # no run is killed before this many seconds
FIRST_CAP_S = 300.0  # the limit of the first solver of a diagram and rtol (no best time yet)
READY_S = 900.0      # loading and warming up a worker (a cold compile under load)
REPEAT_BELOW_S = 0.1   # a run shorter than this is repeated (the minimum counts) ...
REPEAT_TOTAL_S = 0.5   # ... up to 5 runs or this much time
FMU = os.path.join(ROOT, "fmus", "build", "robot.fmu")
FMU_COMMAND = "cosim export-fmu diagrams/joint_step_ff.toml --block robot --out fmus/build/robot.fmu"


def shipped():
    """The shipped diagrams, without those that need an external process (HIL)."""
    paths = sorted(glob.glob(os.path.join(ROOT, "diagrams", "*.toml"))
                   + glob.glob(os.path.join(ROOT, "diagrams", "examples", "*.toml")))
    return [p for p in paths if not p.endswith("_hil.toml")]


def tolerances(settings, rtol):
    """(rtol, atol) of a matrix cell: atol scaled with rtol below the diagram's rtol."""
    return rtol, settings.atol * min(1.0, rtol / settings.rtol)


# -- the worker: one diagram, one solver ----------------------------------------------------
def worker(path, solver):
    """Load, warm up, print "ready"; then for each "rtol atol" line on stdin one JSON line."""
    import cosim
    from cosim.errors import CosimError, SimulationError
    logging.getLogger("cosim").setLevel(logging.ERROR)
    diagram = cosim.load(path)
    settings = diagram.settings
    try:
        diagram.simulate(t_end=settings.t_end / 100, solver=solver)
    except CosimError:
        pass                      # refused or failed: the timed run says so
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        rtol, atol = (float(v) for v in line.split())
        times, out = [], {}
        try:
            while not times or (times[0] < REPEAT_BELOW_S and len(times) < 5
                                and sum(times) < REPEAT_TOTAL_S):
                t0 = time.perf_counter()
                result = diagram.simulate(solver=solver, rtol=rtol, atol=atol)
                times.append(time.perf_counter() - t0)
            out = {"status": "finished", "wall": min(times), "runs": len(times),
                   "used": result.info.get("solver"),
                   "rhs": result.info.get("rhs_evaluations")}
        except SimulationError as exc:
            out = {"status": "refused" if exc.partial is None else "failed", "message": str(exc)}
        except CosimError as exc:
            out = {"status": "failed", "message": str(exc)}
        print(json.dumps(out), flush=True)


class Worker:
    """A worker process and a line-by-line exchange with a wall-clock limit."""

    def __init__(self, path, solver):
        self.proc = subprocess.Popen([sys.executable, "-m", "benchmarks.solver_matrix", "--worker",
                                      path, solver], cwd=ROOT, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        if self.answer(READY_S) is None:
            raise RuntimeError(f"worker for {path} {solver} did not start in {READY_S:g} s")

    def answer(self, limit):
        """The next JSON line, or None (the worker killed) when none comes within limit s."""
        import selectors
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            if not sel.select(limit):
                self.close()
                return None
        line = self.proc.stdout.readline()
        return json.loads(line) if line else {"status": "failed", "message": "worker died"}

    def run(self, rtol, atol, limit):
        self.proc.stdin.write(f"{rtol!r} {atol!r}\n")
        self.proc.stdin.flush()
        return self.answer(limit)

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


# -- the matrix ---------------------------------------------------------------------------
def diagram_cells(path, rtols, solvers, log):
    """{(rtol, solver): cell} for one diagram; a cell has status, wall (s), limit (s), message."""
    import cosim
    settings = cosim.load(path).settings
    cells, best = {}, {}
    for solver in solvers:
        w = None
        for rtol in rtols:
            rtol, atol = tolerances(settings, rtol)
            limit = FIRST_CAP_S if rtol not in best else max(FLOOR_S, FACTOR * best[rtol])
            if w is None:
                w = Worker(path, solver)
            cell = w.run(rtol, atol, limit)
            if cell is None:
                w = None
                cell = {"status": "timed out", "message": f"killed after {limit:.3g} s"}
            cell.update(limit=limit, atol=atol)
            if cell["status"] == "finished":
                best[rtol] = min(best.get(rtol, cell["wall"]), cell["wall"])
            cells[rtol, solver] = cell
            log(f"  {os.path.basename(path)} rtol {rtol:g} {solver}: {cell['status']} "
                f"{cell.get('wall', cell.get('message', ''))}")
        if w is not None:
            w.close()
    for (rtol, solver), cell in cells.items():
        if cell["status"] == "finished":
            cell["ratio"] = cell["wall"] / best[rtol]
            if cell["wall"] > max(FLOOR_S, FACTOR * best[rtol]):
                cell["status"] = "slow"
    return settings, cells


def _cell_text(cell):
    if cell["status"] in ("finished", "slow"):
        text = f"{cell['wall'] * 1e3:.3g} ms ({cell['ratio']:.2g}x)"
        if cell["status"] == "slow":
            return text + " **too slow**"
        return text + (" (under the floor)" if cell["ratio"] > FACTOR else "")
    return {"refused": "refused", "failed": "**failed**"}.get(cell["status"], "**timed out**")


def matrix(paths, rtols, solvers, log):
    """The markdown document."""
    from .report import machine
    load_before = os.getloadavg()
    started = time.perf_counter()
    lines, refusals, worst, bad, floor = [], {}, {s: (0.0, "") for s in solvers}, [], {}
    for path in paths:
        name = os.path.relpath(path, ROOT)
        if path.endswith("_fmu.toml") and not os.path.exists(FMU):
            lines += [f"## {name}", "", f"- skipped: needs {os.path.relpath(FMU, ROOT)} "
                      f"(`{FMU_COMMAND}`, or `--build-fmu`)", ""]
            continue
        log(f"{name}")
        settings, cells = diagram_cells(path, rtols, solvers, log)
        body = []
        for rtol in rtols:
            r, atol = tolerances(settings, rtol)
            body.append([f"{rtol:g}", f"{atol:.2g}"] + [_cell_text(cells[r, s]) for s in solvers])
            for s in solvers:
                c = cells[r, s]
                if c["status"] == "refused":
                    refusals.setdefault(s, {}).setdefault(os.path.basename(name), c["message"])
                elif c["status"] in ("finished", "slow"):
                    worst[s] = max(worst[s], (c["ratio"], f"{name} rtol {rtol:g}"))
                    if c["status"] == "finished" and c["ratio"] > FACTOR:
                        key = (os.path.basename(name), s)
                        ratio, wall = floor.get(key, (0.0, 0.0))
                        floor[key] = (max(ratio, c["ratio"]), max(wall, c["wall"]))
                if c["status"] in ("slow", "failed", "timed out"):
                    bad.append(f"{name}, rtol {rtol:g}, {s}: {c['status']} "
                               f"{c.get('message', '')}".strip())
        from .report import table
        lines += [f"## {name}", "", f"t_end {settings.t_end:g} s, the diagram's own settings: "
                  f"solver {settings.solver}, rtol {settings.rtol:g}, atol {settings.atol:g}", ""]
        lines += table(["rtol", "atol"] + list(solvers), body) + [""]
    load_after = os.getloadavg()
    head = ["# Solver matrix (issue 15, item 5)", ""] + machine() + [
        f"- load average (1, 5, 15 min) before: {', '.join(f'{v:.2f}' for v in load_before)}; "
        f"after: {', '.join(f'{v:.2f}' for v in load_after)} (other processes share the cores); "
        f"the matrix took {time.perf_counter() - started:.0f} s",
        f"- `python -m benchmarks.solver_matrix`: warm wall time of `simulate()` per run (the "
        f"minimum of up to 5 runs when one takes under {REPEAT_BELOW_S:g} s), and its ratio to "
        f"the best solver's time at that rtol; the bound is {FACTOR:g} x the best time, at least "
        f"{FLOOR_S:g} s (a run is killed when it exceeds the bound from the best time so far: "
        f"**timed out**; one that ends above the bound: **too slow**); atol keeps the "
        f"diagram's atol/rtol ratio at an rtol tighter than the diagram's (see the docstring)",
        "- refused = the engine refuses before integrating (an explicit solver on a stiff "
        "diagram: its stability limit alone would force the steps in the message)", "",
        "## Summary", ""]
    head += ["- worst ratio to the best: " + "; ".join(
        f"{s} {r:.3g}x ({where})" if where else f"{s} -" for s, (r, where) in worst.items())]
    for s, where in refusals.items():
        head += [f"- {s} refused on {', '.join(where)}; e.g. "
                 f"`{next(iter(where.values()))}`"]
    head += [f"- over {FACTOR:g}x the best but under the {FLOOR_S:g} s floor (worst ratio, "
             f"longest run): " + ("; ".join(f"{n} {s} {r:.3g}x, {w * 1e3:.3g} ms" for (n, s), (r, w)
                                            in floor.items()) if floor else "none")]
    head += [f"- NOT within max({FACTOR:g} x the best, {FLOOR_S:g} s): {b}" for b in bad] or [
        f"- every other run finished within max({FACTOR:g} x the best, {FLOOR_S:g} s)"]
    return "\n".join(head + [""] + lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks.solver_matrix",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--worker", nargs=2, metavar=("DIAGRAM", "SOLVER"), help=argparse.SUPPRESS)
    parser.add_argument("--diagrams", nargs="+", help="diagram files (default: the shipped ones)")
    parser.add_argument("--rtols", nargs="+", type=float, default=list(RTOLS))
    parser.add_argument("--solvers", nargs="+", default=list(SOLVERS))
    parser.add_argument("--build-fmu", action="store_true", help=f"build {FMU} first")
    parser.add_argument("--out", default=os.path.join(HERE, "solver_matrix.md"))
    args = parser.parse_args(argv)
    if args.worker:
        worker(*args.worker)
        return 0
    if args.build_fmu:
        subprocess.run([sys.executable, "-m", "cosim"] + FMU_COMMAND.split()[1:], cwd=ROOT, check=True)
    paths = [os.path.abspath(p) for p in args.diagrams] if args.diagrams else shipped()
    text = matrix(paths, args.rtols, args.solvers, lambda m: print(m, file=sys.stderr, flush=True))
    with open(args.out, "w") as fh:
        fh.write(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
