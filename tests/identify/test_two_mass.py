import numpy as np
import pytest
import control

from cosim_blocks.robot.identify import two_mass as tm


def hand_transfer_function(p):
    """Torque to motor speed, from the Laplace-transformed torque balances (written by hand):
    qm'/u = (J_a s^2 + d s + k) / ((J_m s + f_m)(J_a s^2 + d s + k) + r^2 J_a s (d s + k))."""
    num = np.array([p.J_a, p.d, p.k])
    den = np.polyadd(np.polymul([p.J_m, p.f_m], num), p.r ** 2 * p.J_a * np.array([p.d, p.k, 0.0]))
    return control.tf(num, den)


@pytest.mark.parametrize("p", [tm.TwoMassParams(),
                               tm.TwoMassParams(J_m=6.38e-5, J_a=8.6e-4, k=1000.0, d=0.1, f_m=1e-3, r=0.5),
                               tm.TwoMassParams(J_m=2e-4, J_a=0.02, k=100.0, d=1.0, f_m=0.08, r=0.5)])
def test_state_space_poles_and_zeros_match_the_hand_derivation(p):
    sys, hand = tm.state_space(p), hand_transfer_function(p)
    np.testing.assert_allclose(np.sort_complex(sys.poles()), np.sort_complex(hand.poles()), rtol=1e-8)
    np.testing.assert_allclose(np.sort_complex(sys.zeros()), np.sort_complex(hand.zeros()), rtol=1e-6)
    assert control.dcgain(sys) == pytest.approx(control.dcgain(hand), rel=1e-9)
    # the zeros are the antiresonance sqrt(k/J_a) (lightly damped)
    assert np.max(np.abs(sys.zeros())) == pytest.approx(np.sqrt(p.k / p.J_a), rel=1e-3 if p.d < 0.5 else 0.2)


def test_third_row_is_the_arm_torque_balance_not_the_text_of_4_47():
    p = tm.TwoMassParams(J_m=1.0, J_a=2.0, k=3.0, d=5.0, f_m=7.0, r=0.5)
    A = tm.state_space(p).A
    np.testing.assert_allclose(A[2], [p.k / p.J_a, p.d * p.r / p.J_a, -p.d / p.J_a])
    np.testing.assert_allclose(A[1], [-p.k * p.r / p.J_m, -(p.d * p.r ** 2 + p.f_m) / p.J_m, p.d * p.r / p.J_m])


def test_default_joint_resonates_near_14_5_hz():
    assert tm.resonance_hz(tm.TwoMassParams()) == pytest.approx(14.5, abs=0.2)


INITIAL = tm.TwoMassParams(J_m=1e-4, J_a=2e-3, k=1.0, d=3e-3, f_m=1e-4)


def test_grey_box_fit_recovers_the_parameters_from_1_khz_data():
    true = tm.TwoMassParams()
    exp = tm.run_experiment(true, rate=1000.0, duration=10.0, noise=0.01, rng=0)
    result = tm.fit_two_mass(exp, true.r, INITIAL)
    assert result.success
    assert np.all(result.relative_errors(true) < 0.02), result.params
    assert result.fit > 0.98


def test_grey_box_fit_fails_on_10_hz_jittered_data():
    true = tm.TwoMassParams()
    exp = tm.run_experiment(true, rate=None, jitter=(8.0, 14.0), duration=10.0, noise=0.01, rng=0)
    steps = np.diff(exp.t)
    assert steps.min() >= 1 / 14 - 1e-3 and steps.max() <= 1 / 8 + 1e-3
    result = tm.fit_two_mass(exp, true.r, INITIAL)
    assert result.relative_errors(true).max() > 0.5
    assert result.fit < 0.5


def test_sampling_study_fit_quality_falls_with_the_sampling_rate():
    rows = tm.sampling_study(tm.TwoMassParams(), [1000.0, 100.0, (8.0, 14.0)], INITIAL, duration=6.0)
    losses = [row["loss"] for row in rows]
    errors = [row["max_rel_error"] for row in rows]
    assert losses[0] < losses[1] < losses[2]
    assert errors[0] < 0.05 < errors[2]
    assert rows[2]["sampling"] == "8-14 Hz jittered"


def test_csv_round_trip(tmp_path):
    exp = tm.run_experiment(tm.TwoMassParams(), rate=100.0, duration=1.0)
    path = tmp_path / "run.csv"
    tm.write_csv(path, exp)
    back = tm.read_csv(path)
    np.testing.assert_allclose(back.t, exp.t, atol=1e-9)
    np.testing.assert_allclose(back.y, exp.y, rtol=1e-8)


def test_cli_fits_a_logged_run(tmp_path, capsys):
    from cosim.cli import main

    path = tmp_path / "run.csv"
    tm.write_csv(path, tm.run_experiment(tm.TwoMassParams(), rate=1000.0, duration=4.0, noise=0.0))
    assert main(["identify", "two-mass", str(path), "--plot", str(tmp_path / "bode.png")]) == 0
    out = capsys.readouterr().out
    k = float(out.split("k = ")[1].split()[0])
    assert k == pytest.approx(1.7, rel=0.02) and "resonance 14.5" in out
    assert (tmp_path / "bode.png").exists()


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 0.1])
def test_simulation_is_scipys_first_order_hold_discretization(dt):
    import scipy.signal
    p = tm.TwoMassParams()
    sys = tm.state_space(p)
    u = np.random.default_rng(0).standard_normal(3000)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((sys.A, sys.B, sys.C, sys.D), dt, method="foh")
    _, reference, _ = scipy.signal.dlsim((Ad, Bd, Cd, Dd, dt), u)
    np.testing.assert_allclose(tm.simulate(p, dt, u), reference.ravel(), atol=1e-12 * np.abs(reference).max())


def test_sampling_study_command_prints_one_row_per_rate(capsys):
    from cosim.cli import main
    assert main(["identify", "sampling-study", "--rates", "1000", "8-14", "--duration", "4"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "resonance 14.6 Hz" in lines[0]
    rows = {line.split("Hz")[0].strip(): float(line.split()[-1]) for line in lines[2:]}
    assert rows["1000"] < 2.0 and rows["8-14"] > 50.0          # max parameter error, %
