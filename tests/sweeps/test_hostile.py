"""Hostile sweep specifications (issue 24, item 11): each refused in one `error:` line, exit 2,
before anything large is allocated or run; journals read back are checked row by row."""
import json
import os
import socket
import time

import pytest

from cosim.cli import main
from cosim.sweeps import check, run, space

MSD = "tests/sweeps/msd.toml"


def _error(capsys, *argv, out=None):
    try:
        code = main(["sweep", MSD, "--scheduler", "sync", "--quiet", "--no-plot",
                     "--out", str(out or "/dev/null/never-made")] + list(argv))
    except SystemExit as exc:            # argparse's own one-line errors
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("argv, words", [
    (["--grid", f"pid.kp={list(range(1000))}", "--grid", f"pid.kd={list(range(1000))}"],
     "the --grid axes make 1e+06 runs (at most 100000)"),
    ([f"--grid=pid.{k}={list(range(1000))}" for k in ("kp", "kd", "ki", "N")],
     "the --grid axes make 1e+12 runs (at most 100000)"),
    (["--grid", f"pid.kp={list(range(400))}", "--grid", f"pid.kd={list(range(400))}"],
     "the --grid axes make 1.6e+05 runs"),
    (["--sample", "pid.kp=uniform(1, 2)", "-n", "100000000"], "-n make 1e+08 runs"),
    (["--sample", "pid.kp=uniform(1, 2)", "-n", "1000000000000"], "-n make 1e+12 runs"),
    (["--sample", "pid.kp=uniform(1, 2)", "-n", "1e8"], "argument -n/--runs: invalid int value: '1e8'"),
    (["--sample", "pid.kp=uniform(1, 2)", "-n", "400", "--grid", f"pid.kd={list(range(400))}"],
     "the spaces together make 1.6e+05 runs"),
    (["--sample", "pid.kp=uniform(1, 2)", "-n", "2", "--seed", "-1"], "--seed must be a whole number >= 0, got -1"),
    (["--sample", "pid.kp=uniform(0, inf)", "-n", "2"], "--sample pid.kp=uniform(0, inf): inf is not a finite number"),
    (["--sample", "pid.kp=normal(40, nan)", "-n", "2"], "--sample pid.kp=normal(40, nan): nan is not a finite"),
    (["--sample", "pid.kp=uniform(-1e308, 1e308)", "-n", "2"], "inf is not a finite number"),
    (["--grid", "pid.kp=[1, 2]", "--batch", "-1"], "--batch must be a whole number >= 1, got -1"),
    (["--grid", "pid.kp=[1, 2]", "--batch", "0"], "--batch must be a whole number >= 1, got 0"),
    (["--grid", "pid.kp=[1, 2]", "--t-end", "nan"], "sweep: --t-end: 't_end' must be a finite number > 0, got nan"),
    (["--grid", "pid.kp=[1, 2]", "--t-end", "-1"], "'t_end' must be a finite number > 0, got -1.0"),
    (["--grid", "pid.kp=[1]", "--scheduler", "http://127.0.0.1:8786"], "--scheduler 'http://127.0.0.1:8786': give"),
    (["--grid", "pid.kp=[1]", "--scheduler", "tcp://"], "--scheduler 'tcp://': give local, sync"),
    (["--grid", "pid.kp=[1]", "--scheduler", "tcp://127.0.0.1"], "--scheduler 'tcp://127.0.0.1': give"),
    (["--grid", "pid.kp=[1]", "--scheduler", "tcp://127.0.0.1:99999"], "Port out of range 0-65535"),
    (["--grid", "pid.kp=[1]", "--scheduler", "tcp://127.0.0.1:80/x?y"], "give local, sync"),
    # one parameter in two places: the later value hid the earlier (kp = [1, 2] then [3] ran kp = 3)
    (["--grid", "pid.kp=[1, 2]", "--grid", "pid.kp=[3]"], "--grid pid.kp: given twice (one --grid per parameter)"),
    (["--sample", "pid.kd=uniform(1, 2)", "--sample", "pid.kd = normal(1, 1)", "-n", "2"], "--sample pid.kd: given twice"),
    (["--grid", "pid.kp=[1, 2]", "--sample", "pid.kp=uniform(1, 2)", "-n", "2"],
     "'pid.kp' is in two of --grid, --cases and --sample: give each parameter in one of them"),
], ids=lambda v: str(v)[:40])
def test_bad_specifications_are_refused_before_any_run(capsys, argv, words):
    assert words in _error(capsys, *argv)


