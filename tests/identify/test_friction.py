import numpy as np
import pytest
import scipy.stats

from cosim.errors import CosimError
from cosim_blocks.robot.identify import friction


@pytest.mark.parametrize("model, seed_params", [
    ("coulomb_viscous", friction.SEED_COULOMB_VISCOUS),
    ("viscous", {axis: (c,) for axis, c in friction.SEED_VISCOUS.items()}),
])
def test_generated_seed_data_gives_seed_parameters_back(model, seed_params):
    data = friction.generate(model, noise=0.005, rng=1)
    for axis, (speed, torque) in data.items():
        fit = friction.fit_friction(speed, torque, model)
        true = np.array(seed_params[axis])
        assert np.all(np.abs(fit.values - true) < 4 * fit.std_errors), (axis, fit.values, true)
        assert fit.r_squared > 0.9


def test_standard_errors_have_the_t_distribution_coverage():
    # 300 noisy repetitions of axis 1 (10 points, 2 parameters): the share of
    # estimates within t_{0.975, 8} standard errors of the truth must be about 95 %.
    true = np.array(friction.SEED_COULOMB_VISCOUS[1])
    bound = scipy.stats.t.ppf(0.975, df=8)
    inside = []
    for seed in range(300):
        speed, torque = friction.generate("coulomb_viscous", noise=0.02, rng=seed)[1]
        fit = friction.fit_friction(speed, torque)
        inside.append(np.abs(fit.values - true) < bound * fit.std_errors)
    coverage = np.mean(inside, axis=0)
    assert np.all((coverage > 0.91) & (coverage < 0.99)), coverage


def test_exact_data_fit_exactly_with_zero_error():
    speed = np.array([-2.0, -1.0, 1.0, 2.0, 3.0])
    torque = 0.3 * np.sign(speed) + 0.02 * speed
    fit = friction.fit_friction(speed, torque)
    assert fit["a"] == pytest.approx(0.3) and fit["b"] == pytest.approx(0.02)
    assert fit.r_squared == pytest.approx(1.0)
    assert np.all(fit.std_errors < 1e-9)
    assert fit.predict([-4.0]) == pytest.approx([-0.38])


def test_too_few_points_is_a_clear_error():
    with pytest.raises(CosimError, match="2 points"):
        friction.fit_friction([1.0, 2.0], [0.3, 0.32])


def test_csv_round_trip_and_plot(tmp_path):
    data = friction.generate(rng=3)
    path = tmp_path / "friction.csv"
    friction.write_csv(path, data)
    back = friction.read_csv(path)
    assert sorted(back) == [1, 2, 3]
    for axis in data:
        np.testing.assert_allclose(back[axis][0], data[axis][0], rtol=1e-8)
        np.testing.assert_allclose(back[axis][1], data[axis][1], rtol=1e-8)
    png = tmp_path / "friction.png"
    friction.plot(back, friction.fit_axes(back), png)
    assert png.stat().st_size > 10_000


def test_csv_without_torque_column_names_the_file(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("axis,speed\n1,0.5\n")
    with pytest.raises(CosimError, match="bad.csv.*torque"):
        friction.read_csv(path)


def test_cli_prints_both_models_per_axis_and_writes_the_plot(tmp_path, capsys):
    from cosim.cli import main

    path = tmp_path / "friction.csv"
    friction.write_csv(path, friction.generate(noise=0.0))
    assert main(["identify", "friction", str(path), "--plot", str(tmp_path / "f.png")]) == 0
    out = capsys.readouterr().out
    assert "a = 0.29196" in out and "b = 0.015743" in out and "4.53 c*w" in out
    assert (tmp_path / "f.png").exists()


def test_the_seeds_two_fits_are_of_the_same_data():
    # on the default speeds the viscous fit 4.53 of the Coulomb + viscous curve 6.1 is 6.2
    data = friction.generate("coulomb_viscous", noise=0.0)
    for axis, (speed, torque) in data.items():
        fit = friction.fit_friction(speed, torque, "viscous")
        assert fit["c"] == pytest.approx(friction.SEED_VISCOUS[axis], rel=1e-9)
    # and that puts axis 2's four runs up to about 1.8 rad/s, as Figure 27's caption says
    assert len(friction.SEED_SPEEDS[2]) == 4
    assert friction.SEED_SPEEDS[2].max() == pytest.approx(1.8, abs=0.02)
