"""Fixtures for every test."""
import pytest


@pytest.fixture(autouse=True)
def _fmi2_log_proxy_alive():
    """fmpy's FMI 2 log proxy at a logger that lives: tests instantiate fmpy's FMUs with its
    default callbacks after fmpy.simulate_fmu has pointed the proxy at a callback it freed
    (cosim.fmi.block.point_fmi2_proxy); a message then crashed the test process."""
    from cosim.fmi.block import point_fmi2_proxy
    point_fmi2_proxy()
    yield
