"""The console's page when the live run goes non-finite (issue 24 item 16): the loop stops,
the robot holds where it is, and the page says why (mode `fault`, the fault light, the
error naming the block). The real console (a subprocess) in headless Chromium, over the
console diagram with one more block whose state grows like exp(700 t)."""
import os
import time
from pathlib import Path

SHOTS = os.environ.get("COSIM_SCREENSHOTS")      # a folder: keep the screenshot
CONSOLE = Path(__file__).resolve().parents[2] / "diagrams" / "console.toml"
RUNAWAY = """
[blocks.one]
type = "Constant"
value = 1.0

[blocks.runaway]
type = "StateSpace"
A = [[700.0]]
"""


def _blowing_up(folder):
    text = CONSOLE.read_text().replace('connections = [\n', 'connections = [\n    "one.y -> runaway.u",\n', 1)
    text = text.replace('log = [', 'log = ["runaway.y", ', 1)
    path = folder / "console_runaway.toml"
    path.write_text(text + RUNAWAY)
    return path


def test_a_run_that_goes_non_finite_holds_the_robot_and_says_why_in_the_page(browser, start_console,
                                                                             tmp_path):
    console = start_console(_blowing_up(tmp_path))
    page = browser.new_page(viewport={"width": 1400, "height": 1150})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(console.url)
    page.wait_for_function("window.consoleStatus && window.consoleStatus.mode === 'fault'",
                           timeout=60_000)
    status = page.evaluate("window.consoleStatus")
    assert status["running"] is False and status["moving"] is False
    assert "state of block 'runaway' overflows" in status["error"]
    assert page.inner_text("#mode") == "fault"
    assert "bad" in page.get_attribute("#light-fault", "class")
    assert "error: state of block 'runaway' overflows" in page.inner_text("#readout")
    message = page.inner_text("#message")
    assert "the live run stopped: state of block 'runaway' overflows" in message
    assert "the robot holds where it is" in message
    t = status["t"]
    time.sleep(1.0)                                  # nothing moves any more
    assert page.evaluate("window.consoleStatus")["t"] == t
    page.screenshot(path=str(tmp_path / "fault.png"))
    if SHOTS:
        page.screenshot(path=str(Path(SHOTS) / "console_fault.png"))
    assert console.process.poll() is None            # the server goes on: the page can be read
    assert not errors, errors
    page.close()
