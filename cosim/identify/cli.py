"""Command-line front end of the identification and control-design tools.

``register(subparsers)`` adds ``linearize`` and ``tune`` to the ``cosim`` command (the
robot's ``identify`` commands live in cosim_blocks.robot.identify.cli). Heavy imports happen in
the handlers so that ``cosim --help`` stays fast.
"""

import argparse


def register(subparsers):
    """Add the linearize and tune commands to an argparse subparsers object."""
    linearize = subparsers.add_parser(
        "linearize", help="linearize a diagram around its initial state into a state-space model",
        description="Linearize DIAGRAM at its initial state (t = 0) from perturbations of the --input "
                    "signals to the --output signals (block outputs, 'block.port' or 'block.port[i]'). "
                    "With --open the loops are cut at the inputs: then an output naming the same signal "
                    "gives the loop transfer, and --margins prints its stability margins.")
    linearize.add_argument("diagram", help="the diagram file (TOML)")
    linearize.add_argument("--input", action="append", required=True, metavar="SIGNAL",
                           help="signal perturbed (repeatable)")
    linearize.add_argument("--output", action="append", required=True, metavar="SIGNAL",
                           help="signal observed (repeatable)")
    linearize.add_argument("--open", action="store_true", help="cut the loops at the input signals")
    linearize.add_argument("--margins", action="store_true",
                           help="with --open: gain and phase margins of each loop (input i to output i)")
    linearize.add_argument("--bode", metavar="F.png", help="Bode plot of input i to output i")
    linearize.add_argument("--out", metavar="F.npz", help="write A, B, C, D and the signal names")
    from cosim.cli import diagram_options
    diagram_options(linearize, "override a parameter before linearizing")
    linearize.set_defaults(handler=_linearize)

    tune = subparsers.add_parser(
        "tune", help="tune block parameters (default a controller's P, I, D) to overshoot and "
                     "stationary-error limits",
        description="Search the parameters (--param, default the P, I, D gains of --block) on the "
                    "simulated closed loops of DIAGRAM (and of the other diagrams given, with the same "
                    "values: e.g. a joint move and a line move) until every step metric of their "
                    "[metrics] meets the limits; with --scenarios, the worst case over every scenario "
                    "(each candidate is one sweep). Prints the worst figures per element and writes "
                    "the tuned diagrams.")
    tune.add_argument("diagram", nargs="+", help="diagram file(s) with [metrics] of kind step")
    tune.add_argument("--block", default="controller", help="the block whose P, I, D are tuned (default controller)")
    tune.add_argument("--param", action="append", default=[], metavar="BLOCK.PARAM",
                      help="a parameter to tune instead (repeat; vectors of one length, e.g. controller.P)")
    tune.add_argument("--start", metavar="DIAGRAM", help="take the start values from this diagram file "
                      "(default the first diagram)")
    tune.add_argument("--scenarios", metavar="FILE", help="sweep specification (CSV or TOML cases, e.g. "
                      "diagrams/scenarios/workspace.toml): tune the worst case over its runs")
    tune.add_argument("--scheduler", default="sync", help="where the scenario runs execute: sync (default), "
                      "local (a Dask LocalCluster) or tcp://HOST:PORT")
    tune.add_argument("--workers", type=int, help="worker processes of --scheduler local (default one per core)")
    tune.add_argument("--overshoot", type=float, default=10.0, help="overshoot limit, %% of the step (default 10)")
    tune.add_argument("--stationary-error", type=float, default=10.0,
                      help="stationary-error limit, %% of the step (default 10)")
    tune.add_argument("--aim", type=float, default=0.5, help="fraction of each limit the search aims below "
                      "(default 0.5)")
    tune.add_argument("--step", type=float, default=0.7, help="first search step, natural-log units "
                      "(0.001 to 5; default 0.7, a factor 2; smaller from good start values)")
    tune.add_argument("--evaluations", type=int, default=150, help="rounds (simulations or sweeps) the search "
                      "may run (default 150)")
    tune.add_argument("--out", metavar="TUNED.toml", action="append", default=[],
                      help="write the diagram with the tuned values (once per diagram, in order)")
    tune.add_argument("--validate", metavar="FILE", help="sweep specification of scenarios the tuning does "
                      "not see (drawn with another seed): report the worst figures and the share of runs "
                      "meeting the limits on them")
    tune.add_argument("--worst-out", metavar="DIR", help="with --validate: write each element's worst run as "
                      "a diagram file into DIR")
    tune.add_argument("--margins", metavar="SIGNAL", help="with --validate: the worst gain and phase margins of "
                      "the loops cut at SIGNAL (e.g. controller.tau) at the initial state of the scenarios")
    tune.add_argument("--margins-on", metavar="DIAGRAM", action="append", default=[],
                      help="the diagram(s) whose scenarios --margins linearizes (default every diagram; "
                           "give those at rest at t = 0)")
    tune.add_argument("--margin-points", type=int, default=100, metavar="N",
                      help="--margins at the first N scenarios of each diagram (default 100)")
    tune.set_defaults(handler=_tune)


