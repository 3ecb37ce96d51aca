"""Sweeps in this process: the table, failed runs, resuming, plots, the command line."""
import json

import pyarrow.csv
import pyarrow.parquet
import pytest

import cosim
from cosim.metrics import compute
from cosim.cli import main

MSD = "tests/sweeps/msd.toml"


def test_a_grid_sweep_writes_one_table_with_parameters_metrics_status_and_time(tmp_path):
    result = cosim.sweep(MSD, grid={"pid.kp": [10.0, 40.0], "pid.kd": [2.0, 8.0]}, scheduler="sync",
                         out=tmp_path, progress=False)
    assert [f.rsplit("/", 1)[1] for f in result.files] == ["runs.parquet", "runs.csv", "sweep.png"]
    table = pyarrow.parquet.read_table(tmp_path / "runs.parquet").to_pylist()
    assert len(table) == 4 and [row["run"] for row in table] == [0, 1, 2, 3]
    assert (table[1]["pid.kp"], table[1]["pid.kd"]) == (10.0, 8.0)
    assert all(row["status"] == "ok" and row["wall_s"] > 0 for row in table)
    csv_rows = pyarrow.csv.read_csv(tmp_path / "runs.csv").to_pylist()
    assert [r["joints.overshoot_pct[1]"] for r in csv_rows] == pytest.approx([r["joints.overshoot_pct[1]"]
                                                                              for r in table])
    # each row's metrics are those of a plain run with the same parameters
    plain = cosim.load(MSD, {"pid.kp": 40.0, "pid.kd": 2.0}).simulate()
    expected = compute(plain, cosim.load(MSD).metrics)["joints"][0]
    assert table[2]["joints.overshoot_pct[1]"] == pytest.approx(expected["overshoot_pct"], rel=1e-9)
    assert table[2]["joints.stationary_error_pct[1]"] == pytest.approx(expected["stationary_error_pct"], rel=1e-9)
    worst_value, worst_row = result.worst()["joints.overshoot_pct[1]"]
    assert worst_value == max(r["joints.overshoot_pct[1]"] for r in table)
    assert "worst cases:" in result.summary() and f"{worst_value:.6g}" in result.summary()


def test_a_failed_run_is_a_row_with_its_error_and_the_sweep_goes_on(tmp_path):
    result = cosim.sweep(MSD, grid={"pid.N": [100.0, -1.0, 50.0]}, scheduler="sync", out=tmp_path, progress=False)
    status = [row["status"] for row in result.rows]
    assert status[0] == status[2] == "ok"
    assert "pid" in status[1] and "\n" not in status[1]
    assert "1 failed" in result.summary()


def test_a_rerun_into_the_same_folder_skips_the_runs_done(tmp_path):
    first = cosim.sweep(MSD, grid={"pid.kp": [10.0, 20.0]}, scheduler="sync", out=tmp_path, progress=False)
    journal = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert len(journal) == 2
    second = cosim.sweep(MSD, grid={"pid.kp": [10.0, 20.0, 30.0]}, scheduler="sync", out=tmp_path, progress=False)
    journal = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert len(journal) == 3                                   # only the new run was run and recorded
    assert [r["wall_s"] for r in second.rows[:2]] == [r["wall_s"] for r in first.rows]
    assert json.loads(journal[-1])["params"] == {"pid.kp": 30.0}
    # a line cut short by a killed sweep is run again
    (tmp_path / "runs.jsonl").write_text("\n".join(journal[:2]) + "\n" + journal[2][:20])
    third = cosim.sweep(MSD, grid={"pid.kp": [10.0, 20.0, 30.0]}, scheduler="sync", out=tmp_path, progress=False)
    assert len(third.rows) == 3 and third.rows[2]["wall_s"] != second.rows[2]["wall_s"]


def test_monte_carlo_samples_and_signals(tmp_path):
    result = cosim.sweep(MSD, sample={"pid.ki": "normal(20, 1)", "pid.kp": "uniform(20, 40)"}, n=6, seed=3,
                         scheduler="sync", out=tmp_path, signals=True, progress=False)
    assert len(result.rows) == 6 and not result.failed
    saved = sorted(p.name for p in (tmp_path / "signals").iterdir())
    assert saved == sorted(f"{r['run_id']}.csv" for r in result.rows)
    assert cosim.Result.from_csv(tmp_path / "signals" / saved[0]).columns == ["ref.y", "plant.y", "pid.y"]
    again = cosim.sweep(MSD, sample={"pid.ki": "normal(20, 1)", "pid.kp": "uniform(20, 40)"}, n=6, seed=3,
                        scheduler="sync", progress=False)
    assert [r["params"] for r in again.rows] == [r["params"] for r in result.rows]


def test_the_plots_of_a_grid_a_two_parameter_heat_map_and_a_monte_carlo(tmp_path):
    import matplotlib.image
    from cosim.sweeps.plots import draw
    rows = cosim.sweep(MSD, grid={"pid.kp": [10.0, 40.0], "pid.kd": [2.0, 8.0]}, scheduler="sync",
                       progress=False).rows
    for kind, grid, sampled in (("heat", {"pid.kp": [10.0, 40.0], "pid.kd": [2.0, 8.0]}, False),
                                ("line", None, False), ("hist", None, True)):
        path = draw(rows, str(tmp_path / f"{kind}.png"), grid=grid, sampled=sampled)
        assert matplotlib.image.imread(path).shape[0] > 100


def test_the_command_line_sweeps_and_prints_the_worst_cases(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["sweep", MSD, "--grid", "pid.kp=[10, 40]", "--sample", "pid.kd=uniform(2, 8)", "-n", "2",
                 "--scheduler", "sync", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "4 runs: 4 ok, 0 failed" in text and "joints.overshoot_pct[1]" in text
    assert (out / "runs.parquet").exists() and (out / "sweep.png").exists()


@pytest.mark.parametrize("argv, message", [
    (["--grid", "pid.kq=[1, 2]"], "block 'pid' has no parameter 'kq'"),
    (["--grid", "pid.kp=3"], "non-empty list"),
    (["--sample", "pid.kp=uniform(1, 2)"], "-n N"),
    ([], "give a parameter space"),
    (["--grid", "pid.kp=[1]", "--scheduler", "nowhere"], "--scheduler 'nowhere'"),
])
def test_bad_sweeps_are_one_line_errors(tmp_path, capsys, argv, message):
    code = main(["sweep", MSD, "--scheduler", "sync", "--out", str(tmp_path)] + argv)
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
