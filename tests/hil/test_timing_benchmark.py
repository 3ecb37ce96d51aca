"""The HIL timing benchmark's quick mode runs against the emulator (no timing asserted)."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_hil_timing_quick_mode_reports_a_table():
    proc = subprocess.run([sys.executable, "-m", "benchmarks.hil_timing", "--quick"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [line for line in proc.stdout.splitlines() if line.startswith("| 100 |")]
    assert lines, proc.stdout
    exchanges = int(lines[0].split("|")[2])
    assert exchanges >= 90                      # 1 s at 100 Hz
    assert "highest rate held" in proc.stdout
