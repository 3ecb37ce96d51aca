"""Hostile SSP archives (issue 24 items 1-3, 7): sources out of the archive (components,
parameter bindings, parameter mappings), zip bombs, XML tricks in each document kind (SSD,
SSV, SSM), and what is unpacked (only what the SSD uses, removed after a failed load)."""
import gc
import os
import re
import zipfile

import pytest

import cosim
from cosim.errors import CosimError
from tests.fmi.test_hostile_fmu import SECRET, add_raw, xml_tricks, zeros_deflated

from .test_import import HEAD, TAIL, ssv

MAPPING = ('<ssm:ParameterMapping version="1.0" '
           'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping">'
           '<ssm:MappingEntry source="gain1" target="P[1]"/></ssm:ParameterMapping>')


def one_pd(source="resources/pd.fmu", bindings=""):
    return (HEAD.format(name="one") + '<ssd:System name="root"><ssd:Elements>'
            f'<ssd:Component name="pd" source="{source}">{bindings}</ssd:Component>'
            "</ssd:Elements></ssd:System>" + TAIL)


def binding(source, mapping=None):
    inner = f'<ssd:ParameterMapping source="{mapping}"/>' if mapping else ""
    return (f'<ssd:ParameterBindings><ssd:ParameterBinding source="{source}">{inner}'
            '</ssd:ParameterBinding></ssd:ParameterBindings>')


def ssp(path, ssd, fmu, extra=None):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(fmu, "resources/pd.fmu")
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return str(path)


@pytest.fixture
def planted(tmp_path, fmus, monkeypatch):
    """The temporary folder is tmp_path/tmp; a planted copy of the FMU and a secret .ssv wait
    above it (where '../' from an unpacked archive lands)."""
    tmp = tmp_path / "tmp"
    (tmp / "a").mkdir(parents=True)
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    for where in (tmp_path, tmp):
        (where / "x.fmu").write_bytes(open(fmus["pd"], "rb").read())
        (where / "secret.ssv").write_text(ssv("secret", {"D[1]": 99.0}))
        (where / "m.ssm").write_text(MAPPING)
    return tmp


def leftovers(tmp):
    return [p for p in os.listdir(tmp) if p.startswith("cosim_")]


def test_the_archive_loads(fmus, planted, tmp_path):
    diagram = cosim.load(ssp(tmp_path / "ok.ssp", one_pd(bindings=binding("resources/g.ssv", "resources/m.ssm")),
                             fmus["pd"], {"resources/g.ssv": ssv("g", {"gain1": 1.5}),
                                          "resources/m.ssm": MAPPING}))
    assert dict((v.name, value) for v, value in diagram.blocks["pd"].start_values)["P[1]"] == 1.5


@pytest.mark.parametrize("source", ["../x.fmu", "../../x.fmu", "resources/../../x.fmu", "a/../../x.fmu"])
def test_a_component_source_out_of_the_archive_is_refused(fmus, planted, tmp_path, source):
    with pytest.raises(CosimError) as exc:
        cosim.load(ssp(tmp_path / "out.ssp", one_pd(source), fmus["pd"]))
    text = str(exc.value)
    assert "\n" not in text and "component 'pd'" in text
    assert f"source '{source}' points outside the archive" in text
    assert leftovers(planted) == []


@pytest.mark.parametrize("source", ["resources/pd.fmu?x=1", "resources/pd.fmu#frag", "resources/pd.fmu?",
                                    "resources/pd.fmu#"])
def test_a_source_with_a_query_or_fragment_is_refused_naming_it(fmus, planted, tmp_path, source):
    """Issue 24: the query or fragment was dropped and resources/pd.fmu loaded."""
    with pytest.raises(CosimError, match=rf"component 'pd': source '{re.escape(source)}': a query or "
                                         rf"fragment is not supported"):
        cosim.load(ssp(tmp_path / "q.ssp", one_pd(source), fmus["pd"]))
    with pytest.raises(CosimError, match=r"source 'resources/g.ssv\?v=2': a query or fragment"):
        cosim.load(ssp(tmp_path / "b.ssp", one_pd(bindings=binding("resources/g.ssv?v=2")), fmus["pd"],
                       {"resources/g.ssv": ssv("g", {"gain1": 1.5})}))
    assert leftovers(planted) == []


