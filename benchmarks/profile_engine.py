"""Where the engine spends its time on one warm simulate call (cProfile).

    python -m benchmarks.profile_engine [DIAGRAM] [--t-end S] [--solver NAME] [--top N]

Default diagram: diagrams/joint_step_noff.toml. Prints the functions with the most own time.
"""
import argparse
import cProfile
import io
import pstats

from .impl_engine import DIAGRAMS


def profile(path, t_end=None, top=25, **options):
    """Text of the cProfile table of one warm `simulate` of the diagram at `path`."""
    from cosim.loader import load
    diagram = load(path)
    diagram.simulate(t_end=t_end, **options)             # warm: numba caches loaded
    profiler = cProfile.Profile()
    profiler.enable()
    result = diagram.simulate(t_end=t_end, **options)
    profiler.disable()
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out)
    stats.sort_stats("tottime").print_stats(top)
    return f"solver {result.info.get('solver')}, {len(result.time)} recorded points\n" + out.getvalue()


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks.profile_engine")
    parser.add_argument("diagram", nargs="?", default=str(DIAGRAMS["joint step"]))
    parser.add_argument("--t-end", type=float)
    parser.add_argument("--solver")
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args(argv)
    options = {"solver": args.solver} if args.solver else {}
    print(profile(args.diagram, args.t_end, args.top, **options))


if __name__ == "__main__":
    main()
