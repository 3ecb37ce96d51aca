"""The editor in headless Chromium, as a user works it: a diagram built from an empty file by
mouse and keyboard alone, a gain edited in a shipped diagram (the file differs in that line
only), the loader's errors shown where they are, a change on disk detected, a run plotted."""
import difflib
import json
import shutil
import subprocess
import sys
import time
import tomllib
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from cosim_blocks.robot.axes.process import HOST, free_port
from tests.console.conftest import browser  # noqa: F401  (the Chromium fixture)

ROOT = Path(__file__).resolve().parents[2]
MSD = ROOT / "diagrams" / "examples" / "msd_pid.toml"


class Editor:
    """`python -m cosim edit FILE` on a free loopback port."""

    def __init__(self, path, log):
        self.port = free_port()
        self.url = f"http://{HOST}:{self.port}/"
        self.process = subprocess.Popen([sys.executable, "-m", "cosim", "edit", str(path), "--port",
                                         str(self.port)], stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 120
        while True:
            assert self.process.poll() is None, "the editor exited"
            try:
                with urllib.request.urlopen(self.url + "api/state", timeout=5) as r:
                    json.load(r)
                return
            except OSError:
                assert time.monotonic() < deadline, "the editor did not start"
                time.sleep(0.2)

    def stop(self):
        self.process.terminate()
        self.process.wait(timeout=20)


@pytest.fixture
def edit(tmp_path, browser):  # noqa: F811
    editors, pages = [], []

    def start(path):
        editors.append(Editor(path, open(tmp_path / f"editor-{len(editors)}.log", "w")))
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(editors[-1].url)
        page.wait_for_selector("#types .type")
        pages.append(page)
        return page
    yield start
    for page in pages:
        page.close()
    for editor in editors:
        editor.stop()


def answered(page, action, what="**/api/op"):
    """Do `action`, wait for the server's answer to it and for the page to show it."""
    with page.expect_response(what):
        action()
    page.wait_for_function("!Number(document.body.dataset.pending || 0)")


def add_block(page, kind, name):
    page.drag_and_drop(f'#types .type[data-type="{kind}"]', "#canvas")
    page.fill("#new-name", name)
    answered(page, lambda: page.press("#new-name", "Enter"))
    page.wait_for_selector(f'#canvas .block[data-block="{name}"]')


def set_param(page, block, key, value, unit=None):
    page.click(f'#canvas .block[data-block="{block}"] .title')
    if unit:
        page.fill(f"#unit-{key}", unit)
    field = f"#param-{key}"
    page.fill(field, value)
    answered(page, lambda: page.press(field, "Enter"))


def wire(page, src, dst):
    (a, p), (b, q) = src.split("."), dst.split(".")
    start = page.locator(f'#canvas .block[data-block="{a}"] .pin.out[data-port="{p}"]').bounding_box()
    end = page.locator(f'#canvas .block[data-block="{b}"] .pin.in[data-port="{q}"]').bounding_box()
    page.mouse.move(start["x"] + start["width"] / 2, start["y"] + start["height"] / 2)
    page.mouse.down()
    page.mouse.move(end["x"] + end["width"] / 2, end["y"] + end["height"] / 2, steps=5)
    answered(page, page.mouse.up)
    page.wait_for_selector(f'#canvas .wire[data-src="{src}"][data-dst="{dst}"]')


def test_the_mass_spring_damper_built_from_an_empty_file(edit, tmp_path):
    path = tmp_path / "msd.toml"
    path.write_text("")
    page = edit(path)
    reference = tomllib.loads(MSD.read_text())
    for name, table in reference["blocks"].items():
        add_block(page, table["type"], name)
    for name, table in reference["blocks"].items():
        for key, value in table.items():
            if key == "type":
                continue
            if isinstance(value, dict):                       # a value in another unit
                set_param(page, name, key, json.dumps(value["value"]), unit=value["unit"])
            else:
                set_param(page, name, key, value if isinstance(value, str) else json.dumps(value))
    for connection in reference["connections"]:
        wire(page, *connection.split(" -> "))
    assert page.locator("#problem").is_hidden(), page.inner_text("#problem")
    answered(page, lambda: page.click("#save"), "**/api/save")
    saved = tomllib.loads(path.read_text())
    assert saved["blocks"] == reference["blocks"]
    assert sorted(saved["connections"]) == sorted(reference["connections"])
    answered(page, lambda: page.click("#run"), "**/api/run")
    page.wait_for_selector("#plot polyline.trace")
    page.screenshot(path=str(tmp_path / "editor.png"))


def test_a_gain_edited_in_the_page_changes_that_line_only(edit, tmp_path):
    path = tmp_path / "joint_step_ff.toml"
    shutil.copy(ROOT / "diagrams" / "joint_step_ff.toml", path)
    before = path.read_text().splitlines()
    page = edit(path)
    set_param(page, "controller", "P", "[1.5, 1.0, 1.0]")
    answered(page, lambda: page.click("#save"), "**/api/save")
    diff = [l for l in difflib.unified_diff(before, path.read_text().splitlines(), lineterm="", n=0)
            if l[:1] in "+-" and not l.startswith(("+++", "---"))]
    assert diff == ["-P = [1.0, 1.0, 1.0]", "+P = [1.5, 1.0, 1.0]"]


def test_the_loaders_errors_show_where_they_are(edit, tmp_path):
    path = tmp_path / "msd.toml"
    shutil.copy(MSD, path)
    before = path.read_bytes()
    page = edit(path)
    set_param(page, "err", "unit", "rad")                   # a unit the wires contradict
    problem = page.inner_text("#problem")
    assert "rad" in problem and "'err" in problem
    assert "bad" in page.get_attribute('#canvas .block[data-block="err"]', "class")
    answered(page, lambda: page.click("#save"), "**/api/save")
    assert "not saved" in page.inner_text("#problem") and path.read_bytes() == before
    answered(page, lambda: page.click("#undo"), "**/api/undo")
    assert page.locator("#problem").is_hidden()
    page.click('#canvas .wire[data-src="pid.y"] .hit', force=True)
    answered(page, lambda: page.click("#wire-remove"))
    assert "plant" in page.inner_text("#problem")           # an input without its driver


def test_a_change_on_disk_is_shown_and_never_overwritten(edit, tmp_path):
    path = tmp_path / "msd.toml"
    shutil.copy(MSD, path)
    page = edit(path)
    set_param(page, "pid", "kp", "30.0")
    path.write_text(path.read_text().replace("kd = 8.0", "kd = 9.0"))
    page.wait_for_selector("#conflict", state="visible", timeout=10000)
    answered(page, lambda: page.click("#save"), "**/api/save")
    assert "changed on disk" in page.inner_text("#problem")
    assert "kd = 9.0" in path.read_text() and "kp = 40.0" in path.read_text()
    answered(page, lambda: page.click("#take-disk"), "**/api/reload")
    page.wait_for_selector("#conflict", state="hidden")


def test_changes_only_from_the_pages_own_origin(tmp_path):
    path = tmp_path / "msd.toml"
    shutil.copy(MSD, path)
    editor = Editor(path, open(tmp_path / "editor.log", "w"))
    try:
        body = json.dumps({"op": "set_param", "block": "pid", "key": "kp", "value": "1"}).encode()
        request = urllib.request.Request(editor.url + "api/op", data=body, method="POST", headers={
            "Content-Type": "application/json", "Origin": "http://evil.example"})
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(request, timeout=10)
        assert refused.value.code == 403
        request = urllib.request.Request(editor.url + "api/op", data=body, method="POST", headers={
            "Content-Type": "application/json", "Origin": editor.url.rstrip("/")})
        with urllib.request.urlopen(request, timeout=10) as answer:
            assert json.load(answer)["dirty"] is True
        rebound = urllib.request.Request(editor.url + "api/state", headers={"Host": f"evil.example:{editor.port}"})
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(rebound, timeout=10)
        assert refused.value.code == 421                      # a DNS name rebound to 127.0.0.1
    finally:
        editor.stop()


def test_the_settings_and_a_subsystems_inside(edit, tmp_path):
    (tmp_path / "pid.toml").write_text(
        'name = "pid"\ninputs = {e = ["pid.e"]}\noutputs = {u = "pid.y"}\n\n[blocks.pid]\n'
        'type = "PID"\nkp = 40.0\nki = 20.0\nkd = 8.0\ninput_unit = "m"\noutput_unit = "N"\n')
    path = tmp_path / "loop.toml"
    path.write_text('connections = ["ref.y -> err.u1", "plant.y -> err.u2", "err.y -> ctrl.e", "ctrl.u -> plant.u"]\n\n'
                    '[blocks.ref]\ntype = "Step"\nfinal = 0.01\nunit = "m"\n\n[blocks.err]\ntype = "Sum"\n'
                    'signs = "+-"\nunit = "m"\n\n[blocks.ctrl]\ntype = "Subsystem"\nfile = "pid.toml"\n\n'
                    '[blocks.plant]\ntype = "StateSpace"\nA = [[0.0, 1.0], [-2.0, -0.5]]\nB = [[0.0], [1.0]]\n'
                    'C = [[1.0, 0.0]]\nD = [[0.0]]\ninput_unit = "N"\noutput_unit = "m"\n')
    page = edit(path)
    assert page.locator("#problem").is_hidden(), page.inner_text("#problem")
    page.click("#canvas .background", force=True)
    page.fill("#setting-t_end", "3.0")
    answered(page, lambda: page.press("#setting-t_end", "Enter"))
    page.click('#canvas .block[data-block="ctrl"] .title')
    page.click("#open-sub")
    page.wait_for_selector('#canvas .block[data-block="pid"][data-kind="PID"]')
    page.click("#close-sub")
    page.wait_for_selector('#canvas .block[data-block="ctrl"][data-kind^="Subsystem"]')
    answered(page, lambda: page.click("#save"), "**/api/save")
    assert tomllib.loads(path.read_text())["simulation"]["t_end"] == 3.0
