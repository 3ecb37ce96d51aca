"""Fixtures: the axes emulator as a real subprocess on a free loopback port."""

import pytest

from cosim_blocks.robot.axes.process import HOST, Emulator, free_port  # noqa: F401  (used by the tests)


@pytest.fixture
def start_emulator(tmp_path):
    """Factory: start_emulator(*args, port=None) -> Emulator; all are killed after the test."""
    started = []

    def start(*args, port=None):
        emu = Emulator(tmp_path, port=port, args=args)
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.kill()


@pytest.fixture(scope="module")
def emulator(tmp_path_factory):
    """One emulator shared by a test module (watchdog 2 s); tests reset it first."""
    emu = Emulator(tmp_path_factory.mktemp("hil"), args=("--watchdog-s", "2"))
    yield emu
    emu.kill()