def test_a_cases_file_too_large_a_fifo_or_a_device(tmp_path, capsys):
    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:
        fh.truncate(100 * 2**20)                    # 100 MB (sparse): refused by its size, unread
    fifo = tmp_path / "cases.csv"
    os.mkfifo(fifo)                                 # nobody writes: reading it would hang
    assert f"{big}: the cases file has 104857600 bytes (at most 16777216)" in _error(capsys, "--cases", str(big))
    assert f"{fifo}: the cases file is not a regular file" in _error(capsys, "--cases", str(fifo))
    assert "/dev/zero: the cases file is not a regular file" in _error(capsys, "--cases", "/dev/zero")
    assert "cases file not found" in _error(capsys, "--cases", str(tmp_path / "none.toml"))


@pytest.mark.parametrize("name, content, words", [
    ("nul.csv", b"pid.kp\n1\n2\x003\n", "nul.csv:3: the cases file contains a NUL byte"),
    ("latin1.csv", "pid.kp,ref.final\n1,\xe9\n".encode("latin-1"), "latin1.csv:2: the cases file is not UTF-8"),
    ("brackets.csv", b"pid.kp\n1\n[[[\n", "brackets.csv:3: pid.kp: '[[[' is not a TOML value"),
    ("table.csv", b"pid.kp\n{a = \n", "table.csv:2: pid.kp: '{a = ' is not a TOML value"),
    ("rows.csv", b"pid.kp\n" + b"1\n" * 100_001, "the rows of the cases file make 1e+05 runs"),
    ("binary.toml", b"\x89PNG\r\n\x1a\n\xff\xfe", "binary.toml:1: the cases file is not UTF-8"),
    ("factors.toml", "\n".join(f"[factors.f{k}]\ncases = [{', '.join(f'{{x = {i}}}' for i in range(100))}]"
                               for k in range(3)).encode(), "the factors of"),
    ("deep.toml", b"cases = " + b"[" * 5000 + b"]" * 5000, "values nest too deeply"),
    # tables that ran something else than they say, silently (one run of the base values for a
    # table without rows; the last of two columns; a cell beyond the header dropped)
    ("twice.csv", b"pid.kp,pid.kp\n1,2\n", "twice.csv:1: column 'pid.kp' appears twice"),
    ("unnamed.csv", b"pid.kp,\n1,\n", "unnamed.csv:1: column 2 has no name"),
    ("extra.csv", b"pid.kp\n1\n2,3\n", "extra.csv:3: 2 cells, the header has 1"),
    ("header.csv", b"pid.kp\n", "header.csv: no cases (a header of paths, then one row per run)"),
    ("blank.csv", b"\n\n", "blank.csv: no cases"),
])
def test_broken_cases_files(tmp_path, capsys, name, content, words):
    (tmp_path / name).write_bytes(content)
    err = _error(capsys, "--cases", str(tmp_path / name))
    assert words in err, err
    if name == "factors.toml":
        assert "make 1e+06 runs (at most 100000)" in err


def test_values_that_fail_every_run_are_one_error_line_also_when_quiet(tmp_path, capsys):
    err = _error(capsys, "--grid", "pid.N=[-1, -2]", out=tmp_path)
    assert err.startswith(f"error: sweep: every run failed (2 runs; their rows are in {tmp_path}), the first "
                          "with: ") and "pid" in err
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 2         # nothing computed is lost
    code = main(["sweep", MSD, "--scheduler", "sync", "--quiet", "--no-plot", "--out", str(tmp_path),
                 "--grid", "pid.N=[-1, 100]"])
    err = capsys.readouterr().err.strip()
    assert code == 1 and err.startswith("cosim: 1 of 2 runs failed, the first with: ") and "\n" not in err


def _journal(tmp_path, capsys):
    """A finished sweep of two runs into tmp_path; the lines of its journal."""
    assert main(["sweep", MSD, "--scheduler", "sync", "--quiet", "--no-plot", "--out", str(tmp_path),
                 "--grid", "pid.kp=[10, 20]"]) == 0
    capsys.readouterr()
    return (tmp_path / "runs.jsonl").read_text().splitlines()


def _rerun(tmp_path, capsys):
    return _error(capsys, "--grid", "pid.kp=[10, 20]", out=tmp_path)


