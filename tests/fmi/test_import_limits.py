"""Broken model descriptions (issue 24 item 9, issue 23 item 15): each refused or warned with
the variable's name, before anything large is allocated.  The FMUs are zip archives made
here (a model description and an empty file where the binary would be: nothing is loaded)."""
import logging
import re
import zipfile

import pytest

from cosim.diagram import Diagram
from cosim.fmi.block import FMU
from cosim.fmi.errors import FMUError

HEAD2 = ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" '
         'modelName="m" guid="{0}" {attrs}>\n<CoSimulation modelIdentifier="m"/>\n<DefaultExperiment stepSize="0.1"/>\n<ModelVariables>\n')
HEAD3 = ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" '
         'modelName="m" instantiationToken="{0}">\n<CoSimulation modelIdentifier="m"/>\n'
         '<ModelVariables>\n<Float64 name="time" valueReference="0" causality="independent"/>\n')


def fmu(tmp_path, body, structure="", fmi=2, attrs="", binary=True):
    """An .fmu of this model description (FMI 2 ScalarVariables or FMI 3 variables)."""
    text = (HEAD2.replace("{attrs}", attrs) if fmi == 2 else HEAD3) + body + \
        f"</ModelVariables>\n<ModelStructure>{structure}</ModelStructure>\n</fmiModelDescription>\n"
    path = tmp_path / "m.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", text)
        if binary:
            z.writestr(f"binaries/{'linux64' if fmi == 2 else 'x86_64-linux'}/m.so", b"")
    return str(path)


def outputs2(names, extra=""):
    body = "".join(f'<ScalarVariable name="{n}" valueReference="{k}" causality="output">'
                   f'<Real {extra}/></ScalarVariable>\n' for k, n in enumerate(names))
    structure = "<Outputs>" + "".join(f'<Unknown index="{k + 1}"/>' for k in range(len(names))) + \
        "</Outputs>"
    return body, structure


def test_two_billion_event_indicators_are_refused(tmp_path):
    body, structure = outputs2(["y"])
    path = fmu(tmp_path, body, structure, attrs='numberOfEventIndicators="2000000000"')
    with pytest.raises(FMUError, match=r"block 'c' \(FMU '.*m.fmu'\): numberOfEventIndicators = "
                                       r"2000000000 \(from 0 to 1000000 are supported\)"):
        FMU("c", path=path)


def test_an_array_of_a_hundred_million_elements_is_refused(tmp_path):
    body = ('<Float64 name="y" valueReference="1" causality="output"><Dimension start="100000000"/>'
            '</Float64>\n')
    path = fmu(tmp_path, body, '<Output valueReference="1"/>', fmi=3)
    with pytest.raises(FMUError, match=r"variable 'y' has 100000000 elements \(shape \(100000000,\); "
                                       r"from 1 to 1000000 are supported\)"):
        FMU("c", path=path)


@pytest.mark.parametrize("name", ("y[100000000]", "y[0]"))
def test_an_element_far_from_1_is_a_port_of_its_own(tmp_path, caplog, name):
    body, structure = outputs2([name])
    with caplog.at_level(logging.WARNING, logger="cosim"):
        block = FMU("c", path=fmu(tmp_path, body, structure))
    assert [(p.name, p.size) for p in block.outputs] == [(name, 1)]
    assert f"output '{name}': the elements of 'y' are not numbered 1, 2, ... without gaps; " \
           f"each is a port of its own" in caplog.text


def test_twenty_thousand_outputs_load_and_check(tmp_path):
    """The port lookup is linear: 16 k outputs took 18 s when each output searched them all."""
    body, structure = outputs2([f"y{k}" for k in range(20000)])
    d = Diagram("wide")
    d.add(FMU("c", path=fmu(tmp_path, body, structure), validate=False))
    d.log("c.y19999")
    assert len(d.blocks["c"].outputs) == 20000 and d.check().logged == [("c", "y19999")]