def _linearize(args):
    import numpy as np

    from cosim.overrides import parse_sets
    from cosim.errors import CosimError
    from cosim.loader import load
    from cosim.identify.linearize import bode_pairs, linearize_diagram

    from cosim.identify.checks import distinct
    check_files(bode=args.bode, out=args.out)
    distinct(args.input, "linearize --input")
    distinct(args.output, "linearize --output")
    diagram = load(args.diagram, parse_sets(args.set), allow_import=args.allow_import)
    sys = linearize_diagram(diagram, args.input, args.output, open_loop=args.open)
    inputs, outputs = [_typed(n) for n in sys.input_labels], [_typed(n) for n in sys.output_labels]
    print(f"{sys.nstates} states, {sys.ninputs} inputs ({', '.join(inputs)}), "
          f"{sys.noutputs} outputs ({', '.join(outputs)})")
    poles = np.sort_complex(sys.poles())
    print("poles (rad/s): " + ", ".join(f"{p.real:.5g}{p.imag:+.5g}j" if p.imag else f"{p.real:.5g}"
                                        for p in poles))
    if args.margins:
        from cosim.identify.linearize import stability_margins
        if not args.open:
            raise CosimError("linearize --margins needs --open (the loops cut at the inputs)")
        for row in stability_margins(sys):
            gain = (f"gain margin {row['gain_margin_db']:.4g} dB at {row['phase_crossover']:.4g} rad/s"
                    if np.isfinite(row["gain_margin_db"])
                    else f"gain margin inf (no phase crossover below {row['fastest']:.3g} rad/s)")
            print(f"loop at {row['loop']}: {gain}, phase margin {row['phase_margin_deg']:.4g} deg "
                  f"at {row['gain_crossover']:.4g} rad/s")
    if args.bode:
        bode_pairs(sys, args.bode, loop=args.open)
        print(f"plot written to {args.bode}")
    if args.out:
        np.savez(args.out, A=sys.A, B=sys.B, C=sys.C, D=sys.D, states=sys.state_labels,
                 inputs=sys.input_labels, outputs=sys.output_labels)
        print(f"matrices written to {args.out}")
    return 0


def check_files(**options):
    """CosimError unless each output file given (--bode, --plot: an image of a known format;
    --out) can be written: checked before anything is computed, for every identification,
    linearization and tuning command alike."""
    from cosim.cli import check_output
    for option, path in options.items():
        for item in path if isinstance(path, list) else [path] if path else []:
            if option in ("bode", "plot"):
                from matplotlib.figure import Figure
                check_output(item, f"--{option}", set(Figure().canvas.get_supported_filetypes()))
            else:
                check_output(item, f"--{option}")


def _typed(label):
    """A signal label as a person types it: 'controller:tau[1]' -> 'controller.tau[1]'."""
    return label.replace(":", ".", 1)


def _tune(args):
    import logging
    from cosim.errors import CosimError
    from cosim.identify import checks, tune, validate
    from cosim.loader import load
    from cosim.sweeps.run import Pool

    if args.out and len(args.out) != len(args.diagram):
        raise CosimError(f"tune: {len(args.diagram)} diagrams but {len(args.out)} --out files (give one per diagram)")
    check_files(out=args.out)
    if (args.worst_out or args.margins) and not args.validate:
        raise CosimError("tune: --worst-out and --margins need --validate FILE (the scenarios to report on)")
    logging.getLogger("cosim").setLevel(logging.WARNING)     # no solver notes from every simulation
    requirements = tune.Requirements(overshoot=args.overshoot, stationary_error=args.stationary_error, aim=args.aim)
    checks.tuning(requirements, args.evaluations, args.step)
    checks.distinct(args.param, "tune --param")
    params = args.param or tune.gain_paths(args.block)
    start = None
    if args.start:
        source = load(args.start)
        checks.numeric(source, params)
        start = tune.parameter_values(source, params)
    with Pool(args.scheduler, args.workers) as pool:
        result = tune.tune_diagram(args.diagram, params, requirements, max_evaluations=args.evaluations,
                                   scenarios=args.scenarios, scheduler=pool, step=args.step, start=start)
        reports = validate.validate(args.diagram, params, result.gains, args.validate, requirements, pool) \
            if args.validate else []
    verdict = "meets" if result.meets else "does NOT meet"
    scope = " on every scenario" if args.scenarios else ""
    print(f"tuned values ({result.evaluations} rounds), {verdict} overshoot <= {args.overshoot:g} % "
          f"and stationary error <= {args.stationary_error:g} %{scope}:")
    print("  " + tune.values_text(params, result.gains, load(args.diagram[0])).replace("; ", "\n  "))
    print(tune.figures_text(result.figures))
    note = "\n".join([f"worst figures{scope} ({args.scenarios or 'the diagram as written'}):"]
                     + [line.split(" (worst at")[0] for line in tune.figures_text(result.figures).splitlines()])
    if reports:
        lines = [f"validation on {args.validate}:"] + validate.report_text(reports, requirements)
        for path in (args.margins_on or args.diagram) if args.margins else ():
            rows = validate.margins(path, params, result.gains, args.validate, args.margins, args.margin_points)
            lines += validate.margins_text(path, rows)
        print("\n".join(lines))
        note += "\n" + "\n".join(lines)
        if args.worst_out:
            files = validate.write_worst(reports, params, result.gains, args.worst_out)
            print(f"{len(files)} worst cases written to {args.worst_out}")
    for source, target in zip(args.diagram, args.out):
        tune.write_tuned(source, target, params, result.gains, note=note)
        print(f"tuned diagram written to {target}")
    met = all(r["meeting"] == r["runs"] for r in reports)
    return 0 if result.meets and met else 1
