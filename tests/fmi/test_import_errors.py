"""Clear one-line errors of the FMU block, with real FMUs (PythonFMU) and broken copies."""
import logging
import zipfile

import pytest

from cosim_blocks.sources import Constant
from cosim import loader
from cosim.diagram import Diagram
from cosim.errors import CosimError, DiagramError, SimulationError
from cosim.fmi.block import FMU
from cosim.fmi.errors import FMUError


def _one_line(exc):
    text = str(exc.value)
    assert "\n" not in text, text
    return text


def test_missing_file(tmp_path):
    with pytest.raises(FMUError, match="file not found") as exc:
        FMU("f", path=str(tmp_path / "nothing.fmu"))
    assert "block 'f'" in _one_line(exc) and "nothing.fmu" in str(exc.value)


def test_not_a_zip(tmp_path):
    bad = tmp_path / "text.fmu"
    bad.write_text("this is not an FMU")
    with pytest.raises(FMUError, match="not an FMU \\(not a zip archive\\)") as exc:
        FMU("f", path=str(bad))
    _one_line(exc)


def test_a_zip_without_model_description(tmp_path):
    bad = tmp_path / "empty.fmu"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("readme.txt", "hello")
    with pytest.raises(FMUError, match="no modelDescription.xml"):
        FMU("f", path=str(bad))


def _copy(src, dst, drop=(), replace=None):
    """A copy of an FMU without the members starting with `drop`, modelDescription.xml edited."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if any(item.filename.startswith(p) for p in drop):
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and replace:
                data = data.decode().replace(*replace).encode()
            zout.writestr(item, data)
    return str(dst)


def test_no_binary_for_this_platform(python_fmus, tmp_path):
    fmu = _copy(python_fmus["Dahlquist"], tmp_path / "win.fmu", drop=("binaries/linux64",))
    with pytest.raises(FMUError, match="no binary for this platform.*binaries for: win64") as exc:
        FMU("f", path=fmu, step=0.1)
    _one_line(exc)


def test_unsupported_fmi_version(python_fmus, tmp_path):
    fmu = _copy(python_fmus["Dahlquist"], tmp_path / "v1.fmu",
                replace=('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    with pytest.raises(FMUError, match="FMI version 1.0 is not supported"):
        FMU("f", path=fmu, step=0.1)


def test_unsupported_interface(python_fmus):
    with pytest.raises(FMUError, match="does not offer Model Exchange \\(it offers: Co-Simulation\\)"):
        FMU("f", path=python_fmus["Dahlquist"], interface="me")


def test_unknown_start_variable(python_fmus):
    with pytest.raises(FMUError, match="start value for unknown variable 'kk' "
                                       "\\(parameters and inputs: k, x0, fail_at, u\\)") as exc:
        FMU("f", path=python_fmus["Dahlquist"], step=0.1, start={"kk": 1.0})
    _one_line(exc)


@pytest.mark.parametrize("start, message", [
    ({"k": "fast"}, "start value of 'k' \\(Real\\) must be a number, got 'fast'"),
    ({"k": True}, "start value of 'k' \\(Real\\) must be a number, got True"),
    ({"substeps": 2.5}, "start value of 'substeps' \\(Integer\\) must be an integer, got 2.5"),
    ({"x": [1.0]}, "start value of 'x' needs a list of 2 values"),
    ({"x[1]": 1.0}, "cannot set a start value of 'x\\[1\\]': the FMU calculates it"),
])
def test_wrong_start_values(python_fmus, start, message):
    fmu = python_fmus["VanDerPol" if "substeps" in start or any("x" in k for k in start)
                      else "Dahlquist"]
    with pytest.raises(FMUError, match=message) as exc:
        FMU("f", path=fmu, step=0.1, start=start)
    _one_line(exc)


def test_wrong_start_value_in_a_diagram_file_names_file_and_line(python_fmus, tmp_path):
    path = tmp_path / "d.toml"
    path.write_text(f'[blocks.f]\ntype = "FMU"\npath = "{python_fmus["Dahlquist"]}"\nstep = 0.1\n'
                    'start = {k = "fast"}\n')
    with pytest.raises(DiagramError, match="d.toml:\\d+: .*start value of 'k'"):
        loader.load(path)


def test_a_failing_fmi_call_quotes_the_fmus_log_message(python_fmus, caplog):
    """doStep raises inside the FMU at t = 0.3 s: the run stops with the FMU's own message,
    keeps the result up to then, and frees the instance."""
    d = Diagram("fail")
    fmu = d.add(FMU("dq", path=python_fmus["Dahlquist"], step=0.1, start={"fail_at": 0.3}))
    d.add(Constant("u", value=0.0))
    d.connect("u.y", "dq.u")
    with caplog.at_level(logging.WARNING, logger="cosim"), pytest.raises(SimulationError) as exc:
        d.simulate(t_end=1.0)
    text = _one_line(exc)
    assert "block 'dq'" in text and "doStep(t = 0.3 s" in text and "status fatal" in text
    assert "Dahlquist failed on purpose at t = 0.3" in text
    assert exc.value.partial.time[-1] == pytest.approx(0.2)     # the last recorded hit
    assert fmu._instance is None
    assert any("failed on purpose" in r.getMessage() for r in caplog.records)
    assert isinstance(exc.value, CosimError)
