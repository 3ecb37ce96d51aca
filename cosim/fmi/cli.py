"""`cosim export-fmu DIAGRAM --block NAME`: a block that gives C code of itself (the robot
plant) as a native FMU. Registered into the `cosim` command by `register(subparsers)`; nothing
heavy is imported before the command runs."""


def register(subparsers):
    p = subparsers.add_parser(
        "export-fmu", help="export a block of a diagram (e.g. the robot plant) as a native FMU",
        description="Build a native FMU (C compiled with gcc, no Python needed to run it) of a diagram's "
                    "block that gives C code of itself, with its parameters as set in the diagram.")
    p.add_argument("diagram", help="diagram file (TOML)")
    p.add_argument("--block", required=True, help="name of the block (inside subsystems: sub/inner)")
    p.add_argument("--out", help="FMU file to write (default: fmus/build/<block>.fmu)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    p.add_argument("--interface", choices=("me", "cs", "both"), default="both",
                   help="Model Exchange, Co-Simulation or both in one FMU (default both)")
    p.add_argument("--set", action="append", default=[], metavar="BLOCK.PARAM=VALUE",
                   help="override a parameter before exporting (a TOML value)")
    p.set_defaults(handler=_export_fmu)


def _export_fmu(args):
    import os

    import cosim
    from cosim.cli import parse_sets
    from cosim.fmi.export import block_c_model, export_fmu, find_block

    diagram = cosim.load(args.diagram, parse_sets(args.set))
    model = block_c_model(find_block(diagram, args.block), args.block, where=args.diagram)
    out = args.out or os.path.join("fmus", "build", f"{model.name}.fmu")
    path = export_fmu(model, out, args.fmi, args.interface)
    kinds = {"me": "Model Exchange", "cs": "Co-Simulation", "both": "Model Exchange and Co-Simulation"}
    print(f"wrote {path} (FMI {args.fmi}.0, {kinds[args.interface]}, model {model.name})")
    return 0
