"""Fixtures: the console as a real subprocess, and Debian's Chromium driven by Playwright."""
import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request

import pytest

from cosim_blocks.robot.axes.process import HOST, free_port

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
START_TIMEOUT_S = 180.0      # a cold start compiles the console blocks' kernels


class Console:
    """A running `python -m cosim_blocks.robot.console` on a free loopback port."""

    def __init__(self, log_dir, *args, host=HOST, token=None):
        self.port, self.host = free_port(), host
        self.record = log_dir / f"console-{self.port}.csv"
        self.url = f"http://{host}:{self.port}/" + (f"?token={token}" if token else "")
        self.token = token
        self._log = open(log_dir / f"console-{self.port}.log", "w")
        cmd = [sys.executable, "-m", "cosim_blocks.robot.console", "--host", host,
               "--port", str(self.port), "--record", str(self.record), *map(str, args)]
        if token:
            cmd += ["--token", token]
        self.process = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            assert self.process.poll() is None, f"console exited:\n{self.log()}"
            assert time.monotonic() < deadline, f"console did not start:\n{self.log()}"
            try:
                if self.status()["samples"] > 10:
                    break
            except OSError:
                pass
            time.sleep(0.1)

    def status(self):
        url = f"http://{self.host}:{self.port}/api/status"
        request = urllib.request.Request(url, headers={"Authorization": f"Bearer {self.token}"}
                                         if self.token else {})
        with urllib.request.urlopen(request, timeout=5) as r:
            return json.load(r)

    def log(self):
        self._log.flush()
        return open(self._log.name).read()

    def kill(self):
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)
        self._log.close()


@pytest.fixture(scope="module")
def browser():
    if not os.path.exists(CHROMIUM):
        pytest.fail("the browser tests need Debian's Chromium at /usr/bin/chromium: "
                    "run `sh .ci/system-packages` (apt-get install chromium) first")
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def start_console(tmp_path_factory):
    """Factory: start_console(*args, host=..., token=...) -> Console; killed after the module."""
    started = []
    folder = tmp_path_factory.mktemp("console")

    def start(*args, **kwargs):
        c = Console(folder, *args, **kwargs)
        started.append(c)
        return c

    yield start
    for c in started:
        c.kill()
