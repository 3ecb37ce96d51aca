"""The `cosim hil-emulator` command: arguments and handler (heavy imports inside)."""

import argparse


def add_arguments(parser):
    """Add the emulator's options to an argparse parser."""
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1, loopback only)")
    parser.add_argument("--port", type=int, default=5020, help="TCP port (default 5020)")
    parser.add_argument("--backlash-deg", type=float, default=0.0, metavar="B",
                        help="total backlash of each gear, deg on the arm side (default 0; "
                             "the seed reports about 5)")
    parser.add_argument("--update-hz", type=float, default=100.0, metavar="F",
                        help="refresh rate of the host-visible measurements (default 100; "
                             "the seed's LabVIEW: --update-hz 11 --jitter 0.27)")
    parser.add_argument("--jitter", type=float, default=0.0, metavar="J",
                        help="relative spread of each refresh interval, uniform in "
                             "[1-J, 1+J] times 1/F (default 0)")
    parser.add_argument("--watchdog-s", type=float, default=0.5, metavar="T",
                        help="stop the axes when the heartbeat stalls longer than T s "
                             "(default 0.5)")
    parser.add_argument("--qa0", type=float, nargs=3, default=[0.0, 0.0, 0.0],
                        metavar=("QA1", "QA2", "QA3"),
                        help="initial arm angles, rad (default 0 0 0)")
    parser.add_argument("--speed-deg-s", type=float, default=60.0,
                        help="speed limit of each axis' motion profile, deg/s of the joint "
                             "(the motor turns 1/n = 2 times faster; default 60, as in the "
                             "seed's 6.3.1)")
    parser.add_argument("--servo-hz", type=float, default=10000.0,
                        help="rate of the axes' position loops (default 10000)")
    parser.add_argument("--motor-form", choices=["consistent", "seed"], default="consistent",
                        help="plant motor equation: physical, or Appendix C's literal form")
    parser.add_argument("--friction", choices=["viscous", "coulomb", "seed"],
                        default="viscous", help="plant friction: 6.2, 6.1 or Appendix C's")
    parser.add_argument("--seed", type=int, default=0, help="seed of the refresh jitter")
    parser.add_argument("--duration-s", type=float, default=0.0,
                        help="stop after this many seconds (default 0: until interrupted)")
    parser.add_argument("--log-level", default="info",
                        choices=["debug", "info", "warning", "error"],
                        help="how much the emulator logs")


def _run(args):
    from cosim_blocks.robot.axes.emulator import run

    return run(args)


def register(subparsers):
    """Add `hil-emulator` to the `cosim` command's subparsers."""
    parser = subparsers.add_parser(
        "hil-emulator", help="emulate the NI cRIO-9022 and its three NI 9514 axes over "
        "Modbus/TCP")
    add_arguments(parser)
    parser.set_defaults(handler=_run)
    return parser
