"""HIL loop timing against the emulator process (issue 5 item 6): the period jitter (median,
p99, max) and missed deadlines at 100 Hz over 10 s, and the highest rate the loop holds.

    python -m benchmarks.hil_timing [--quick]
"""
import argparse
import tempfile
from pathlib import Path

import numpy as np

import cosim
from cosim_blocks.sources import Constant
from cosim.hil.block import HIL
from cosim_blocks.robot.axes import NI_AXES_MAP
from cosim_blocks.robot.axes.process import Emulator

RATES = (100.0, 200.0, 500.0, 1000.0, 2000.0)


def timing(port, rate, duration):
    """Run a HIL block holding the axes at rest for `duration` s at `rate` Hz; its timing."""
    diagram = cosim.Diagram(f"hil timing {rate:g} Hz")
    diagram.add(Constant("setpoint", value=[0.0, 0.0, 0.0], unit="rad"))
    hil = diagram.add(HIL("hil", map=NI_AXES_MAP, port=port, rate=rate))
    diagram.connect("setpoint.y", "hil.qm_ref")
    diagram.log("hil.qm", "hil.period", "hil.late")
    diagram.simulate(t_end=duration)
    return hil.timing()


def holds(stats, rate):
    """The loop holds a rate when under 1 % of its hits are late and p99 stays within 2 periods."""
    return stats["late"] <= 0.01 * stats["count"] and stats["p99"] <= 2.0 / rate


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 s runs (CI smoke mode)")
    args = parser.parse_args(argv)
    duration = 1.0 if args.quick else 10.0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        emu = Emulator(Path(tmp), args=("--watchdog-s", "2"))
        try:
            base = timing(emu.port, 100.0, duration)
            rows.append((100.0, base))
            best = 100.0 if holds(base, 100.0) else None
            for rate in RATES[1:]:
                stats = timing(emu.port, rate, min(duration, 2.0))
                rows.append((rate, stats))
                if not holds(stats, rate):
                    break
                best = rate
        finally:
            emu.kill()
    lines = ["| rate (Hz) | exchanges | median period (ms) | p99 (ms) | max (ms) | late |",
             "|---|---|---|---|---|---|"]
    for rate, s in rows:
        lines.append(f"| {rate:g} | {s['count']} | {s['median'] * 1e3:.3f} | {s['p99'] * 1e3:.3f} | "
                     f"{s['max'] * 1e3:.3f} | {s['late']} |")
    print("\n".join(lines))
    print(f"\nhighest rate held (under 1 % late, p99 within 2 periods): "
          f"{'none' if best is None else f'{best:g} Hz'}")
    return 0 if np.isfinite(rows[0][1].get("median", np.nan)) else 1


if __name__ == "__main__":
    raise SystemExit(main())
