"""Hostile specifications of tune, linearize and identify (issue 24, item 15): each one `error:`
line naming the option, exit 2, before any search or simulation runs."""
import pytest

from cosim.cli import main

MSD = "tests/sweeps/msd.toml"
TUNE = ["tune", MSD, "--block", "pid", "--param", "pid.kp"]
LINEARIZE = ["linearize", MSD, "--input", "pid.y", "--output", "plant.y"]


def _error(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("extra, message", [
    (["--aim", "0"], "tune --aim must be a finite number > 0 and <= 1, got 0.0"),
    (["--aim", "-0.5"], "tune --aim must be a finite number > 0 and <= 1, got -0.5"),
    (["--aim", "2"], "tune --aim must be a finite number > 0 and <= 1, got 2.0"),
    (["--overshoot", "-5"], "tune --overshoot must be a finite number > 0, got -5.0"),
    (["--overshoot", "0"], "tune --overshoot must be a finite number > 0, got 0.0"),
    (["--overshoot", "nan"], "tune --overshoot must be a finite number > 0, got nan"),
    (["--stationary-error", "inf"], "tune --stationary-error must be a finite number > 0, got inf"),
    (["--evaluations", "1000000000"], "tune --evaluations must be a whole number from 0 to 10000, got 1000000000"),
    (["--evaluations", "-1"], "tune --evaluations must be a whole number from 0 to 10000, got -1"),
    (["--step", "inf"], "tune --step must be a finite number >= 0.001 and <= 5, got inf"),
    (["--step", "-1"], "tune --step must be a finite number >= 0.001 and <= 5, got -1.0"),
    (["--step", "1e-300"], "tune --step must be a finite number >= 0.001 and <= 5, got 1e-300"),
    (["--step", "0.0009"], "tune --step must be a finite number >= 0.001 and <= 5, got 0.0009"),
    (["--param", "ref.unit"], "tune ref.unit: '' is not a number or a vector of numbers"),
    (["--param", "pid.kp"], "tune --param pid.kp: given twice"),      # a second search dimension
    (["--out", "/nonexistent/cosim-test/tuned.toml"], "--out /nonexistent/cosim-test/tuned.toml: the folder /nonexistent/cosim-test does not exist"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_a_tune_specification_is_checked_before_the_search(capsys, extra, message):
    assert message in _error(capsys, TUNE + extra)


def test_a_negative_start_value_cannot_be_searched_on_logarithms(tmp_path, capsys):
    (tmp_path / "neg.toml").write_text(open(MSD).read().replace("kp = 40.0", "kp = -40.0"))
    err = _error(capsys, ["tune", str(tmp_path / "neg.toml"), "--param", "pid.kp"])
    assert err == (f"error: {tmp_path}/neg.toml: tune pid.kp: start value -40 is not a finite number >= 0 "
                   "(the search runs on logarithms)")


def test_the_python_api_follows_the_same_rule():
    from cosim.errors import CosimError
    from cosim.identify import tune
    with pytest.raises(CosimError, match="tune --evaluations must be a whole number from 0 to 10000"):
        tune.tune_diagram(MSD, ["pid.kp"], max_evaluations=10**9)
    with pytest.raises(CosimError, match="tune torque_limit must be a finite number > 0, got nan"):
        tune.tune_diagram(MSD, ["pid.kp"], tune.Requirements(torque_limit=float("nan")))


@pytest.mark.parametrize("extra, message", [
    (["--bode", "bode.xyz"], "--bode bode.xyz: unknown image format 'xyz' (one of "),
    (["--bode", "/nonexistent/cosim-test/bode.png"], "--bode /nonexistent/cosim-test/bode.png: the folder /nonexistent/cosim-test does not exist"),
    (["--out", "/nonexistent/cosim-test/m.npz"], "--out /nonexistent/cosim-test/m.npz: the folder /nonexistent/cosim-test does not exist"),
    (["--input", "pid.y"], "linearize --input pid.y: given twice"),     # a second, identical column
    (["--output", "plant.y"], "linearize --output plant.y: given twice"),
])
def test_linearize_outputs_are_checked_first(capsys, extra, message):
    assert message in _error(capsys, LINEARIZE + extra)


@pytest.mark.parametrize("argv, message", [
    (["two-mass", "x.csv", "--ratio", "nan"], "identify two-mass --ratio must be a finite number > 0, got nan"),
    (["two-mass", "x.csv", "--k", "-1"], "identify two-mass --k must be a finite number > 0, got -1.0"),
    (["two-mass", "x.csv", "--d", "inf"], "identify two-mass --d must be a finite number >= 0, got inf"),
    (["two-mass", "x.csv", "--plot", "fit.bmpx"], "--plot fit.bmpx: unknown image format 'bmpx'"),
    (["friction", "x.csv", "--plot", "/nonexistent/cosim-test/f.png"], "--plot /nonexistent/cosim-test/f.png: the folder /nonexistent/cosim-test"),
    (["friction-runs", "--out", "/nonexistent/cosim-test/r.csv"], "--out /nonexistent/cosim-test/r.csv: the folder /nonexistent/cosim-test"),
    (["sampling-study", "--duration", "1e9"],
     "identify sampling-study --duration must be a finite number > 0 and <= 1000, got 1000000000.0"),
    (["sampling-study", "--rates", "1e12"],
     "identify sampling-study --rates 1e12 must be a finite number > 0 and <= 1e+06, got 1000000000000.0"),
    (["sampling-study", "--rates", "nan"], "identify sampling-study --rates nan must be a finite number"),
    (["sampling-study", "--rates", "14-8"], "'14-8' is not a range low-high with low < high"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_identify_specifications_follow_the_same_rule(capsys, argv, message):
    assert message in _error(capsys, ["identify"] + argv)