@pytest.mark.parametrize("source, mapping, named", [
    ("../secret.ssv", None, "../secret.ssv"), ("../../secret.ssv", None, "../../secret.ssv"),
    ("resources/g.ssv", "../../m.ssm", "../../m.ssm")])
def test_binding_and_mapping_sources_out_of_the_archive_are_refused(fmus, planted, tmp_path, source,
                                                                      mapping, named):
    path = ssp(tmp_path / "bind.ssp", one_pd(bindings=binding(source, mapping)), fmus["pd"],
               {"resources/g.ssv": ssv("g", {"gain1": 1.5})})
    with pytest.raises(CosimError, match=f"source '{named}' points outside the archive"):
        cosim.load(path)
    assert leftovers(planted) == []


def test_an_ssd_on_disk_reads_nothing_outside_its_folder(fmus, tmp_path):
    """A loose SystemStructure.ssd: its sources stay in its folder, links out too."""
    folder = tmp_path / "model"
    (folder / "resources").mkdir(parents=True)
    (tmp_path / "pd.fmu").write_bytes(open(fmus["pd"], "rb").read())
    os.symlink(tmp_path / "pd.fmu", folder / "resources" / "link.fmu")
    for source in ("../pd.fmu", "resources/link.fmu"):
        (folder / "SystemStructure.ssd").write_text(one_pd(source))
        with pytest.raises(CosimError, match=f"source '{source}' points outside the folder of the SSD"):
            cosim.load(folder / "SystemStructure.ssd")


def test_only_what_the_ssd_uses_is_unpacked(fmus, planted, tmp_path):
    path = ssp(tmp_path / "docs.ssp", one_pd(), fmus["pd"], {"documentation/manual.html": "<p>x</p>",
                                                              "resources/unused.fmu": b"PK",
                                                              "resources/other.ssv": ssv("o", {})})
    diagram = cosim.load(path)
    folder = diagram.ssp_files.folder
    found = sorted(os.path.relpath(os.path.join(d, f), folder) for d, _, files in os.walk(folder) for f in files)
    assert found == ["resources/pd.fmu"]
    assert os.stat(folder).st_mode & 0o777 == 0o700


@pytest.mark.parametrize("name", ["SystemStructure.ssd", "resources/big.bin"])
def test_a_zip_bomb_in_an_ssp_is_refused(fmus, planted, tmp_path, name):
    path = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.write(fmus["pd"], "resources/pd.fmu")
        if name != "SystemStructure.ssd":
            z.writestr("SystemStructure.ssd", one_pd())
    add_raw(path, name, 2**30, *zeros_deflated(2**30))
    with pytest.raises(CosimError, match=f"member '{name}' inflates to 1024 MiB"):
        cosim.load(path)
    assert leftovers(planted) == []


def _with_trick(document, trick, secret):
    """The XML document with one of the tricks of tests/fmi/test_hostile_fmu.py."""
    before, inside = xml_tricks(secret)[trick]
    root = document.index("<", document.index("?>") + 2 if document.startswith("<?xml") else 0)
    body = document[root:]
    tag = body[1:body.index(" ")]
    before = before.replace("fmiModelDescription", tag)
    close = body.index(">") + 1
    return document[:root] + before + body[:close] + inside + body[close:]


@pytest.mark.parametrize("trick", ["external entity", "parameter entity", "network", "billion laughs",
                                   "xinclude"])
