"""The operator console against the simulated robot, end to end in headless Chromium."""
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.result import Result

SHOTS = os.environ.get("COSIM_SCREENSHOTS")      # a folder: save a screenshot of each mode
B = [25.0, 15.0, 40.0]                           # cm, the seed's point B


@pytest.fixture(scope="module")
def sim(start_console):
    return start_console()


@pytest.fixture(scope="module")
def page(browser, sim):
    page = browser.new_page(viewport={"width": 1400, "height": 1150})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(sim.url)
    page.wait_for_function("window.consoleStatus && window.consoleStatus.role === 'operator'")
    yield page
    assert not errors, errors
    page.close()


def status(page):
    return page.evaluate("window.consoleStatus")


def wait_status(page, condition, timeout=30.0):
    deadline = time.monotonic() + timeout
    while True:
        s = status(page)
        if condition(s):
            return s
        assert time.monotonic() < deadline, f"timed out; status {s}"
        time.sleep(0.05)


def settled(page, timeout=30.0):
    """Wait until the move has ended and the robot is in position."""
    return wait_status(page, lambda s: s["mode"] == "hold" and s["in_position"], timeout)


def shot(page, name):
    if SHOTS:
        page.screenshot(path=str(Path(SHOTS) / f"console_{name}.png"))


def test_the_page_updates_at_least_20_times_per_second(page):
    f0 = page.evaluate("window.consoleData.frames")
    time.sleep(2.0)
    frames = page.evaluate("window.consoleData.frames") - f0
    assert frames / 2.0 >= 20.0
    assert page.locator("#plot-angles canvas").count() >= 1
    assert page.inner_text("#backend") == "simulation"


def test_manual_jog_while_held_then_a_typed_angle(page):
    q0 = status(page)["q_ref_deg"]
    button = page.locator('tr[data-joint="1"] button.jog[data-dir="1"]')
    page.fill("#jog-speed", "20")
    button.hover()
    page.mouse.down()
    time.sleep(0.8)
    moving = status(page)
    page.mouse.up()
    assert moving["mode"] == "manual"
    s = settled(page)
    moved = s["q_ref_deg"][0] - q0[0]
    assert 4.0 < moved < 20.0                    # about 0.8 s at 20 deg/s
    assert s["q_ref_deg"][1:] == pytest.approx(q0[1:], abs=1e-9)
    page.fill('tr[data-joint="2"] input.angle', "70")
    page.click('tr[data-joint="2"] button.goto')
    wait_status(page, lambda s: s["mode"] == "manual")
    shot(page, "manual")
    s = settled(page)
    assert s["qa_deg"][1] == pytest.approx(70.0, abs=0.5)


def test_joint_move_through_the_planner(page):
    for j, v in enumerate([-30.0, 60.0, -120.0], 1):
        page.fill(f"#jm-{j}", str(v))
    page.fill("#jm-speed", "60")
    page.click("#jm-go")
    wait_status(page, lambda s: s["mode"] == "joint")
    shot(page, "joint")
    s = settled(page)
    assert s["qa_deg"] == pytest.approx([-30.0, 60.0, -120.0], abs=0.5)


def test_an_unreachable_point_is_refused_in_the_page_before_anything_moves(page):
    before = status(page)["q_ref_deg"]
    page.fill("#tr-x", "60")
    page.click("#tr-go")
    page.wait_for_function("document.getElementById('tr-info').textContent.startsWith('refused')")
    assert "cannot be reached" in page.inner_text("#message")
    time.sleep(0.5)
    assert status(page)["q_ref_deg"] == pytest.approx(before, abs=1e-9)


def test_trajectory_to_B_shows_the_branch_and_follows_the_line(page, sim):
    for axis, v in zip("xyz", B):
        page.fill(f"#tr-{axis}", str(v))
    page.fill("#tr-speed", "10")
    page.click("#tr-check")
    page.wait_for_function("document.getElementById('tr-info').textContent.startsWith('IK branch')")
    before = status(page)
    start = np.array(before["tool_cm"])
    page.click("#tr-go")
    wait_status(page, lambda s: s["mode"] == "trajectory")
    time.sleep(1.0)
    shot(page, "trajectory")
    settled(page)
    wait_status(page, lambda s: np.linalg.norm(np.array(s["tool_cm"]) - B) < 0.1, 10.0)  # 1 mm
    rec = Result.from_csv(sim.record)
    p = 100 * rec["fk.p"][rec.time >= before["t"]]
    direction = (np.array(B) - start) / np.linalg.norm(np.array(B) - start)
    off_line = np.linalg.norm(np.cross(p - start, direction), axis=1)
    assert off_line.max() < 2.0                  # cm from the line A-B


