"""Session fixtures of the FMU import tests: FMUs built once per session by real tools
(PythonFMU for Co-Simulation models, the project's exporter for C models)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PYTHONFMU_MODELS = Path(__file__).resolve().parent / "pythonfmu_models"


@pytest.fixture(scope="session")
def python_fmus(tmp_path_factory):
    """{model class name: path} of the PythonFMU models, built with `pythonfmu build`."""
    out = tmp_path_factory.mktemp("pythonfmu")
    built = {}
    for source, name in (("dahlquist.py", "Dahlquist"), ("vanderpol.py", "VanDerPol"),
                         ("bouncing_ball.py", "BouncingBall")):
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(PYTHONFMU_MODELS / source), "-d", str(out)],
                       check=True, capture_output=True)
        built[name] = str(out / f"{name}.fmu")
    return built


@pytest.fixture(scope="session")
def oscillator_fmus(tmp_path_factory):
    """{FMI version: path} of the exporter's test oscillator (tests/fmi/models.py), Model
    Exchange and Co-Simulation in one FMU, built with gcc."""
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    from cosim.fmi.export import export_fmu
    from tests.fmi.models import oscillator_model
    out = tmp_path_factory.mktemp("oscillator")
    return {fmi: str(export_fmu(oscillator_model(f"osc{fmi}"), out / f"osc{fmi}.fmu", fmi, "both"))
            for fmi in (2, 3)}
