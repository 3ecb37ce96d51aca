"""Command-line front end of the identification and control-design tools.

``register(subparsers)`` adds ``identify friction``, ``identify two-mass``,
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


def main(argv=None):
    """Run these commands on their own (the cosim CLI wires them in with register)."""
    parser = argparse.ArgumentParser(prog="cosim")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.handler(args)