def test_stop_holds_the_position_mid_move(page):
    page.fill("#jm-1", "30")
    page.fill("#jm-speed", "10")
    page.click("#jm-go")
    wait_status(page, lambda s: s["mode"] == "joint")
    time.sleep(0.5)
    page.click("#stop")
    held = wait_status(page, lambda s: s["mode"] == "hold")["q_ref_deg"]
    time.sleep(0.5)
    assert status(page)["q_ref_deg"] == pytest.approx(held, abs=1e-9)


def test_emergency_stop_is_latched_until_reset(page):
    page.click("#estop")
    wait_status(page, lambda s: s["latched"] and s["mode"] == "estop")
    page.wait_for_selector("#estop.latched")
    shot(page, "estop")
    assert page.is_enabled("#reset")
    page.click("#jm-go")
    page.wait_for_function("document.getElementById('message').textContent.includes('latched')")
    page.click("#reset")
    wait_status(page, lambda s: not s["latched"] and s["mode"] == "hold")
    assert not page.is_enabled("#reset")


def test_gains_are_edited_while_running_and_checked(page):
    page.fill("#g-P-1", "1.5")
    page.fill("#g-D-2", "0.12")
    page.click("#g-apply")
    s = wait_status(page, lambda s: s["gains"]["P"][0] == 1.5)
    assert s["gains"]["D"] == pytest.approx([0.1, 0.12, 0.0])
    page.fill("#g-I-3", "-1")
    page.click("#g-apply")
    page.wait_for_function("document.getElementById('message').textContent.includes('>= 0')")
    assert status(page)["gains"]["I"] == [0.0, 0.0, 0.0]


def test_the_plotted_values_are_the_backends_log(page, sim):
    data = page.evaluate("({t: window.consoleData.t, q: window.consoleData.cols['robot.qa[2]'],"
                         " tau: window.consoleData.cols['controller.tau[3]']})")
    rec = Result.from_csv(sim.record)
    rows = {t: k for k, t in enumerate(rec.time)}
    assert len(data["t"]) > 500
    k = np.array([rows[t] for t in data["t"]])    # every plotted time is a recorded row
    assert np.array_equal(rec["robot.qa[2]"][k], data["q"])
    assert np.array_equal(rec["controller.tau[3]"][k], data["tau"])


def test_a_second_page_watches_read_only(browser, sim):
    other = browser.new_page()
    other.goto(sim.url)
    other.wait_for_function("window.consoleStatus && window.consoleStatus.role === 'viewer'")
    reply = other.evaluate("send({cmd: 'stop'})")
    assert not reply["ok"] and "read-only" in reply["message"]
    other.close()


def test_reloading_the_page_keeps_the_history(page):
    t_before = status(page)["t"]
    page.reload()
    page.wait_for_function("window.consoleStatus && window.consoleStatus.role === 'operator'")
    page.wait_for_function("window.consoleData.t.length > 0")
    t = page.evaluate("window.consoleData.t")
    assert t[0] < t_before - 5.0 and t[-1] >= t_before


def test_a_killed_backend_keeps_the_recording(start_console):
    c = start_console()
    time.sleep(1.0)
    t_kill = c.status()["t"]
    c.process.send_signal(signal.SIGKILL)
    c.process.wait(timeout=10)
    rec = Result.from_csv(c.record)
    assert rec.time[-1] >= t_kill - 0.05 and len(rec.time) > 50
    assert np.allclose(np.diff(rec.time), 0.02)


def test_ctrl_c_stops_the_console_and_keeps_the_recording(start_console):
    c = start_console()
    t_stop = c.status()["t"]
    c.process.send_signal(signal.SIGINT)
    assert c.process.wait(timeout=30) == 130
    rec = Result.from_csv(c.record)
    assert rec.time[-1] >= t_stop
