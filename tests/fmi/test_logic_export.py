"""A Compare/Logic/DataTypeConversion chain with typed steps exported whole as one native FMU
(FMI 2 and 3, ME and CS): it passes fmpy's validation and fmpy's runs of it give the native
diagram's values row by row. Each FMU is built once per module."""
import shutil

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

import cosim
from cosim.fmi.export import export_blocks

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

# q = floor(3 sin(pi t + 0.1)) as an int; on = (q > k or s > 0.5) xor gate, k and gate typed
# steps; flag = not on, back to float64; q back to float64
CHAIN = """
connections = ["s.y -> q.u", "s.y -> high.u", "q.y -> more.u1", "k.y -> more.u2", "more.y -> any.u1",
               "high.y -> any.u2", "any.y -> flip.u1", "gate.y -> flip.u2", "flip.y -> off.u1",
               "off.y -> flag.u", "q.y -> qf.u"]
log = ["flag.y", "qf.y", "flip.y"]

[simulation]
t_end = 4.0
output_interval = 0.01

[blocks.s]
type = "Sine"
amplitude = 3.0
frequency = 0.5
phase = 0.1

[blocks.q]
type = "DataTypeConversion"
dtype = "int"
rounding = "floor"

[blocks.k]
type = "Step"
dtype = "int"
step_time = 1.3
initial = 0
final = 2

[blocks.more]
type = "Compare"
op = ">"
dtype = "int"

[blocks.high]
type = "Compare"
op = ">"
threshold = 0.5

[blocks.any]
type = "Logic"
op = "or"

[blocks.gate]
type = "Step"
dtype = "bool"
step_time = 2.5
initial = false
final = true

[blocks.flip]
type = "Logic"
op = "xor"

[blocks.off]
type = "Logic"
op = "not"

[blocks.flag]
type = "DataTypeConversion"
input_dtype = "bool"
dtype = "float64"

[blocks.qf]
type = "DataTypeConversion"
input_dtype = "int"
dtype = "float64"
"""
COLUMNS = ("flag.y", "qf.y", "flip.y")


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    out = tmp_path_factory.mktemp("logic_export")
    path = out / "chain.toml"
    path.write_text(CHAIN)
    fmus = {fmi: str(export_blocks(cosim.load(str(path)), None, out / f"chain{fmi}.fmu", fmi=fmi))
            for fmi in ("2", "3")}
    return cosim.load(str(path)).simulate(), fmus


@pytest.mark.parametrize("fmi", ("2", "3"))
def test_the_exported_chain_passes_fmpy_validation(chain, fmi):
    assert validate_fmu(chain[1][fmi]) == []
    outputs = {v.name for v in fmpy.read_model_description(chain[1][fmi]).modelVariables
               if v.causality == "output"}
    assert outputs == set(COLUMNS)


@pytest.mark.parametrize("fmi", ("2", "3"))
@pytest.mark.parametrize("kind", ("ModelExchange", "CoSimulation"))
def test_the_exported_chain_runs_in_fmpy_like_the_native_diagram(chain, fmi, kind):
    native, fmus = chain
    ref = fmpy.simulate_fmu(fmus[fmi], fmi_type=kind, stop_time=4.0, output_interval=0.01,
                            output=list(COLUMNS))
    for column in COLUMNS:
        assert set(np.unique(native[column])) >= {0.0, 1.0}
    assert set(np.unique(native["qf.y"])) == {-3.0, -2.0, -1.0, 0.0, 1.0, 2.0}
    assert np.any(np.isclose(native.time, 1.3)) and np.any(np.isclose(native.time, 2.5))
    grid = np.round(np.arange(401) * 0.01, 9)
    grid = grid[~np.isin(grid, (1.3, 2.5))]          # the steps' times: compare either side only
    for column in COLUMNS:
        np.testing.assert_array_equal(_at(ref["time"], ref[column], grid), _at(native.time, native[column], grid),
                                      err_msg=column)


def _at(time, values, grid):
    """values at the grid times (the last row of a time that has several: after its events)."""
    last = {t: v for t, v in zip(np.round(time, 9), values)}
    return np.array([last[t] for t in grid])
