"""`cosim sweep DIAGRAM`: run a diagram over a parameter space (imports only argparse at top)."""


def register(subparsers):
    """Add the sweep command to an argparse subparsers object."""
    p = subparsers.add_parser(
        "sweep", help="run a diagram over a grid, a table of cases or random samples (on Dask)",
        description="Run DIAGRAM once per point of a parameter space: --grid axes multiply, --cases adds "
                    "a table of cases, --sample draws -n random runs; all combine as a product. Each run "
                    "records its parameters, every [metrics] figure, its status and wall time. Writes "
                    "OUT/runs.parquet, OUT/runs.csv and OUT/sweep.png; a rerun into the same OUT skips "
                    "the runs already done. Parameter paths: block.param, block.param[i] (1-based), "
                    "block.param.key (a key of a table parameter such as robot.scales.m2).")
    p.add_argument("diagram", help="the diagram file (TOML) to run for every case")
    p.add_argument("--grid", action="append", default=[], metavar="PATH=[V1, V2, ...]",
                   help="a grid axis, values as a TOML list (repeat: the axes multiply)")
    p.add_argument("--cases", metavar="FILE", help="a table of cases: CSV (a header of paths) or TOML "
                   "(cases = [{...}] or [factors.NAME] tables)")
    p.add_argument("--sample", action="append", default=[], metavar="PATH=DIST",
                   help="a random parameter: uniform(lo, hi), normal(mean, std) or choice(a, b, ...)")
    p.add_argument("-n", "--runs", type=int, help="number of random samples (with --sample)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random samples (default 0)")
    p.add_argument("--scheduler", default="local", help="local (a Dask LocalCluster, the default), sync "
                   "(this process) or the address of a running scheduler, tcp://HOST:PORT")
    p.add_argument("--workers", type=int, help="worker processes of the local cluster (default one per core)")
    p.add_argument("--batch", type=int, help="runs per Dask task (default: about eight tasks per worker, <= 64)")
    p.add_argument("--out", default="sweep", help="output folder (default ./sweep)")
    p.add_argument("--signals", action="store_true", help="also save every run's logged signals "
                   "(OUT/signals/RUN_ID.csv)")
    p.add_argument("--t-end", type=float, help="simulated duration of every run (s)")
    p.add_argument("--no-plot", action="store_true", help="do not draw OUT/sweep.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(handler=_sweep)


def _sweep(args):
    import logging
    import sys
    from cosim.overrides import parse_sets
    from cosim.errors import CosimError
    from cosim.sweeps import sweep

    logging.getLogger("cosim").setLevel(logging.WARNING)
    axes, drawn = set(), set()
    grid = parse_sets([_as_set(g, "--grid", axes) for g in args.grid]) or None
    sample = parse_sets([_as_set(s, "--sample", drawn) for s in args.sample]) or None
    if sample and not args.runs:
        raise CosimError("--sample needs the number of runs: -n N")
    if args.runs and not sample:
        raise CosimError("-n is the number of --sample runs: give at least one --sample PATH=DIST")
    if not (grid or sample or args.cases):
        raise CosimError("sweep: give a parameter space: --grid, --cases or --sample")
    options = {"t_end": args.t_end} if args.t_end is not None else {}
    result = sweep(args.diagram, grid=grid, cases=args.cases, sample=sample, n=args.runs, seed=args.seed,
                   scheduler=args.scheduler, workers=args.workers, batch=args.batch, out=args.out,
                   signals=args.signals, options=options, progress=False if args.quiet else None,
                   plot=not args.no_plot)
    if not args.quiet:
        print(result.summary())
        print("wrote " + ", ".join(result.files), file=sys.stderr)
    failed = result.failed
    if failed and len(failed) == len(result.rows):       # a mistake that no run survives
        raise CosimError(f"sweep: every run failed ({len(failed)} runs; their rows are in "
                         f"{args.out}), the first with: {failed[0]['status']}")
    if failed and args.quiet:
        print(f"cosim: {len(failed)} of {len(result.rows)} runs failed, the first with: "
              f"{failed[0]['status']}", file=sys.stderr)
    return 0 if not failed else 1


def _as_set(item, option, given):
    """item, checked to be PATH=VALUES with a PATH not in `given` (the option's paths so far)."""
    from cosim.errors import CosimError
    if "=" not in item:
        raise CosimError(f"{option} {item!r}: write PATH=VALUES")
    path = item.partition("=")[0].strip()
    if path in given:
        raise CosimError(f"{option} {path}: given twice (one {option} per parameter)")
    given.add(path)
    return item
