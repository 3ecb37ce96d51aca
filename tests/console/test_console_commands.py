"""The console's commands from a hostile client (issue 24, item 16), over the WebSocket of a real
console process: wrongly typed or out-of-bound values are refused by name before they reach the
running plan; the connection and the run go on."""
import json
import time
from pathlib import Path

import pytest
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def console(start_console):
    return start_console()


def _reply(ws, cmd, ident):
    ws.send(json.dumps({"type": "command", "id": ident, "cmd": cmd}))
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        message = json.loads(ws.recv(timeout=20))
        if message["type"] == "reply" and message["id"] == ident:
            return message
    raise AssertionError("no reply")


@pytest.mark.parametrize("cmd, words", [
    ({"cmd": "gains", "P": [1e308, 1, 1]}, "gain P must be three numbers >= 0 and <= 100, got [1e+308, 1, 1]"),
    ({"cmd": "gains", "P": [True, 1, 1]}, "gain P must be three numbers >= 0 and <= 100, got [True, 1, 1]"),
    ({"cmd": "gains", "D": [0.1, 0.1, 11]}, "gain D must be three numbers >= 0 and <= 10"),
    ({"cmd": "gains", "I": [-1, 0, 0]}, "gain I must be three numbers >= 0 and <= 100"),
    ({"cmd": "gains", "I": "0, 0, 0"}, "gain I must be three numbers"),
    ({"cmd": "gains", "feed_forward": "yes"}, "feed_forward must be true or false, got 'yes'"),
    ({"cmd": "gains", "Kp": [1, 1, 1]}, "gains: unknown key 'Kp' (P, I, D, feed_forward)"),
    ({"cmd": "gains", "P": [1, 1, 10**400]}, "gain P must be three numbers >= 0 and <= 100"),
    ({"cmd": "goto_joint", "joint": 1, "angle": 10, "speed": 1e-300}, "the speed must be at least 0.1 deg/s"),
    ({"cmd": "jog", "joint": 1, "direction": "up", "speed": 10}, "direction must be a number, got 'up'"),
    ({"cmd": "jog", "joint": True, "direction": 1, "speed": 10}, "joint must be a number, got True"),
    ({"cmd": "goto_joint", "joint": 1, "angle": 1e308, "speed": 10}, "outside the joint limits"),
    ({"cmd": "teleport"}, "unknown command 'teleport'"),
], ids=lambda v: json.dumps(v)[:50] if isinstance(v, dict) else None)
def test_a_bad_command_is_refused_and_the_run_goes_on(console, cmd, words):
    with connect(f"ws://127.0.0.1:{console.port}/ws", open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=10))["role"] == "operator"
        reply = _reply(ws, cmd, 1)
        assert reply["ok"] is False and words in reply["message"], reply
        before = console.status()
        reply = _reply(ws, {"cmd": "gains", "P": [1.0, 1.0, 1.0]}, 2)
        assert reply["ok"] is True, reply
    time.sleep(0.3)
    after = console.status()
    assert after["running"] and after["error"] is None and after["samples"] > before["samples"]
    assert after["gains"]["P"] == [1.0, 1.0, 1.0]


def test_the_fixed_gains_of_a_scheduled_controller_are_refused(start_console, tmp_path):
    """With a gain schedule the controller's P, I, D are not used: setting them is refused by
    name (it would change nothing); feed_forward still is set."""
    text = (ROOT / "diagrams" / "console.toml").read_text()
    point = "[[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [0.1, 0.1, 0.0]]"
    table = f"[[{point}, {point}], [{point}, {point}]]"
    text = text.replace('[blocks.controller]\n', '[blocks.controller]\nschedule_q2 = [0.0, 1.0]\n'
                        f'schedule_q3 = [-1.0, 1.0]\ngain_table = {table}\n', 1)
    path = tmp_path / "console_scheduled.toml"
    path.write_text(text)
    console = start_console(path)
    with connect(f"ws://127.0.0.1:{console.port}/ws", open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=10))["role"] == "operator"
        reply = _reply(ws, {"cmd": "gains", "P": [2.0, 2.0, 2.0]}, 1)
        assert reply["ok"] is False and "come from its gain schedule" in reply["message"], reply
        assert _reply(ws, {"cmd": "gains", "feed_forward": False}, 2)["ok"] is True
    deadline = time.monotonic() + 10                # applied at the next sample
    while (status := console.status())["gains"]["feed_forward"] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert status["gains"]["scheduled"] is True and status["gains"]["feed_forward"] is False
    assert status["gains"]["P"] == [1.0, 1.0, 1.0] and status["running"]
