"""python -m cosim_blocks.robot.console: the same as `cosim console`."""
import argparse
import sys

from cosim.errors import CosimError

from .cli import HELP, add_arguments, run


def main(argv=None):
    parser = argparse.ArgumentParser(prog="cosim console", description=HELP)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
