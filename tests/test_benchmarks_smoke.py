"""The benchmark suite's smoke mode runs, every installed implementation agrees (no timing)."""
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BUDGET_S = 400           # generous: the quick mode takes ~60 s on 2 idle cores (sympy lambdify included)
AGREEMENT_DEG = 0.01


def _table_rows(text):
    """Rows of the main table: {column: cell} per implementation."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| implementation |"))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):         # the table ends at the first other line
            break
        rows.append(dict(zip(header, (c.strip() for c in line.strip("|").split("|")))))
    return rows


def test_quick_mode_runs_and_agrees(tmp_path):
    out = tmp_path / "results.md"
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--quick", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=BUDGET_S,
                          env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = out.read_text()
    assert text == proc.stdout
    rows = _table_rows(text)
    ran = [r for r in rows if r["median wall (s)"] != "-"]
    names = {r["implementation"] for r in ran}
    assert {"(b) numpy + scipy RK45, M C G lambdified", "(c) python-control",
            "(l) hand-compiled limit: one numba loop, analytic Jacobian, LSODA"} <= names
    for r in ran:
        assert float(r["final qa vs reference (deg)"]) <= AGREEMENT_DEG, r
        assert int(r["rhs calls"]) > 0, r
    for r in rows:
        if r["median wall (s)"] == "-":
            assert r["note"].startswith("skipped:"), r
    assert re.search(r"^- machine: \d+ cores", text, re.M)
    assert "## Cost per block per call" in text
    assert "## Sweeps on Dask" in text and "sweep, LocalCluster 2 workers" in text
    assert "## Co-Simulation coupling: accuracy against wall time" in text
    assert re.search(r"^\| two-mass oscillator \| implicit, Newton \| 5 \| \d", text, re.M)
