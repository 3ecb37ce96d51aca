"""A [figures] `compare` diagram (issue 24 item 12, hostile round): it must lie in the diagram's
folder (checked at load, tests/data/broken/figures_compare_*.toml), and log the figure's
signals: one that does not was a KeyError traceback after both runs; now a one-line error
before the compared diagram runs, and the first run's CSV is already written."""
import subprocess
import sys

FIGURE = ('log = ["c.y"]\n[simulation]\nt_end = 0.2\n[blocks.c]\ntype = "Constant"\n'
          '[figures]\nkind = "joint_step"\nsignal = "c.y"\nreference = "c.y"\ncompare = "other.toml"\n')
OTHER = 'log = ["d.y"]\n[simulation]\nt_end = 0.2\n[blocks.d]\ntype = "Constant"\n'


def test_a_compared_diagram_that_does_not_log_the_signals(tmp_path):
    (tmp_path / "main.toml").write_text(FIGURE)
    (tmp_path / "other.toml").write_text(OTHER)
    run = subprocess.run([sys.executable, "-m", "cosim", "run", str(tmp_path / "main.toml"), "--out",
                          str(tmp_path / "out.csv"), "--plot", str(tmp_path / "f.png")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    assert run.stderr.splitlines()[-1] == ("error: [figures] compare 'other.toml': no signal 'c.y' "
                                           "(unknown block 'c' in 'c.y' (blocks: d))")
    assert (tmp_path / "out.csv").read_text().startswith("time,c.y\n")
    assert not (tmp_path / "f.png").exists()
