"""Access to the console: loopback by default, a token elsewhere, same-origin WebSockets."""
import json
import subprocess
import sys
import urllib.error
import urllib.request

import pytest
from websockets.sync.client import connect

TOKEN = "s3cret-token"


def test_serving_beyond_loopback_needs_a_token():
    r = subprocess.run([sys.executable, "-m", "cosim_blocks.robot.console", "--host", "127.0.0.2"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "error: console: serving on 127.0.0.2 needs --token (only 127.0.0.1 is served without one)"]


@pytest.fixture(scope="module")
def guarded(start_console):
    return start_console(host="127.0.0.2", token=TOKEN)


def get(url, headers=None):
    with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=5) as r:
        return r.status, r.read()


def test_every_request_needs_the_token(guarded):
    base = f"http://127.0.0.2:{guarded.port}"
    for path in ("/", "/api/status", "/api/record.csv", "/static/console.js"):
        with pytest.raises(urllib.error.HTTPError) as err:
            get(base + path)
        assert err.value.code == 401
    assert get(f"{base}/?token={TOKEN}")[0] == 200
    status, body = get(base + "/api/status", {"Authorization": f"Bearer {TOKEN}"})
    assert status == 200 and json.loads(body)["backend"] == "simulation"
    status, body = get(base + "/api/record.csv", {"Authorization": f"Bearer {TOKEN}"})
    assert body.decode().startswith("time,operator.q_ref[1],")


def test_the_recording_downloads_whole_while_it_grows(guarded):
    """The run appends rows while a download is sent: each download holds whole rows, as far
    as the file had them when the request came (the length it announces)."""
    url = f"http://127.0.0.2:{guarded.port}/api/record.csv"
    sizes = []
    for _ in range(40):
        request = urllib.request.Request(url, headers={"Authorization": f"Bearer {TOKEN}"})
        with urllib.request.urlopen(request, timeout=5) as r:
            body = r.read()            # IncompleteRead if the body does not match its length
            assert r.headers["Content-Disposition"].startswith("attachment; filename=")
        lines = body.decode().splitlines()
        assert body.endswith(b"\n") and len({line.count(",") for line in lines}) == 1
        sizes.append(len(body))
    assert sizes == sorted(sizes) and sizes[-1] > sizes[0]      # it grew meanwhile


def test_websockets_need_the_token_and_this_origin(guarded):
    uri = f"ws://127.0.0.2:{guarded.port}/ws"
    with pytest.raises(Exception, match="403"):
        connect(uri, open_timeout=5).close()
    with pytest.raises(Exception, match="403"):
        connect(f"{uri}?token={TOKEN}", origin="http://evil.example", open_timeout=5).close()
    with connect(f"{uri}?token={TOKEN}", origin=f"http://127.0.0.2:{guarded.port}",
                 open_timeout=5) as ws:
        hello = json.loads(ws.recv(timeout=10))
    assert hello["type"] == "hello" and hello["columns"][0] == "operator.q_ref[1]"
