"""Runs that blow up stop with one line naming the block (cosim.overflow, issue 24 item 16):
a state growing like exp(700 t) froze at 2.5e305 under LSODA, which took its overflowed
(NaN) error estimates for successes, and a live run streamed that value for ever; `cosim
run` said "no progress ... stiff". Now a state, derivative or logged signal past 1e300 (or
not finite) ends the run, on the stepped and the whole-segment (odeint) paths alike."""
import subprocess
import sys
import time

import numpy as np
import pytest

import cosim
from cosim.errors import SimulationError
from cosim.live import LiveSession
from cosim.overflow import OVERFLOW, bounded, first, what

BLOWUP = """connections = ["c.y -> ss.u"]
log = ["ss.y"]
[simulation]
t_end = 100.0
{solver}
[blocks.c]
type = "Constant"
value = 1.0
[blocks.ss]
type = "StateSpace"
A = [[{a}]]
B = [[1.0]]
C = [[1.0]]
D = [[0.0]]
"""


def _diagram(tmp_path, a=700.0, solver=""):
    path = tmp_path / "blowup.toml"
    path.write_text(BLOWUP.format(a=a, solver=solver))
    return path


def test_bounded_and_its_first_element():
    assert bounded(np.array([1.0, -2.0, 1e299])) and bounded(np.zeros(0))
    for bad, k in (([1.0, 2e300], 1), ([np.nan, 1.0], 0), ([1e200, -np.inf], 1), ([1e305, -1e305], 0)):
        a = np.array(bad)
        assert not bounded(a) and first(a) == k
    assert not bounded(np.array([[1.0, 2.0], [3.0, np.nan]])) and first(np.array([[1.0, 2.0], [3.0, np.nan]])) == 3
    assert what(np.inf) == "is not finite" and what(2.5e305) == f"overflows (2.5e+305, beyond {OVERFLOW:g})"


@pytest.mark.parametrize("solver", ["", "solver = \"RK45\"\nforce_solver = true", "solver = \"BDF\""])
def test_cosim_run_names_the_state_that_overflows(tmp_path, solver):
    run = subprocess.run([sys.executable, "-m", "cosim", "run", str(_diagram(tmp_path, solver=solver)),
                          "--out", str(tmp_path / "out.csv")], capture_output=True, text=True, timeout=300)
    errors = [x for x in run.stderr.splitlines() if x.startswith("error:")]
    assert run.returncode == 2 and len(errors) == 1 and "Traceback" not in run.stderr, run.stderr
    assert "state of block 'ss' overflows (" in errors[0] and "beyond 1e+300) at t = 0.99" in errors[0], errors
    assert "Warning" not in run.stderr


def test_a_derivative_that_overflows_is_named(tmp_path):
    with pytest.raises(SimulationError, match="the derivative of block 'ss' overflows"):
        cosim.load(_diagram(tmp_path, a=1e10)).simulate()


def test_a_signal_that_overflows_is_named(tmp_path):
    (tmp_path / "g.toml").write_text('connections = ["c.y -> g.u"]\nlog = ["g.y"]\n[simulation]\n'
                                     't_end = 2.0\n[blocks.c]\ntype = "Step"\nstep_time = 0.5\n'
                                     'final = 10.0\n[blocks.g]\ntype = "Gain"\nk = 1e300\n')
    with pytest.raises(SimulationError) as exc:
        cosim.load(tmp_path / "g.toml").simulate()
    assert str(exc.value).startswith("signal 'g.y' overflows (1e+301, beyond 1e+300) at t = 0.5 s (block 'g')")
    assert exc.value.partial.time[-1] == 0.5 and np.all(exc.value.partial["g.y"][:-1] == 0.0)


@pytest.mark.parametrize("a, words", [(700.0, "state of block 'ss' overflows"),
                                      (1e10, "the derivative of block 'ss' overflows")])
def test_a_live_run_that_blows_up_stops_and_says_why(tmp_path, a, words):
    """The live tap makes a segment of every 20 ms (odeint, LSODA: the run is 8 h long, stiff):
    LSODA reported success with the state frozen below the float limit, and the run went on."""
    session = LiveSession(cosim.load(_diagram(tmp_path, a=a)), ["ss.y"], rate=50.0)
    session.start()
    deadline = time.monotonic() + 120
    while session.running and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not session.running and words in session.error, session.error
    assert "\n" not in session.error and session.latest[0] < 1.1
