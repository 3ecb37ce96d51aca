"""However `cosim sweep --workers 2` ends (it finishes with a failed run among the others,
Ctrl-C or SIGTERM while runs are in flight), no process it started is left and no temporary
folder (Dask's worker spaces, FMU folders) stays in its TMPDIR; the journal keeps every row
finished before the end (issue 24 item 7). Real processes: the command, its local cluster."""
import json
import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

MSD = "tests/sweeps/msd.toml"
ENDS = {"finished": (None, 1, None), "SIGINT": (signal.SIGINT, 130, "error: interrupted"),
        "SIGTERM": (signal.SIGTERM, 143, "error: terminated (SIGTERM)")}


def _journal(out):
    path = out / "runs.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


@pytest.mark.parametrize("end", list(ENDS))
def test_a_sweep_leaves_no_process_and_no_temporary_folder(tmp_path, end):
    sig, code, last_line = ENDS[end]
    tmp, out = tmp_path / "tmp", tmp_path / "out"
    tmp.mkdir()
    kp = [10, -1e6, 20, 30] if sig is None else [10 + k for k in range(40)]    # -1e6 blows up
    sweep = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", MSD, "--grid",
                              f"pid.kp={kp}", "--workers", "2", "--batch", "1", "--out", str(out),
                              "--quiet", "--no-plot"], env={**os.environ, "TMPDIR": str(tmp)},
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    me, seen = psutil.Process(sweep.pid), set()
    deadline = time.monotonic() + 300
    while sweep.poll() is None and not (sig and len(_journal(out)) >= 2 and len(seen) >= 2):
        assert time.monotonic() < deadline, "the sweep did not get there"
        try:
            seen |= set(me.children(recursive=True))
        except psutil.NoSuchProcess:
            break
        time.sleep(0.05)
    finished = len(_journal(out))
    if sig is not None:
        sweep.send_signal(sig)
    try:
        _, err = sweep.communicate(timeout=120)
    finally:
        sweep.kill()
    gone, alive = psutil.wait_procs(list(seen), timeout=10)
    assert alive == [] and len(seen) >= 2, (alive, seen)
    assert os.listdir(tmp) == []
    assert sweep.returncode == code, err
    rows = _journal(out)
    assert [r for r in rows if r["status"] != "ok"] == [] or sig is None
    if sig is None:
        assert len(rows) == 4 and [r["params"]["pid.kp"] for r in rows if r["status"] != "ok"] == [-1e6]
    else:
        assert len(rows) >= finished >= 2 and err.splitlines()[-1] == last_line, err
