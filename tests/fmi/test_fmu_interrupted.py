"""`cosim run` of a diagram with an FMU ended by Ctrl-C or SIGTERM while it runs: one error
line, the rows so far written, the FMU's unpacked folder removed, no process left (issue
24 item 7). The FMU is compiled by the test (tests/fmi/cfmu.py)."""
import os
import shutil
import signal
import subprocess
import sys
import time

import psutil
import pytest

from tests.fmi.cfmu import build
from tests.fmi.test_hostile_fmu import GAIN_C, GAIN_VARS

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


@pytest.fixture(scope="module")
def gain(tmp_path_factory):
    return build(tmp_path_factory.mktemp("gain"), "Gain", 2, GAIN_C, GAIN_VARS,
                 experiment='<DefaultExperiment stepSize="0.1"/>')


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "error: interrupted at t = "),
                                             (signal.SIGTERM, 143, "error: interrupted at t = ")])
def test_an_fmu_run_ended_by_a_signal_leaves_nothing(gain, tmp_path, sig, code, line):
    diagram = tmp_path / "d.toml"            # 5e7 steps: seconds on the compiled path
    diagram.write_text(f'connections = ["c.y -> f.u"]\nlog = ["f.y"]\n[simulation]\n'
                       f't_end = 1e6\noutput_interval = 1.0\n[blocks.f]\ntype = "FMU"\n'
                       f'path = "{gain}"\nstep = 0.02\n[blocks.c]\ntype = "Constant"\nvalue = 1.0\n')
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    run = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(diagram), "--out",
                            str(tmp_path / "out.csv")], env={**os.environ, "TMPDIR": str(tmp)},
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 120
    while not os.listdir(tmp):              # the FMU is unpacked: the run is under way
        assert run.poll() is None and time.monotonic() < deadline, run.communicate()
        time.sleep(0.05)
    time.sleep(1.0)
    children = psutil.Process(run.pid).children(recursive=True)
    run.send_signal(sig)
    try:
        _, err = run.communicate(timeout=60)
    finally:
        run.kill()
    assert run.returncode == code, err
    errors = [x for x in err.splitlines() if x.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(line) and "Traceback" not in err, err
    assert os.listdir(tmp) == []
    assert psutil.wait_procs(children, timeout=10)[1] == []
    rows = (tmp_path / "out.csv").read_text().splitlines()
    assert rows[0] == "time,f.y" and len(rows) > 2 and rows[-1].endswith(",2.0")