@pytest.mark.parametrize("kind", ["SSD", "SSV", "SSM"])
def test_xml_tricks_in_ssp_documents_are_refused(fmus, planted, tmp_path, kind, trick):
    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET)
    documents = {"SSD": one_pd(bindings=binding("resources/g.ssv", "resources/m.ssm")),
                 "SSV": ssv("g", {"gain1": 1.5}), "SSM": MAPPING}
    documents[kind] = _with_trick(documents[kind], trick, secret)
    path = ssp(tmp_path / "xml.ssp", documents["SSD"], fmus["pd"],
               {"resources/g.ssv": documents["SSV"], "resources/m.ssm": documents["SSM"]})
    with pytest.raises(CosimError) as exc:
        cosim.load(path)
    text = str(exc.value)
    assert "\n" not in text and SECRET not in text
    assert ("is not allowed in this document" in text or "Maximum entity amplification" in text), text
    assert {"SSD": "SystemStructure.ssd", "SSV": "g.ssv", "SSM": "m.ssm"}[kind] in text
    assert leftovers(planted) == []


def test_a_failed_load_leaves_no_unpacked_folder(fmus, planted, tmp_path):
    bad = one_pd().replace('<ssd:Component name="pd" source="resources/pd.fmu">',
                           '<ssd:Component name="pd" source="resources/pd.fmu"><ssd:Connectors>'
                           '<ssd:Connector name="nope" kind="input"/></ssd:Connectors>')
    with pytest.raises(CosimError, match="connector 'nope' names no variable"):
        cosim.load(ssp(tmp_path / "bad.ssp", bad, fmus["pd"]))
    assert leftovers(planted) == []


BROKEN = os.path.join(os.path.dirname(__file__), "..", "data", "broken", "ssp")
BROKEN_SSD = {
    "external_entity.ssd": "not valid XML (Attribute references external entity 'secret'",
    "parameter_entity.ssd": "a DOCTYPE (a DTD with entities) is not allowed in this document",
    "billion_laughs.ssd": "not valid XML (Maximum entity amplification",
    "xinclude.ssd": "XInclude is not allowed in this document",
    "source_outside.ssd": "component 'planted': source '../../../x.fmu' points outside the folder of the SSD",
    "binding_outside.ssd": "source '../../../../etc/secret.ssv' points outside the folder of the SSD",
}


@pytest.mark.parametrize("name", sorted(BROKEN_SSD))
def test_the_broken_ssd_files_are_one_line_errors(capsys, name):
    """tests/data/broken/ssp: loose SSD files with the same tricks, through `cosim check`."""
    from cosim.cli import main
    path = os.path.join(BROKEN, name)
    assert main(["check", path]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and path in err, err
    assert BROKEN_SSD[name] in err and "root:x:" not in err


def _nested(source):
    return (HEAD.format(name="outer") + '<ssd:System name="root"><ssd:Elements>'
            f'<ssd:Component name="inner" source="{source}" type="application/x-ssp-definition"/>'
            "</ssd:Elements></ssd:System>" + TAIL)


def test_an_ssd_inside_the_archive_resolves_its_sources_from_its_own_folder(fmus, planted, tmp_path):
    """resources/sub/inner.ssd names '../pd.fmu' (resources/pd.fmu): found in the archive; one
    that names '../../../x.fmu' reaches out of it and is refused."""
    inner = one_pd("../pd.fmu")
    diagram = cosim.load(ssp(tmp_path / "nested.ssp", _nested("resources/sub/inner.ssd"), fmus["pd"],
                             {"resources/sub/inner.ssd": inner}))
    assert "pd" in diagram.blocks["inner"].diagram.blocks
    del diagram
    gc.collect()
    assert leftovers(planted) == []                # removed with the diagram
    path = ssp(tmp_path / "out.ssp", _nested("resources/sub/inner.ssd"), fmus["pd"],
               {"resources/sub/inner.ssd": one_pd("../../../x.fmu")})
    with pytest.raises(CosimError, match="source '../../../x.fmu' points outside the archive"):
        cosim.load(path)
    assert leftovers(planted) == []


def test_two_components_of_one_fmu_unpack_it_once(fmus, planted, tmp_path):
    two = one_pd().replace("</ssd:Elements>", '<ssd:Component name="pd2" source="resources/pd.fmu"/>'
                                              "</ssd:Elements>")
    diagram = cosim.load(ssp(tmp_path / "two.ssp", two, fmus["pd"]))
    assert diagram.blocks["pd"].path == diagram.blocks["pd2"].path
