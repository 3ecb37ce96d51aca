"""Command-line front end of the identification and control-design tools.

``register(subparsers)`` adds ``identify friction``, ``identify friction-runs``, ``identify two-mass``,
``linearize`` and ``tune`` to the ``cosim`` command. Heavy imports happen in
the handlers so that ``cosim --help`` stays fast.
"""

import argparse


def register(subparsers):
    """Add the identify, linearize and tune commands to an argparse subparsers object."""
    identify = subparsers.add_parser("identify", help="identify friction or two-mass parameters from data")
    kinds = identify.add_subparsers(dest="identify_kind", required=True)

    friction = kinds.add_parser("friction", help="fit friction models 4.52 and 4.53 per axis",
                                description="Fit tau = a sign(w) + b w (4.52) and tau = c w (4.53) per axis "
                                            "from constant-speed data: a CSV with columns axis (1-based), "
                                            "speed (motor speed, rad/s), torque (N.m).")
    friction.add_argument("data", help="CSV file with columns axis, speed, torque")
    friction.add_argument("--plot", metavar="F.png", help="write a plot like the seed's Figures 26-28")
    friction.set_defaults(handler=_friction)

    runs = kinds.add_parser("friction-runs", help="simulate the constant-speed runs of 4.5.2 as friction data",
                            description="Drive each motor of the FlexibleRobot block (gravity off, as the "
                                        "seed's tilted robot) at the seed's constant speeds under a PI speed "
                                        "loop and write the mean torques as a CSV for `identify friction`.")
    runs.add_argument("--out", required=True, metavar="RUNS.csv", help="CSV to write (axis, speed, torque)")
    runs.add_argument("--friction", choices=("coulomb", "viscous", "seed"), default="coulomb",
                      help="the block's friction model (default coulomb, 6.1)")
    runs.add_argument("--motor-form", choices=("consistent", "seed"), default="consistent")
    runs.set_defaults(handler=_friction_runs)

    two_mass = kinds.add_parser("two-mass", help="grey-box fit of the two-mass model 4.46-4.49",
                                description="Fit (J_m, J_a, k, d, f_m) of the two-mass model to a run "
                                            "logged as a CSV with columns time (s), torque (N.m), "
                                            "speed (motor speed, rad/s).")
    two_mass.add_argument("data", help="CSV file with columns time, torque, speed")
    two_mass.add_argument("--ratio", type=float, default=0.5, help="gear ratio r, arm/motor angle (default 0.5)")
    for name, default, unit in (("J_m", 1e-4, "kg.m^2"), ("J_a", 1e-3, "kg.m^2"), ("k", 1.0, "N.m/rad"),
                                ("d", 1e-3, "N.m.s/rad"), ("f_m", 1e-4, "N.m.s/rad")):
        two_mass.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float, default=default,
                              help=f"initial guess of {name} ({unit}, default {default:g})")
    two_mass.add_argument("--plot", metavar="F.png", help="write Bode plots of the initial and fitted models")
    two_mass.set_defaults(handler=_two_mass)

    study = kinds.add_parser("sampling-study", help="the seed's 7.1 failure: two-mass fit quality against sampling",
                             description="Simulate sum-of-sines runs of a two-mass joint resonating near "
                                         "14.5 Hz, log them at each sampling rate (or jittered range low-high "
                                         "Hz) and fit the model to each log: loss and parameter error per rate.")
    study.add_argument("--rates", nargs="+", default=["1000", "200", "100", "50", "10", "8-14"],
                       help="rates in Hz, or low-high for jittered sampling (default 1000 200 100 50 10 8-14)")
    study.add_argument("--duration", type=float, default=10.0, help="length of each run, s (default 10)")
    study.set_defaults(handler=_sampling_study)

    linearize = subparsers.add_parser(
        "linearize", help="linearize a diagram around its initial state into a state-space model",
        description="Linearize DIAGRAM at its initial state (t = 0) from perturbations of the --input "
                    "signals to the --output signals (block outputs, 'block.port' or 'block.port[i]'). "
                    "With --open the loops are cut at the inputs: then an output naming the same signal "
                    "gives the loop transfer, and --margins prints its stability margins.")
    linearize.add_argument("diagram")
    linearize.add_argument("--input", action="append", required=True, metavar="SIGNAL",
                           help="signal perturbed (repeatable)")
    linearize.add_argument("--output", action="append", required=True, metavar="SIGNAL",
                           help="signal observed (repeatable)")
    linearize.add_argument("--open", action="store_true", help="cut the loops at the input signals")
    linearize.add_argument("--margins", action="store_true",
                           help="with --open: gain and phase margins of each loop (input i to output i)")
    linearize.add_argument("--bode", metavar="F.png", help="Bode plot of input i to output i")
    linearize.add_argument("--out", metavar="F.npz", help="write A, B, C, D and the signal names")
    linearize.add_argument("--set", action="append", default=[], metavar="BLOCK.PARAM=VALUE",
                           help="override a parameter before linearizing")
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
                      "(default 0.7, a factor 2; smaller from good start values)")
    tune.add_argument("--evaluations", type=int, default=150, help="rounds (simulations or sweeps) the search "
                      "may run (default 150)")
    tune.add_argument("--out", metavar="TUNED.toml", action="append", default=[],
                      help="write the diagram with the tuned values (once per diagram, in order)")
    tune.set_defaults(handler=_tune)