@pytest.mark.parametrize("edit, words", [
    (lambda rows: rows[:1] + ["[1, 2, 3]"] + rows[1:], ":2: not a row of a sweep journal (a list, not a table)"),
    (lambda rows: rows[:1] + ["{not json"] + rows[1:], ":2: not a row of a sweep journal (Expecting"),
    (lambda rows: [json.dumps(dict(json.loads(rows[0]), run_id="../../etc"))] + rows[1:],
     ":1: not a row of a sweep journal (run_id '../../etc' is not 12 hex digits)"),
    (lambda rows: [json.dumps(dict(json.loads(rows[0]), params=[1]))] + rows[1:], "'params' is not a table"),
    (lambda rows: [json.dumps(dict(json.loads(rows[0]), status=0))] + rows[1:], "'status' is not text"),
    (lambda rows: [json.dumps(dict(json.loads(rows[0]), wall_s="fast"))] + rows[1:], "'wall_s' is 'fast'"),
    (lambda rows: [json.dumps(dict(json.loads(rows[0]), params={"pid.kp": 99.0}))] + rows[1:],
     "has other parameters than the run (an edited journal)"),
], ids=["list", "not json", "run_id", "params", "status", "wall_s", "forged"])
def test_a_journal_of_the_wrong_shape_or_forged(tmp_path, capsys, edit, words):
    rows = _journal(tmp_path, capsys)
    (tmp_path / "runs.jsonl").write_text("\n".join(edit(rows)) + "\n")
    err = _rerun(tmp_path, capsys)
    assert err.startswith(f"error: {tmp_path}/runs.jsonl") and words in err, err


def test_a_binary_journal(tmp_path, capsys):
    _journal(tmp_path, capsys)
    with open(tmp_path / "runs.jsonl", "ab") as fh:
        fh.write(b"\x00\xff" * 100)
    assert f"{tmp_path}/runs.jsonl:3: the sweep journal contains a NUL byte" in _rerun(tmp_path, capsys)
    (tmp_path / "runs.jsonl").write_bytes(b"\xff\xfe{}\n")
    assert f"{tmp_path}/runs.jsonl:1: the sweep journal is not UTF-8" in _rerun(tmp_path, capsys)


def test_a_line_cut_short_is_run_again_and_the_journal_stays_readable(tmp_path, capsys):
    rows = _journal(tmp_path, capsys)
    (tmp_path / "runs.jsonl").write_text(rows[0] + "\n" + rows[1][:25])
    for _ in range(2):             # the second rerun reads what the first wrote
        assert main(["sweep", MSD, "--scheduler", "sync", "--quiet", "--no-plot", "--out", str(tmp_path),
                     "--grid", "pid.kp=[10, 20, 30]"]) == 0
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert lines[0] == rows[0] and len(lines) == 3          # the cut line is gone, the runs after it
    assert [json.loads(line)["params"] for line in lines[1:]] == [{"pid.kp": 20}, {"pid.kp": 30}]


def test_a_closed_port_fails_within_the_connect_timeout(tmp_path, capsys, monkeypatch):
    with socket.socket() as s:           # a port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(run, "CONNECT_TIMEOUT", 1.0)
    start = time.perf_counter()
    err = _error(capsys, "--grid", "pid.kp=[1]", "--scheduler", f"tcp://127.0.0.1:{port}", out=tmp_path)
    assert time.perf_counter() - start < 20         # Dask waited 30 s by default
    assert err.startswith(f"error: --scheduler tcp://127.0.0.1:{port}: cannot reach the Dask scheduler "
                          "within 1 s ("), err


def test_the_limits_are_those_of_the_readme():
    text = open("docs/guide/sweeps.md").read() + open("docs/guide/diagrams.md").read()
    assert f"{check.MAX_RUNS:,}".replace(",", " ") in text and "16 MiB" in text and "256 MiB" in text
    assert f"{run.CONNECT_TIMEOUT:g} s" in text
    assert len(space.grid({"a.x": [1] * check.MAX_RUNS})) == check.MAX_RUNS       # the limit itself runs


def test_a_cases_file_with_a_byte_order_mark(tmp_path):
    """Excel writes one: the first path was '\\ufeffpid.kp', no such block."""
    (tmp_path / "bom.csv").write_bytes("\ufeffpid.kp\n1\n2\n".encode())
    assert space.cases(tmp_path / "bom.csv") == [{"pid.kp": 1}, {"pid.kp": 2}]
