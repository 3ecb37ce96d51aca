"""Fixtures of the drawing tests: the robot plant as a real FMU (built once, as
`cosim export-fmu` does), the diagrams to draw, and Chromium to measure the SVG's text."""
import os
import shutil

import pytest

from tests.console.conftest import CHROMIUM, CHROMIUM_ARGS

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DIAGRAMS = os.path.join(ROOT, "diagrams")
DATA = os.path.join(ROOT, "tests", "data")
FMU_DIAGRAMS = ("joint_step_ff_fmu.toml", "trajectory_ab_fmu.toml")   # robot = ../fmus/build/robot.fmu


@pytest.fixture(scope="session")
def robot_fmu(request):
    """diagrams/joint_step_ff.toml's robot as an FMI 2.0 FMU (ME and CS), built once a session
    (tests/conftest.py's joint_step_robot_fmu)."""
    if shutil.which("gcc") is None:
        pytest.fail("the drawing tests build an FMU: they need gcc")
    return request.getfixturevalue("joint_step_robot_fmu")


@pytest.fixture(scope="session")
def overrides(robot_fmu):
    """--set of the shipped diagrams that use the built FMU."""
    return {name: {"robot.path": robot_fmu} for name in FMU_DIAGRAMS}


@pytest.fixture(scope="module")
def page():
    """A Chromium page (Playwright) to measure the text of SVG pictures."""
    if not os.path.exists(CHROMIUM):
        pytest.fail("the drawing tests measure text in Debian's Chromium at /usr/bin/chromium: "
                    "run `sh .ci/system-packages` first")
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser.new_page()
        browser.close()