def _friction(args):
    from cosim.identify import friction

    data = friction.read_csv(args.data)
    fits = friction.fit_axes(data)
    print(f"{'axis':>4}  {'model':<16} {'parameters (+- standard error)':<52} {'R^2':>7}")
    for axis, by_model in fits.items():
        for model, fit in by_model.items():
            text = ", ".join(f"{n} = {v:.5g} +- {s:.2g}" for n, v, s in zip(fit.names, fit.values, fit.std_errors))
            label = "4.52 a*sign+b*w" if model == "coulomb_viscous" else "4.53 c*w"
            print(f"{axis:>4}  {label:<16} {text:<52} {fit.r_squared:7.4f}")
    if args.plot:
        friction.plot(data, fits, args.plot)
        print(f"plot written to {args.plot}")
    return 0


def _friction_runs(args):
    from cosim.identify import friction, friction_runs

    data = friction_runs.simulated_runs(friction=args.friction, motor_form=args.motor_form)
    friction.write_csv(args.out, data)
    print(f"wrote {args.out}: {sum(len(s) for s, _ in data.values())} runs on axes "
          f"{', '.join(map(str, data))}")
    return 0


def _two_mass(args):
    from cosim.identify import two_mass

    experiment = two_mass.read_csv(args.data)
    initial = two_mass.TwoMassParams(args.J_m, args.J_a, args.k, args.d, args.f_m, r=args.ratio)
    result = two_mass.fit_two_mass(experiment, args.ratio, initial)
    p = result.params
    print(f"samples {experiment.t.size}, mean sampling rate {(experiment.t.size - 1) / experiment.t[-1]:.4g} Hz")
    for name, unit in zip(two_mass.PARAMETER_NAMES, ("kg.m^2", "kg.m^2", "N.m/rad", "N.m.s/rad", "N.m.s/rad")):
        print(f"{name:>4} = {getattr(p, name):.5g} {unit}")
    print(f"resonance {two_mass.resonance_hz(p):.4g} Hz, antiresonance {two_mass.antiresonance_hz(p):.4g} Hz")
    print(f"loss (mean squared output error) {result.loss:.4g} (rad/s)^2, fit {100 * result.fit:.1f} %"
          + ("" if result.success else "  (solver did not converge)"))
    if args.plot:
        two_mass.bode_plot([initial, p], args.plot, labels=["initial guess", "fitted"])
        print(f"plot written to {args.plot}")
    return 0


def _sampling_study(args):
    from cosim.errors import CosimError
    from cosim.identify import two_mass

    rates = []
    for text in args.rates:
        try:
            rates.append(tuple(float(v) for v in text.split("-")) if "-" in text else float(text))
        except ValueError:
            raise CosimError(f"identify sampling-study --rates: '{text}' is not a rate (Hz) or a range low-high") from None
    true = two_mass.TwoMassParams()
    initial = two_mass.TwoMassParams(J_m=1e-4, J_a=2e-3, k=1.0, d=3e-3, f_m=1e-4)
    print(f"true joint: resonance {two_mass.resonance_hz(true):.3g} Hz, antiresonance "
          f"{two_mass.antiresonance_hz(true):.3g} Hz; {args.duration:g} s sum-of-sines runs, 1 % output noise")
    print(f"{'sampling':>20} {'samples':>8} {'loss (rad/s)^2':>15} {'fit %':>7} {'max parameter error %':>22}")
    for row in two_mass.sampling_study(true, rates, initial, duration=args.duration):
        print(f"{row['sampling']:>20} {row['samples']:>8} {row['loss']:>15.3g} {100 * row['fit']:>7.1f} "
              f"{100 * row['max_rel_error']:>22.3g}")
    return 0


