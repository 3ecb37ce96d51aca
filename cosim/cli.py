"""The `cosim` command line: run, check, blocks, and the commands of cosim's sub-packages.

User errors end with one line `error: ...` on stderr and exit code 2 (`--debug`
shows the traceback); data computed before an error is written first.
"""
import argparse
import importlib
import json
import logging
import os
import signal
import sys
import threading

from .overrides import parse_sets, toml_value

# sub-packages that add commands with `register(subparsers)`; each imports only argparse at top.
# Applications add theirs through the entry-point group `cosim.commands` (the robot's
# `identify` and `hil-emulator`: pyproject.toml), found by commands().
PLUGINS = ("cosim.fmi.cli", "cosim.identify.cli", "cosim.sweeps.cli", "cosim.ssp.cli",
           "cosim.precompile", "cosim.draw.cli", "cosim.edit.cli")


class _Parser(argparse.ArgumentParser):
    """argparse with the one-line `error: ...` and exit code 2 of every user error."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def main(argv=None):
    try:
        parser = _parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    logging.basicConfig(level=logging.WARNING if getattr(args, "quiet", False) else logging.INFO,
                        format="cosim: %(message)s", stream=sys.stderr)
    from .errors import CosimError, Interrupted
    terminated, previous = [], _on_sigterm(lambda *_: _interrupt(terminated))
    try:
        return args.handler(args) or 0
    except CosimError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return (143 if terminated else 130) if isinstance(exc, Interrupted) else 2
    except KeyboardInterrupt:
        print("error: " + ("terminated (SIGTERM)" if terminated else "interrupted"), file=sys.stderr)
        return 143 if terminated else 130
    except BrokenPipeError:           # `cosim blocks | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print("error: the output was closed before everything was written (broken pipe)",
              file=sys.stderr)
        return 2
    except OSError as exc:            # a file that could not be written after all (disk full)
        if args.debug:
            raise
        print(f"error: {exc.filename + ': ' if exc.filename else ''}{exc.strerror or exc}",
              file=sys.stderr)
        return 2
    finally:
        _on_sigterm(previous)


def _on_sigterm(handler):
    """Install `handler` for SIGTERM (main thread only); returns the one it replaces."""
    if handler is None or threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, handler)


def _interrupt(terminated):
    """SIGTERM ends a command as Ctrl-C does: the same clean-up (workers ended, temporary
    folders removed, the rows computed so far written), exit code 143."""
    terminated.append(True)
    raise KeyboardInterrupt


def _parser():
    from . import __version__
    parser = _Parser(prog="cosim", description="Block-diagram co-simulator (FMI, HIL)")
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a diagram file (or an FMU alone)")
    run.add_argument("diagram", help="the diagram file (TOML), or an FMU (MODEL.fmu)")
    run.add_argument("--out", help="write the logged signals to this CSV file")
    run.add_argument("--plot", help="draw the diagram's figures to this image file (PNG, PDF, SVG)")
    run.add_argument("--metrics", action="store_true",
                     help="print the diagram's [metrics] as a table with units")
    run.add_argument("--metrics-json", action="store_true",
                     help="print the diagram's [metrics] as JSON (for programs)")
    run.add_argument("--coupling", metavar="SCHEME|TABLE",
                     help="override [simulation] coupling of Co-Simulation FMUs (a TOML value: "
                          "implicit, or '{scheme = \"implicit\", iteration = \"newton\"}')")
    _simulation_options(run)
    bare = run.add_argument_group("an FMU alone (cosim run MODEL.fmu), as fmpy simulate")
    bare.add_argument("--input-file", help="CSV of the inputs: time, then columns named as the "
                      "FMU's inputs (a time written twice is a step)")
    bare.add_argument("--step-size", type=float, help="communication step of Co-Simulation and "
                      "output interval (s; default: the FMU's DefaultExperiment)")
    bare.add_argument("--output-variables", nargs="+", metavar="NAME",
                      help="the outputs to record (default: all)")
    bare.add_argument("--fmi-type", choices=("ModelExchange", "CoSimulation"),
                      help="the interface to use (default: Co-Simulation if offered)")
    run.set_defaults(handler=_run)

    check = sub.add_parser("check", help="validate a diagram; print its blocks and wires with units")
    check.add_argument("diagram", help="the diagram file (TOML)")
    diagram_options(check, "override a parameter (a TOML value)")
    check.set_defaults(handler=_check)

    blocks = sub.add_parser("blocks", help="list every block type with its ports and parameters")
    blocks.add_argument("names", nargs="*", help="only these types")
    blocks.set_defaults(handler=_blocks)

    for name in PLUGINS:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        module.register(sub)
    for register in commands():
        register(sub)
    return parser


def commands():
    """The `register(subparsers)` functions of the installed entry points in `cosim.commands`."""
    from importlib.metadata import entry_points
    found = {}
    for point in entry_points(group="cosim.commands"):
        try:
            found.setdefault(point.name, point.load())     # once per name, the first installed
        except ImportError:            # an application whose package is missing
            continue
    return [found[name] for name in sorted(found)]


def _simulation_options(p):
    """Options shared by commands that simulate."""
    p.add_argument("--t-start", "--start-time", type=float, help="start time (s; default 0)")
    p.add_argument("--t-end", "--stop-time", type=float, help="stop time (s)")
    p.add_argument("--set", action="append", default=[], metavar="BLOCK.PARAM=VALUE",
                   help="override a parameter (a TOML value, e.g. '[1, 2]' or '{value = 5, unit = \"deg\"}')")
    p.add_argument("--solver", help="auto, RK45, RK23, DOP853, Radau, BDF, LSODA or CVODE")
    p.add_argument("--rtol", "--relative-tolerance", type=float,
                   help="relative tolerance of the solver (0 < rtol < 1)")
    p.add_argument("--atol", type=float, help="absolute tolerance of the solver (> 0)")
    p.add_argument("--max-step", type=float, help="largest solver step (s)")
    p.add_argument("--output-interval", type=float, help="record on this time grid (s)")
    p.add_argument("--generic", action="store_true", help="do not fuse the plan with numba")
    p.add_argument("--force-solver", action="store_true",
                   help="run an explicit --solver even on a stiff diagram (refused otherwise)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no notes")
    allow_import_option(p)


def diagram_options(p, set_help):
    """--set and --allow-import: the options of a command that loads a diagram file."""
    p.add_argument("--set", action="append", default=[], metavar="BLOCK.PARAM=VALUE", help=set_help)
    allow_import_option(p)


def allow_import_option(p):
    p.add_argument("--allow-import", action="append", default=[], metavar="MODULE",
                   help="let type strings 'MODULE.sub:Class' import block classes from MODULE")


def load_with_options(args):
    """Load args.diagram with --set overrides and return (diagram, simulate options)."""
    from .loader import load
    if args.diagram.lower().endswith(".fmu"):
        from .fmi.bare import bare_diagram
        if args.set:
            from .errors import CosimError
            raise CosimError("--set: not for an FMU run alone (its inputs: --input-file)")
        diagram = bare_diagram(args.diagram, args.fmi_type, args.input_file,
                               args.output_variables, args.step_size)
    else:
        for option in ("input_file", "step_size", "output_variables", "fmi_type"):
            if getattr(args, option, None) is not None:
                from .errors import CosimError
                raise CosimError(f"--{option.replace('_', '-')}: only for an FMU run alone "
                                 f"(cosim run MODEL.fmu)")
        diagram = load(args.diagram, parse_sets(args.set),
                       allow_import=getattr(args, "allow_import", ()))
    options = {k: v for k, v in (("t_start", args.t_start), ("solver", args.solver),
                                 ("rtol", args.rtol), ("atol", args.atol),
                                 ("max_step", args.max_step),
                                 ("output_interval", args.output_interval)) if v is not None}
    from .diagram import setting_error
    from .errors import CosimError
    for key, value in (("t_end", getattr(args, "t_end", None)), *options.items()):
        problem = value is not None and setting_error(key, value)
        if problem:      # the rules of the [simulation] table, before anything runs
            raise CosimError(f"--{key.replace('_', '-')}: {problem}")
    if getattr(args, "coupling", None) is not None:
        from .fmi.coupling import parse
        diagram.settings.coupling = parse(toml_value("--coupling", args.coupling), "--coupling: ")
    if args.generic:
        options["fast"] = False
    if getattr(args, "force_solver", False):
        options["force_solver"] = True
    return diagram, options


def check_output(path, option, extensions=None):
    """CosimError unless `path` can be written (its folder exists and is writable, it is not
    a folder) and ends in one of `extensions`: checked before a run starts."""
    from .errors import CosimError
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise CosimError(f"{option} {path}: is a folder, not a file")
    from .outfiles import check_target
    check_target(path, option)
    if not os.path.isdir(folder):
        raise CosimError(f"{option} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise CosimError(f"{option} {path}: cannot write there (permission denied)")
    if extensions is not None:
        ext = os.path.splitext(path)[1].lstrip(".").lower()
        if ext not in extensions:
            raise CosimError(f"{option} {path}: unknown image format '{ext}' (one of "
                             f"{', '.join(sorted(extensions))})")


def _partial_path(args):
    """Where a failed run's partial CSV goes: --out, else beside the current directory's
    <diagram>.partial.csv, else the temporary folder."""
    if args.out:
        return args.out
    import tempfile
    name = os.path.splitext(os.path.basename(args.diagram))[0] + ".partial.csv"
    return name if os.access(".", os.W_OK) else os.path.join(tempfile.gettempdir(), name)


def _run(args):
    from .errors import SimulationError
    diagram, options = load_with_options(args)
    if args.out:
        check_output(args.out, "--out")
    if args.plot:
        from matplotlib.figure import Figure
        check_output(args.plot, "--plot", set(Figure().canvas.get_supported_filetypes()))
    if (args.metrics or args.metrics_json) and not diagram.metrics:
        from .errors import CosimError
        raise CosimError(f"{args.diagram}: --metrics: the diagram has no [metrics] table "
                         f"(kind = \"step\" with signal and reference, or kind = \"path\" with "
                         f"position and reference)")
    for warning in diagram.check().warnings:
        logging.getLogger("cosim").warning("warning: %s", warning)
    progress = not args.quiet and sys.stderr.isatty()      # a bar on a terminal, not into logs
    try:
        result = diagram.simulate(t_end=args.t_end, progress=progress, **options)
    except SimulationError as exc:
        if exc.partial is not None and len(exc.partial.time):
            path = _partial_path(args)
            try:
                exc.partial.to_csv(path)
                kept = f"written to {path}"
            except OSError as err:
                kept = f"NOT written: {path}: {err.strerror}"
            exc.args = (f"{exc.args[0]} (results until t = {exc.partial.time[-1]:.6g} s {kept})",)
        raise
    if args.diagram.lower().endswith(".fmu"):
        from .fmi.bare import bare_result
        result = bare_result(result)
    _write_outputs(args, diagram, result)
    return 0


def _write_outputs(args, diagram, result):
    if args.out:
        result.to_csv(args.out)
        if not args.quiet:
            print(f"wrote {args.out} ({len(result.time)} rows, {len(result.columns)} signals)",
                  file=sys.stderr)
    if args.plot:
        from .figures import draw
        from .loader import load
        draw(diagram, result, args.plot, load=load)
        if not args.quiet:
            print(f"wrote {args.plot}", file=sys.stderr)
    if args.metrics or args.metrics_json:
        from .metrics import compute, table
        values = compute(result, diagram.metrics)
        if args.metrics_json:
            print(json.dumps(values, indent=2))
        if args.metrics:
            print(table(values, result, diagram.metrics))
    elif not args.out and not args.plot:
        final = {c: float(v) for c, v in zip(result.columns, result.data[-1])}
        print(json.dumps({"t_end": float(result.time[-1]), "final": final}, indent=2))


def _check(args):
    from .diagram import quote
    from .loader import load
    from .plan import Plan
    diagram = load(args.diagram, parse_sets(args.set), allow_import=args.allow_import)
    plan = Plan(diagram, fast=False)
    flat = plan.flat
    print(f"diagram '{diagram.name}' ({args.diagram}): {len(flat.blocks)} blocks, "
          f"{plan.n_states} continuous states, {plan.n_discrete} discrete states")
    print("blocks (in evaluation order):")
    for e in plan.entries:
        b = e.block
        ins = ", ".join(f"{quote(p.name)}[{p.size}] {p.unit or '-'}" for p in b.inputs) or "-"
        outs = ", ".join(f"{quote(p.name)}[{p.size}] {p.unit or '-'}" for p in b.outputs) or "-"
        print(f"  {e.name:<20} {b.type_name():<20} in: {ins}  out: {outs}  "
              f"{_sample_time(b)}, {b.n_states} states")
    print("wires:")
    for conn in _wires(flat):
        print("  " + conn)
    for warning in flat.warnings:
        print(f"warning: {warning}")
    return 0


def _wires(flat):
    """Wires grouped back into port-to-port lines with units."""
    groups = {}
    for (dst, dport, di), (src, sport, si) in flat.wires.items():
        groups.setdefault((src, sport, dst, dport), []).append((si, di))
    from .diagram import quote
    lines = []
    for (src, sport, dst, dport), pairs in groups.items():
        unit = flat.blocks[src].output_port(sport).unit or "-"
        whole = (len(pairs) == flat.blocks[dst].input(dport).size ==
                 flat.blocks[src].output_port(sport).size and all(a == b for a, b in pairs))
        sport, dport = quote(sport), quote(dport)
        if whole:
            lines.append(f"{src}.{sport} -> {dst}.{dport}  [{unit}]")
        else:
            for si, di in pairs:
                lines.append(f"{src}.{sport}[{si + 1}] -> {dst}.{dport}[{di + 1}]  [{unit}]")
    return lines


def _sample_time(block):
    from .block import Constant, Discrete
    st = block.sample_time
    if isinstance(st, Discrete):
        return f"sampled every {st.period:g} s (offset {st.offset:g} s)"
    return "constant" if isinstance(st, Constant) else "continuous"


def _blocks(args):
    from . import registry
    from .errors import CosimError
    known = registry.known_types()
    names = args.names or known
    unknown = [n for n in names if n not in known]
    if unknown:
        raise CosimError(f"unknown block type '{unknown[0]}' (known: {', '.join(known)})")
    for name in names:
        info = registry.describe(name)
        if info["unavailable"]:
            print(f"{name}: unavailable ({info['unavailable']})\n")
            continue
        print(f"{name}: {info['summary']}")
        if info["inputs"] is None:
            print("  ports: depend on the parameters")
        else:
            for kind in ("input", "output"):
                for port, size, unit in info[kind + "s"]:
                    print(f"  {kind:<6} {port}[{size}] {unit or '(any unit)'}")
        for key, unit, default, doc in info["params"]:
            unit = f" [{unit}]" if unit else ""
            print(f"  param  {key}{unit} = {default!r}  {doc}")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
