"""The operator console against the axes emulator subprocess, end to end in headless Chromium."""
import os
import time

import pytest

from cosim_blocks.robot.axes.client import AxesClient
from cosim_blocks.robot.axes.process import HOST, Emulator

from .test_console_sim import settled, shot, status, wait_status
from .test_session import wait_for

A = [-0.5880026035475676, 1.0451619938204273, -2.259608873487382]   # rad, at rest at A
ESTOP_TARGET_S = 0.100


@pytest.fixture(scope="module")
def emulator(tmp_path_factory):
    emu = Emulator(tmp_path_factory.mktemp("hil"), args=("--qa0", *A))
    yield emu
    emu.kill()


@pytest.fixture(scope="module")
def axes(emulator):
    with AxesClient(HOST, emulator.port, timeout=1.0) as client:
        yield client


@pytest.fixture(scope="module")
def page(browser, start_console, emulator):
    console = start_console("--hil", f"{HOST}:{emulator.port}")
    page = browser.new_page(viewport={"width": 1400, "height": 1150})
    page.goto(console.url)
    page.wait_for_function("window.consoleStatus && window.consoleStatus.axes.enabled")
    yield page
    page.close()


def test_the_page_drives_the_axes(page, axes):
    assert page.inner_text("#backend").startswith("axes at 127.0.0.1:")
    assert status(page)["qa_deg"] == pytest.approx([-33.69, 59.88, -129.47], abs=0.2)  # sags a little
    page.fill("#jm-1", "-20")
    page.fill("#jm-2", "70")
    page.fill("#jm-3", "-110")
    page.fill("#jm-speed", "40")
    page.click("#jm-go")
    wait_status(page, lambda s: s["mode"] == "joint")
    s = settled(page)
    assert s["qa_deg"] == pytest.approx([-20.0, 70.0, -110.0], abs=0.5)
    m, shown = shown_with_the_axes(page, axes)
    assert m.enabled and 0.5 * m.qm == pytest.approx(shown, abs=2e-3)
    shot(page, "hil")


def shown_with_the_axes(page, axes, within=2e-3, timeout=5.0):
    """(the axes' measurement, the arm angles the page shows, rad) once the two agree within
    `within`: in position the arm still settles, and the page shows the axes' state of up to
    one refresh (50 ms) before the measurement."""
    deadline = time.monotonic() + timeout
    while True:
        m = axes.read()
        shown = [deg / 57.29577951308232 for deg in status(page)["qa_deg"]]
        if max(abs(0.5 * q - a) for q, a in zip(m.qm, shown)) <= within \
                or time.monotonic() > deadline:
            return m, shown
        time.sleep(0.05)


def test_gains_of_the_axes_are_not_reachable(page):
    page.click("#g-apply")
    page.wait_for_function("document.getElementById('message').textContent.includes('own position loop')")


def test_emergency_stop_stops_the_axes_within_100_ms(page, axes):
    page.fill("#jm-1", "20")
    page.fill("#jm-speed", "30")
    page.click("#jm-go")
    wait_status(page, lambda s: s["mode"] == "joint")
    # the mode may still be the last test's joint move: wait for this move to reach the axes
    wait_for(lambda: abs(axes.read().qmd[0]) > 0.1, timeout=5.0)     # rad/s: the motor turns
    # from the click as the page receives it (wall clock, shared with this process) to the
    # first measurement of the emulator that shows the axes braked and still
    page.evaluate("document.getElementById('estop').addEventListener('click', () => {"
                  " window.estopAt = performance.timeOrigin + performance.now(); }, {capture: true})")
    started = time.monotonic()
    page.click("#estop", no_wait_after=True)
    while True:
        m = axes.read()
        if not m.enabled and abs(m.qmd).max() < 1e-3:
            stopped = time.time()
            break
        assert time.monotonic() - started < 2.0, "the axes did not stop"
    latency = stopped - page.evaluate("window.estopAt") / 1e3
    print(f"emergency stop: the emulator reported the axes stopped after {1e3 * latency:.1f} ms")
    assert latency <= ESTOP_TARGET_S
    wait_status(page, lambda s: s["latched"])
    page.wait_for_selector("#estop.latched")
    stopped_at = axes.read().qm
    time.sleep(0.3)
    assert axes.read().qm == pytest.approx(stopped_at, abs=1e-6)   # braked: nothing moves


def test_reset_enables_the_axes_again_where_they_are(page, axes):
    where = axes.read().qm
    page.click("#reset")
    wait_status(page, lambda s: not s["latched"] and s["axes"].get("enabled"), timeout=60)
    time.sleep(0.3)
    m = axes.read()
    assert m.enabled and m.qm == pytest.approx(where, abs=5e-3)     # rad: sags < 0.15 deg
    page.fill("#jm-1", "-25")
    page.click("#jm-go")
    wait_status(page, lambda s: s["mode"] == "joint")
    s = settled(page)
    assert s["qa_deg"][0] == pytest.approx(-25.0, abs=0.5)