def _linearize(args):
    import numpy as np
    import warnings

    import control
    from cosim.cli import parse_sets
    from cosim.errors import CosimError
    from cosim.loader import load
    from cosim.identify.linearize import bode_pairs, linearize_diagram

    diagram = load(args.diagram, parse_sets(args.set))
    sys = linearize_diagram(diagram, args.input, args.output, open_loop=args.open)
    print(f"{sys.nstates} states, {sys.ninputs} inputs ({', '.join(sys.input_labels)}), "
          f"{sys.noutputs} outputs ({', '.join(sys.output_labels)})")
    poles = np.sort_complex(sys.poles())
    print("poles (rad/s): " + ", ".join(f"{p.real:.5g}{p.imag:+.5g}j" if p.imag else f"{p.real:.5g}"
                                        for p in poles))
    pairs = min(sys.ninputs, sys.noutputs)
    if args.margins:
        if not args.open:
            raise CosimError("linearize --margins needs --open (the loops cut at the inputs)")
        for i in range(pairs):
            if sys.input_labels[i] != sys.output_labels[i]:
                raise CosimError(f"linearize --margins: pair {i + 1} goes from {sys.input_labels[i]} to "
                                 f"{sys.output_labels[i]}; a loop needs the same signal as input and output")
            loop = -sys[i, i]
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)     # no crossing: inf / nan
                gm, pm, _, wpc, wgc, _ = control.stability_margins(loop)
            print(f"loop at {sys.input_labels[i]}: gain margin {20 * np.log10(gm):.4g} dB at {wpc:.4g} rad/s, "
                  f"phase margin {pm:.4g} deg at {wgc:.4g} rad/s")
    if args.bode:
        bode_pairs(sys, args.bode, loop=args.open)
        print(f"plot written to {args.bode}")
    if args.out:
        np.savez(args.out, A=sys.A, B=sys.B, C=sys.C, D=sys.D, states=sys.state_labels,
                 inputs=sys.input_labels, outputs=sys.output_labels)
        print(f"matrices written to {args.out}")
    return 0


def _tune(args):
    import logging
    from cosim.errors import CosimError
    from cosim.identify import tune
    from cosim.loader import load

    if args.out and len(args.out) != len(args.diagram):
        raise CosimError(f"tune: {len(args.diagram)} diagrams but {len(args.out)} --out files (give one per diagram)")
    logging.getLogger("cosim").setLevel(logging.WARNING)     # no solver notes from every simulation
    requirements = tune.Requirements(overshoot=args.overshoot, stationary_error=args.stationary_error, aim=args.aim)
    params = args.param or tune.gain_paths(args.block)
    start = tune.parameter_values(load(args.start), params) if args.start else None
    result = tune.tune_diagram(args.diagram, params, requirements, max_evaluations=args.evaluations,
                               scenarios=args.scenarios, scheduler=args.scheduler, workers=args.workers,
                               step=args.step, start=start)
    verdict = "meets" if result.meets else "does NOT meet"
    scope = " on every scenario" if args.scenarios else ""
    print(f"tuned values ({result.evaluations} rounds), {verdict} overshoot <= {args.overshoot:g} % "
          f"and stationary error <= {args.stationary_error:g} %{scope}:")
    print("  " + tune.values_text(params, result.gains, load(args.diagram[0])).replace("; ", "\n  "))
    print(tune.figures_text(result.figures))
    note = "\n".join([f"worst figures{scope} ({args.scenarios or 'the diagram as written'}):"]
                     + [line.split(" (worst at")[0] for line in tune.figures_text(result.figures).splitlines()])
    for source, target in zip(args.diagram, args.out):
        tune.write_tuned(source, target, params, result.gains, note=note)
        print(f"tuned diagram written to {target}")
    return 0 if result.meets else 1