def test_min_above_max_and_a_nan_start_are_warned_by_name(tmp_path, caplog):
    body = ('<ScalarVariable name="k" valueReference="0" causality="parameter" variability="fixed">'
            '<Real start="1" min="2" max="1"/></ScalarVariable>\n'
            '<ScalarVariable name="g" valueReference="1" causality="parameter" variability="fixed">'
            '<Real start="NaN"/></ScalarVariable>\n')
    with caplog.at_level(logging.WARNING, logger="cosim"):
        block = FMU("c", path=fmu(tmp_path, body), start={"k": 5.0}, validate=False)
    assert "variable 'k' has min = 2 > max = 1 (its range is not checked)" in caplog.text
    assert "variable 'g' has the start value NaN" in caplog.text
    assert [(v.name, x) for v, x in block.start_values] == [("k", 5.0)]


def test_a_value_out_of_a_sound_range_is_still_refused(tmp_path):
    body = ('<ScalarVariable name="k" valueReference="0" causality="parameter" variability="fixed">'
            '<Real start="1" min="0" max="2"/></ScalarVariable>\n')
    with pytest.raises(FMUError, match=r"start value of 'k' \(Real\) = 5.0 is outside \[0, 2\]"):
        FMU("c", path=fmu(tmp_path, body), start={"k": 5.0})


def test_a_broken_reference_is_refused(tmp_path):
    body = ('<Float64 name="y" valueReference="1" causality="output"><Dimension valueReference="7"/>'
            '</Float64>\n')
    path = fmu(tmp_path, body, '<Output valueReference="1"/>', fmi=3)
    with pytest.raises(FMUError, match="invalid modelDescription.xml: it refers to value reference "
                                       "7, which no variable has"):
        FMU("c", path=path)


@pytest.mark.parametrize("body, message", [
    ('<Float64 name="y" valueReference="1" causality="output"><Dimension valueReference="1"/></Float64>',
     "variable 'y': its <Dimension> refers to its own value reference 1: an array cannot be sized by "
     "itself (a dimension refers to a structural parameter)"),
    ('<Float64 name="y" valueReference="1" causality="output" start="1 2"><Dimension valueReference="1"/>'
     '</Float64>', "variable 'y': its <Dimension> refers to its own value reference 1"),
    ('<UInt64 name="n" valueReference="2" causality="structuralParameter" variability="tunable"/>'
     '<Float64 name="y" valueReference="1" causality="output"><Dimension valueReference="2"/></Float64>',
     "variable 'y': its <Dimension> refers to 'n' (value reference 2), which has no start value"),
    ('<UInt64 name="n" valueReference="2" causality="structuralParameter" variability="tunable" start="2.5"/>'
     '<Float64 name="y" valueReference="1" causality="output"><Dimension valueReference="2"/></Float64>',
     "variable 'y': its <Dimension> refers to 'n' (value reference 2), which has the start '2.5', not a "
     "whole number"),
    ('<Float64 name="y" valueReference="1" causality="output"><Dimension start="two"/></Float64>',
     "variable 'y': <Dimension start='two'> is not a whole number")])
def test_a_dimension_that_gives_no_size_is_refused_naming_the_variable(tmp_path, body, message):
    """Issue 24: a dimension pointing at its own variable ended in fmpy's "int() argument must
    be a string, ... not 'NoneType'"."""
    path = fmu(tmp_path, body + "\n", '<Output valueReference="1"/>', fmi=3)
    with pytest.raises(FMUError, match=re.escape(message)):
        FMU("c", path=path)


def test_an_illegal_causality_and_variability_pair_is_refused(tmp_path):
    body = ('<ScalarVariable name="u" valueReference="0" causality="input" variability="fixed">'
            '<Real start="0"/></ScalarVariable>\n')
    with pytest.raises(FMUError, match='invalid modelDescription.xml: Variable "u" \\(line 6\\) has '
                                       'an illegal combination of causality="input" and '
                                       'variability="fixed"'):
        FMU("c", path=fmu(tmp_path, body))


def test_an_empty_binaries_folder_says_it_is_empty(tmp_path):
    """Issue 23.15: the folder binaries/linux64/ exists but holds nothing."""
    body, structure = outputs2(["y"])
    path = fmu(tmp_path, body, structure, binary=False)
    with zipfile.ZipFile(path, "a") as z:
        z.writestr("binaries/linux64/", b"")
    with pytest.raises(FMUError, match=r"no binary for this platform: binaries/linux64/m.so is "
                                       r"missing; the folder binaries/linux64/ is empty$"):
        FMU("c", path=path)
