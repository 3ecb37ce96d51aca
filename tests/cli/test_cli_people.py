"""The command line for people: every user error one `error:` line and exit 2, outputs
checked before the run, partial results kept, Ctrl-C, metrics tables, help, progress."""
import fcntl
import os
import pty
import signal
import struct
import subprocess
import sys
import termios
import textwrap
import time

import pytest

from cosim import cli

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
EXAMPLE = os.path.join(ROOT, "diagrams", "examples", "msd_pid.toml")
BROKEN = os.path.join(ROOT, "tests", "data", "broken")


def run_main(capsys, *args):
    """cosim's main() in this process: (exit code, stdout, stderr lines)."""
    try:
        code = cli.main(list(args))
    except SystemExit as exc:          # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines()


@pytest.mark.parametrize("args, words", [
    (["--plot", "x.xyz"], ["--plot x.xyz", "unknown image format 'xyz'", "png"]),
    (["--out", "/no/such/folder/x.csv"], ["--out", "the folder /no/such/folder does not exist"]),
    (["--out", "."], ["is a folder"]),
    (["--rtol=-1e-3"], ["--rtol", "'rtol' must be a finite number > 0"]),
    (["--rtol", "nan"], ["--rtol", "got nan"]),
    (["--atol", "inf"], ["--atol", "got inf"]),
    (["--max-step", "nan"], ["--max-step", "'max_step' must be > 0"]),
    (["--max-step=-1"], ["--max-step", "got -1.0"]),
    (["--output-interval=-0.1"], ["--output-interval", "got -0.1"]),
    (["--output-interval", "nan"], ["--output-interval", "got nan"]),
    (["--output-interval", "1e-12"], ["'output_interval' 1e-12 s gives 1e+13 rows", "at most"]),
    (["--t-end", "inf"], ["--t-end", "'t_end' must be a finite number > 0, got inf"]),
    (["--t-end=-1"], ["--t-end", "got -1.0"]),
    (["--set", "plant.A=" + "[" * 10000 + "]" * 10000], ["--set plant.A", "nests more than"]),
    (["--set", "ref.final={value = 1, unit = \"m\"}", "--set", "ref.unit=\"rad/s\""],
     ["block 'ref' (Step), parameter 'final'", "cannot convert 'm' to 'rad/s'"]),
    (["--bogus"], ["error: cosim: unrecognized arguments: --bogus"]),
], ids=lambda v: " ".join(v) if isinstance(v, list) and len(" ".join(v)) < 60 else None)
def test_run_errors_are_one_line_and_exit_2(capsys, tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(capsys, "run", EXAMPLE, "--quiet", *args)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("error: "), err
    for word in words:
        assert word in err[0], err[0]
    assert not os.listdir(tmp_path)           # refused before anything ran or was written


def test_other_commands_refuse_unknown_names_and_empty_diagrams(capsys):
    code, out, err = run_main(capsys, "blocks", "Foo")
    assert code == 2 and err == [err[0]] and "unknown block type 'Foo'" in err[0]
    code, out, err = run_main(capsys, "run", os.path.join(BROKEN, "no_blocks.toml"))
    assert code == 2 and "the diagram has no blocks" in err[0] and len(err) == 1
    code, out, err = run_main(capsys, "check", os.path.join(BROKEN, "type_module_missing.toml"))
    assert code == 2 and "--allow-import no_such_package" in err[0]


def test_a_failed_run_without_out_writes_its_partial_csv_and_says_where(capsys, tmp_path,
                                                                       monkeypatch):
    diagram = tmp_path / "fails.toml"
    diagram.write_text(textwrap.dedent("""
        connections = ["src.y -> f.u"]
        [simulation]
        output_interval = 0.1
        [blocks.src]
        type = "Ramp"
        [blocks.f]
        type = "Function"
        function = "tests.blocks.functions:not_finite_after_half_second"
        """))
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(capsys, "run", str(diagram), "--quiet",
                              "--allow-import", "tests.blocks")
    assert code == 2 and len(err) == 1
    assert "written to fails.partial.csv" in err[0]
    assert (tmp_path / "fails.partial.csv").read_text().startswith("time,src.y,f.y")


def test_metrics_table_with_units_and_json(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_main(capsys, "run", EXAMPLE, "--quiet", "--metrics", "--metrics-json")
    assert code == 0, err
    import json
    start = out.index("{")
    end = out.index("\n}") + 2
    values = json.loads(out[start:end])["joints"][0]
    assert set(values) >= {"stationary_error_pct", "overshoot_pct", "rise_time_s",
                           "settling_time_s"}
    table = out[end:]
    assert "step of plant.y to ref.y [m]" in table
    for head in ("stationary error %", "overshoot %", "rise time s", "settling time s",
                 "final m"):
        assert head in table
    assert f"{values['overshoot_pct']:.4g}" in table


def test_every_option_of_every_command_has_help():
    parser = cli._parser()
    missing = []

    def walk(p, path):
        for action in p._actions:
            sub = getattr(action, "choices", None)
            if isinstance(sub, dict):            # the sub-commands
                for name, child in sub.items():
                    walk(child, f"{path} {name}")
            elif not action.help:
                missing.append(f"{path} {'/'.join(action.option_strings) or action.dest}")
    walk(parser, "cosim")
    assert not missing, missing


def cosim(*args, cwd=ROOT, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "cosim", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def test_a_broken_pipe_is_one_line_not_a_traceback():
    proc = cosim("blocks")
    proc.stdout.readline()
    proc.stdout.close()                       # like `cosim blocks | head -1`
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 2
    assert "Traceback" not in err and err.strip().startswith("error: ") and "broken pipe" in err


def test_ctrl_c_writes_the_partial_csv_and_exits_130(tmp_path):
    diagram = tmp_path / "long.toml"
    diagram.write_text(textwrap.dedent("""
        connections = ["src.y -> f.u"]
        [simulation]
        t_end = 1000.0
        output_interval = 0.01
        [blocks.src]
        type = "Ramp"
        [blocks.f]
        type = "Function"
        function = "tests.blocks.functions:slow_after_marker"
        """))
    marker, out = tmp_path / "started", tmp_path / "long.csv"
    proc = cosim("run", str(diagram), "--out", str(out), env={**os.environ,
                                                               "COSIM_TEST_MARKER": str(marker)})
    deadline = time.monotonic() + 120
    while not marker.exists():
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    line = stderr.strip().splitlines()[-1]
    assert line.startswith("error: interrupted at t = ") and f"written to {out}" in line
    rows = out.read_text().splitlines()
    assert rows[0] == "time,src.y,f.y" and len(rows) > 20
    assert "Traceback" not in stderr


def test_a_progress_bar_only_on_a_terminal(tmp_path):
    diagram = tmp_path / "slow.toml"
    diagram.write_text(textwrap.dedent("""
        connections = ["src.y -> f.u", "f.y -> x.u"]
        [simulation]
        t_end = 0.5
        max_step = 0.002
        solver = "RK45"
        [blocks.src]
        type = "Ramp"
        [blocks.f]
        type = "Function"
        function = "tests.blocks.functions:slow"
        [blocks.x]
        type = "Integrator"
        """))
    proc = cosim("run", str(diagram), "--out", str(tmp_path / "slow.csv"))
    stdout, stderr = proc.communicate(timeout=120)     # 1.5 s or more: a bar would show
    assert proc.returncode == 0, stderr
    assert "simulated" not in stderr and "\r" not in stderr
    # and on a terminal it does
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))   # 100 columns
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(diagram), "--out",
                             str(tmp_path / "slow.csv")], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=slave)
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:                                # the terminal closed with the process
            break
        if not chunk:
            break
        seen += chunk
    assert proc.wait(timeout=120) == 0
    os.close(master)
    assert b"s simulated" in seen


def test_fitted_friction_parameters_carry_units(capsys, tmp_path):
    from cosim_blocks.robot.identify import friction
    data = tmp_path / "friction.csv"
    friction.write_csv(data, friction.generate("coulomb_viscous"))
    code, out, err = run_main(capsys, "identify", "friction", str(data))
    assert code == 0, err
    line = next(row for row in out.splitlines() if "4.52" in row)
    assert " N.m, b = " in line and line.count("N.m.s/rad") == 1
