"""`cosim export-fmu DIAGRAM [--block B | --subsystem S | --blocks a,b,c | --all]`: blocks of a
diagram (one block, a subsystem with its interface, several blocks or the whole diagram)
composed from their C code into one native FMU. Registered into the `cosim` command by
`register(subparsers)`; nothing heavy is imported before the command runs."""


def register(subparsers):
    p = subparsers.add_parser(
        "export-fmu", help="export a block, a subsystem or a whole diagram as a native FMU",
        description="Build a native FMU (C compiled with gcc, no Python needed to run it) of blocks of a "
                    "diagram, composed from their C code in the engine's evaluation order, with their "
                    "parameters as set in the diagram.")
    p.add_argument("diagram", help="diagram file (TOML)")
    choice = p.add_mutually_exclusive_group(required=True)
    choice.add_argument("--block", help="one block (inside subsystems: sub/inner)")
    choice.add_argument("--subsystem", help="a subsystem, with its declared inputs and outputs")
    choice.add_argument("--blocks", help="several blocks, comma separated: their wires to the rest "
                                         "become the FMU's inputs and outputs")
    choice.add_argument("--all", action="store_true", help="the whole diagram (outputs: its logged signals)")
    p.add_argument("--out", help="FMU file to write (default: fmus/build/<block or diagram>.fmu)")
    p.add_argument("--fmi", choices=("2", "3"), default="2", help="FMI version (default 2)")
    p.add_argument("--interface", choices=("me", "cs", "both"), default="both",
                   help="Model Exchange, Co-Simulation or both in one FMU (default both)")
    from cosim.cli import diagram_options
    diagram_options(p, "override a parameter before exporting (a TOML value)")
    p.set_defaults(handler=_export_fmu)


def _export_fmu(args):
    import os

    import cosim
    from cosim.cli import check_output
    from cosim.overrides import parse_sets
    from cosim.diagram import Subsystem
    from cosim.fmi.export import ExportError, block_c_model, export_blocks, export_fmu, find_block

    if args.out is not None:      # the default folder fmus/build/ is made; a given one must exist
        if not args.out:
            raise ExportError("--out: an empty path (name the FMU file to write)")
        check_output(args.out, "--out")
    diagram = cosim.load(args.diagram, parse_sets(args.set), allow_import=args.allow_import)
    kinds = {"me": "Model Exchange", "cs": "Co-Simulation", "both": "Model Exchange and Co-Simulation"}
    stem = os.path.splitext(os.path.basename(args.diagram))[0]
    if args.block:
        block = find_block(diagram, args.block)
        if block is None:
            raise ExportError(f"{args.diagram}: no block named {args.block!r} in the diagram")
        if isinstance(block, Subsystem):
            raise ExportError(f"{args.diagram}: {args.block!r} is a subsystem: use --subsystem")
        if getattr(block, "c_model", None) is not None:   # a block with its own FMU model (the robot)
            model = block_c_model(block, args.block, where=args.diagram)
            out = args.out or os.path.join("fmus", "build", f"{model.name}.fmu")
            path = export_fmu(model, out, int(args.fmi), args.interface)
            print(f"wrote {path} (FMI {args.fmi}.0, {kinds[args.interface]}, model {model.name})")
            return 0
        blocks, label = [args.block], args.block.replace("/", "_")
    elif args.subsystem:
        if not isinstance(diagram.blocks.get(args.subsystem), Subsystem):
            raise ExportError(f"{args.diagram}: no subsystem named {args.subsystem!r} in the diagram")
        blocks, label = [args.subsystem], args.subsystem
    elif args.blocks:
        blocks, label = _block_list(args.blocks), stem
    else:
        blocks, label = None, stem
    out = args.out or os.path.join("fmus", "build", f"{label}.fmu")
    path = export_blocks(diagram, blocks, out, args.fmi, args.interface)
    print(f"wrote {path} (FMI {args.fmi}.0, {kinds[args.interface]}, "
          f"{'the whole diagram' if blocks is None else ', '.join(blocks)})")
    return 0


def _block_list(text):
    """--blocks a,b,c as names, each given once (ExportError for an empty or repeated name)."""
    from cosim.fmi.export import ExportError
    names = [b.strip() for b in text.split(",")]
    for k, name in enumerate(names):
        if not name:
            raise ExportError(f"--blocks {text!r}: an empty block name")
        if name in names[:k]:
            raise ExportError(f"--blocks {text!r}: block '{name}' is given twice")
    return names
