"""Hostile FMU archives (issue 24 items 1-3, 7, 8): paths out of the archive, planted folders,
zip bombs, XML tricks, damaged members, truncated binaries and archives of many members.
Each archive is a real FMU compiled by the test (tests/fmi/cfmu.py), then edited."""
import gc
import os
import shutil
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import pytest

from cosim import archive, safexml
from cosim.diagram import Diagram
from cosim.errors import CosimError
from cosim.fmi.block import FMU
from cosim.fmi.errors import FMUError
from cosim_blocks.sources import Constant
from tests.fmi.cfmu import build, gain

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

GAIN_C, GAIN_VARS = gain(2.0)
SO = "binaries/linux64/Gain.so"
SECRET = "top-secret-4711"


@pytest.fixture(scope="module")
def gain(tmp_path_factory):
    return build(tmp_path_factory.mktemp("gain"), "Gain", 2, GAIN_C, GAIN_VARS,
                 experiment='<DefaultExperiment stepSize="0.1"/>')


def edited(src, dst, replace=None, drop=(), add=(), compression=zipfile.ZIP_DEFLATED):
    """A copy of the FMU: modelDescription.xml edited (old, new), members dropped or added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", compression) as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and replace:
                data = data.decode().replace(*replace).encode()
            zout.writestr(item.filename, data)
        for name, data in add:
            zout.writestr(name, data)
    return str(dst)


def patch_central(path, name, offset, fmt, value):
    """Overwrite a field of a member's central-directory header (and of its local header,
    at offset - 2) in place: flags at 8, method at 10, CRC at 16."""
    data = bytearray(Path(path).read_bytes())
    end = data.rfind(b"PK\x05\x06")
    count, _, pos = struct.unpack_from("<HII", data, end + 10)
    for _ in range(count):
        n, m, k = struct.unpack_from("<HHH", data, pos + 28)
        if data[pos + 46:pos + 46 + n].decode() == name:
            struct.pack_into(fmt, data, pos + offset, value)
            local = struct.unpack_from("<I", data, pos + 42)[0]
            struct.pack_into(fmt, data, local + offset - 2, value)
        pos += 46 + n + m + k
    Path(path).write_bytes(data)


def loaded(path):
    """Load and run the FMU block in a small diagram (Co-Simulation unpacks at initialize)."""
    d = Diagram("d")
    d.add(FMU("f", path=path, step=0.1))
    d.add(Constant("c", value=1.0))
    d.connect("c.y", "f.u")
    return d.simulate(t_end=0.3)


def one_line(exc):
    text = str(exc.value)
    assert "\n" not in text and "block 'f'" in text, text
    return text


def test_the_gain_fmu_runs(gain):
    assert loaded(gain)["f.y"][-1] == pytest.approx(2.0)


# -- item 1: paths out of the archive, planted folders --------------------------------------------
def _library(tmp_path, name, code):
    source = tmp_path / f"{name}.c"
    source.write_text(code)
    subprocess.run(["gcc", "-shared", "-fPIC", str(source), "-o", str(tmp_path / f"{name}.so")], check=True)
    return (tmp_path / f"{name}.so").read_bytes()


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    """(library bytes, mark): a shared library whose constructor creates the file `mark`."""
    folder = tmp_path_factory.mktemp("planted")
    mark = folder / "mark"
    code = (f'#include <stdio.h>\n__attribute__((constructor)) static void run(void) '
            f'{{ FILE *f = fopen("{mark}", "w"); if (f) fclose(f); }}\n')
    return _library(folder, "evil", code), mark


@pytest.mark.parametrize("identifier", ["../../../evil", "/tmp/evil_cosim_test", "a/b", "..", ""])
def test_a_model_identifier_with_a_path_is_refused(gain, tmp_path, planted, identifier):
    """A planted library (its constructor would leave a mark) is never loaded: the
    modelIdentifier names the binary and must be a C identifier."""
    evil, mark = planted
    fmu = edited(gain, tmp_path / "id.fmu", replace=('modelIdentifier="Gain"', f'modelIdentifier="{identifier}"'),
                 add=[(f"binaries/linux64/{identifier}.so", evil)] if identifier.startswith("a") else [])
    with pytest.raises(CosimError, match="modelIdentifier .* is not a C identifier") as exc:
        loaded(fmu)
    one_line(exc)
    assert not mark.exists()


def test_unpacked_into_a_new_private_folder_never_reused(gain, tmp_path, monkeypatch):
    """TMPDIR is shared: folders planted there under any name are never used; each block
    unpacks into a new folder of mode 0700 (named without the modelIdentifier) and removes it."""
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    for planted in ("cosim_fmu_Gain_", "cosim_unpacked_", "cosim_fmu_Gain_x"):
        (tmp_path / planted / "binaries" / "linux64").mkdir(parents=True)
    before = set(os.listdir(tmp_path))
    blocks = [FMU(f"f{k}", path=gain, step=0.1) for k in range(2)]
    folders = [b._unzipped() for b in blocks]
    assert folders[0] != folders[1]
    for folder in folders:
        assert os.path.dirname(folder) == str(tmp_path) and os.path.basename(folder) not in before
        assert os.stat(folder).st_mode & 0o777 == 0o700 and "Gain" not in os.path.basename(folder)
        assert sorted(os.listdir(folder)) == ["binaries", "modelDescription.xml"]
    del blocks, folders
    gc.collect()
    assert set(os.listdir(tmp_path)) == before


def test_only_what_is_used_is_unpacked(gain, tmp_path):
    fmu = edited(gain, tmp_path / "docs.fmu", add=[("documentation/index.html", b"<p>x</p>"),
                                                   ("sources/a.c", b"int a;"),
                                                   ("binaries/win64/Gain.dll", b"MZ"),
                                                   ("resources/table.txt", b"1 2 3")])
    block = FMU("f", path=fmu, step=0.1)
    folder = block._unzipped()
    found = sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*") if p.is_file())
    assert found == [SO, "modelDescription.xml", "resources/table.txt"]


@pytest.mark.parametrize("name", ["../outside.txt", "/abs.txt", "a/../../x.txt", "a\\b.txt"])
def test_a_member_with_an_unsafe_path_is_refused(gain, tmp_path, name):
    fmu = edited(gain, tmp_path / "slip.fmu", add=[(name, b"x")])
    with pytest.raises(FMUError, match="unsafe path") as exc:
        FMU("f", path=fmu, step=0.1)
    assert name in one_line(exc)


# -- item 2: zip bombs --------------------------------------------------------------------------------
def zeros_deflated(size, chunk=16 * 2**20):
    """(deflate stream, CRC) of `size` zero bytes: one chunk compressed and fully flushed
    gives the same bytes each time, so the stream is that block repeated (fast)."""
    z = zlib.compressobj(9, zlib.DEFLATED, -15)
    zeros = bytes(chunk)
    block = z.compress(zeros) + z.flush(zlib.Z_FULL_FLUSH)
    crc = 0
    for _ in range(size // chunk):
        crc = zlib.crc32(zeros, crc)
    return block * (size // chunk) + z.flush(), crc


def add_raw(path, name, size, data, crc):
    """Append a deflated member written as given (its sizes and CRC declared as given)."""
    with zipfile.ZipFile(path, "a") as z:
        info = zipfile.ZipInfo(name)
        info.compress_type = zipfile.ZIP_DEFLATED
        info.file_size, info.compress_size, info.CRC = size, len(data), crc
        info.header_offset = z.start_dir
        z.fp.seek(z.start_dir)
        z.fp.write(info.FileHeader(zip64=False) + data)
        z.start_dir = z.fp.tell()
        z.filelist.append(info)
        z.NameToInfo[name] = info
        z._didModify = True
    return str(path)


def _bomb(src, dst, name, size):
    """The FMU with a member `name` of `size` zero bytes, deflated (about size / 1000 bytes)."""
    shutil.copy(src, dst)
    return add_raw(dst, name, size, *zeros_deflated(size))


@pytest.mark.parametrize("name", ["documentation/big.bin", "modelDescription.xml"])
@pytest.mark.parametrize("size, message", [
    (2**30, r"inflates to 1024 MiB \(at most 512 MiB per member\)"),
    (64 * 2**20, r"inflates 10\d\d times its compressed size \(a zip bomb\? at most 200 times")],
    ids=("1GiB", "64MiB"))
def test_a_zip_bomb_is_refused_before_inflating(gain, tmp_path, name, size, message):
    """About 1 MB that inflates to 1 GiB (a documentation file, or the model description
    itself), or 64 kB to 64 MiB: refused from the archive's directory, nothing unpacked."""
    fmu = _bomb(edited(gain, tmp_path / "base.fmu", drop=(name,)), tmp_path / "bomb.fmu", name, size)
    assert os.path.getsize(fmu) < size / 900
    with pytest.raises(CosimError, match=f"member '{name}' {message}") as exc:
        loaded(fmu)
    one_line(exc)


def test_the_total_and_the_member_sizes_are_bounded(gain, tmp_path, monkeypatch):
    """The limits at small scale (the real ones are 512 MiB a member, 1 GiB in all)."""
    monkeypatch.setattr(archive, "MAX_MEMBER_BYTES", 3 * 2**20)
    monkeypatch.setattr(archive, "MAX_TOTAL_BYTES", 5 * 2**20)
    noise = os.urandom(2**20)
    fmu = edited(gain, tmp_path / "total.fmu", add=[(f"resources/r{k}", noise * 2) for k in range(3)])
    with pytest.raises(FMUError, match="the archive inflates to more than 5 MiB"):
        FMU("f", path=fmu, step=0.1)
    fmu = edited(gain, tmp_path / "member.fmu", add=[("resources/big", noise * 4)])
    with pytest.raises(FMUError, match="member 'resources/big' inflates to 4 MiB \\(at most 3 MiB"):
        FMU("f", path=fmu, step=0.1)


def test_a_model_description_beyond_the_xml_bound_is_not_parsed(gain, tmp_path, monkeypatch):
    monkeypatch.setattr(safexml, "MAX_XML_BYTES", 2**20)
    padding = "<!-- " + os.urandom(2**20).hex() + " -->"
    fmu = edited(gain, tmp_path / "md.fmu", replace=("<ModelVariables>", padding + "<ModelVariables>"))
    with pytest.raises(FMUError, match="'modelDescription.xml' is \\d MiB \\(at most 1 MiB are read\\)"):
        FMU("f", path=fmu, step=0.1)


# -- item 3: XML ---------------------------------------------------------------------------------------
def xml_tricks(secret_file):
    """{name: (text before the root element, text inside it)} of the XML attacks tried."""
    return {
        "external entity": (f'<!DOCTYPE fmiModelDescription [<!ENTITY x SYSTEM "file://{secret_file}">]>',
                            "&x;"),
        "parameter entity": ('<!DOCTYPE fmiModelDescription [<!ENTITY % p SYSTEM '
                             f'"file://{secret_file}"> %p;]>', ""),
        "network": ('<!DOCTYPE fmiModelDescription SYSTEM "http://127.0.0.1:9/x.dtd">', ""),
        "billion laughs": ("<!DOCTYPE fmiModelDescription [<!ENTITY a \"aaaaaaaaaa\">"
                           + "".join(f'<!ENTITY {chr(98 + k)} "{("&" + chr(97 + k) + ";") * 10}">'
                                     for k in range(8)) + "]>", "&i;"),
        "xinclude": ("", f'<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" '
                         f'href="{secret_file}" parse="text"/>'),
    }


@pytest.mark.parametrize("trick", ["external entity", "parameter entity", "network", "billion laughs",
                                   "xinclude"])
def test_xml_tricks_in_the_model_description_are_refused(gain, tmp_path, trick):
    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET)
    before, inside = xml_tricks(secret)[trick]
    with zipfile.ZipFile(gain) as z:
        text = z.read("modelDescription.xml").decode()
    text = text.replace("<fmiModelDescription", before + "<fmiModelDescription", 1)
    text = text.replace("<ModelVariables>", f"<ModelVariables>{inside}", 1)
    fmu = edited(gain, tmp_path / "xml.fmu", drop=("modelDescription.xml",),
                 add=[("modelDescription.xml", text.encode())])
    with pytest.raises(FMUError, match="modelDescription.xml: ((a DOCTYPE|XInclude) .*is not allowed|"
                                          "not valid XML \\(Maximum entity amplification)") as exc:
        FMU("f", path=fmu, step=0.1)
    assert SECRET not in one_line(exc)


# -- item 8: damaged archives ----------------------------------------------------------------------
def test_a_flipped_byte_in_a_member_is_a_clean_error(gain, tmp_path):
    fmu = edited(gain, tmp_path / "flip.fmu", compression=zipfile.ZIP_STORED)
    with zipfile.ZipFile(fmu) as z:
        info = z.getinfo(SO)
    data = bytearray(Path(fmu).read_bytes())
    at = info.header_offset + 30 + len(SO) + 100
    data[at] ^= 0xFF
    Path(fmu).write_bytes(data)
    with pytest.raises(CosimError, match=f"member '{SO}' is corrupted \\(Bad CRC-32") as exc:
        loaded(fmu)
    one_line(exc)


def test_a_damaged_deflate_stream_is_a_clean_error(gain, tmp_path):
    fmu = edited(gain, tmp_path / "zlib.fmu")
    with zipfile.ZipFile(fmu) as z:
        info = z.getinfo("modelDescription.xml")
    data = bytearray(Path(fmu).read_bytes())
    start = info.header_offset + 30 + len("modelDescription.xml")
    data[start:start + 16] = b"\xff" * 16
    Path(fmu).write_bytes(data)
    with pytest.raises(FMUError, match="member 'modelDescription.xml' is corrupted") as exc:
        FMU("f", path=fmu, step=0.1)
    one_line(exc)


@pytest.mark.parametrize("field, value, message", [
    (8, 0x1, "is encrypted \\(not supported\\)"),
    (10, 93, "uses compression method 93 \\(supported: stored, deflate, bzip2, lzma\\)"),
])
def test_encrypted_members_and_unknown_compression_are_refused(gain, tmp_path, field, value, message):
    fmu = edited(gain, tmp_path / "odd.fmu")
    patch_central(fmu, SO, field, "<H", value)
    with pytest.raises(FMUError, match=f"member '{SO}' {message}") as exc:
        FMU("f", path=fmu, step=0.1)
    one_line(exc)


def test_an_archive_of_100000_members_is_refused_quickly(gain, tmp_path):
    fmu = tmp_path / "many.fmu"
    shutil.copy(gain, fmu)
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_STORED) as z:
        for k in range(100_000):
            z.writestr(f"resources/{k}", b"")
    with pytest.raises(FMUError, match="the archive has 100002 members \\(at most 10000 are read\\)"):
        FMU("f", path=str(fmu), step=0.1)


def _cli(tmp_path, fmu):
    """`cosim run` of a diagram with the FMU, TMPDIR in tmp_path/tmp: (result, leftovers)."""
    diagram = tmp_path / "d.toml"
    diagram.write_text(f'connections = ["c.y -> f.u"]\n[simulation]\nt_end = 0.3\n[blocks.f]\n'
                       f'type = "FMU"\npath = "{fmu}"\nstep = 0.1\n[blocks.c]\ntype = "Constant"\n'
                       f'value = 1.0\n')
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    result = subprocess.run([sys.executable, "-m", "cosim", "run", str(diagram), "--out",
                             str(tmp_path / "out.csv")], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "TMPDIR": str(tmp)}, cwd=tmp_path)
    return result, os.listdir(tmp)


def test_a_truncated_binary_is_an_error_not_a_crash(gain, tmp_path):
    """A truncated ELF as the FMU's binary killed the process with a bus error (exit -7) in
    dlopen; now one error line, exit 2, and the unpacked folder is gone."""
    with zipfile.ZipFile(gain) as z:
        library = z.read(SO)
    fmu = edited(gain, tmp_path / "cut.fmu", drop=(SO,), add=[(SO, library[:len(library) * 2 // 3])])
    result, leftovers = _cli(tmp_path, fmu)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert [line for line in result.stderr.splitlines() if line.startswith("error:")] == [
        f"error: block 'f' (FMU '{fmu}'): the binary Gain.so is not a loadable shared library "
        f"({result.stderr.split('library (')[-1].strip()}"]
    assert "truncated" in result.stderr
    assert leftovers == []


@pytest.mark.parametrize("content, why", [(b"not an ELF file at all" * 10, "no ELF header"),
                                          (b"\x7fELF\x01\x01" + bytes(58), "not a 64-bit")])
def test_a_binary_that_is_no_shared_library_is_refused(gain, tmp_path, content, why):
    fmu = edited(gain, tmp_path / "junk.fmu", drop=(SO,), add=[(SO, content)])
    with pytest.raises(CosimError, match=f"Gain.so is not a loadable shared library \\({why}") as exc:
        loaded(fmu)
    one_line(exc)


def test_a_failed_load_leaves_no_unpacked_folder(gain, tmp_path, monkeypatch):
    """The binary cannot be instantiated (a wrong GUID): the error comes, the folder goes."""
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    empty = _library(tmp_path, "empty", "int nothing_here = 1;\n")
    fmu = edited(gain, tmp_path / "empty.fmu", drop=(SO,), add=[(SO, empty)])
    with pytest.raises(CosimError, match="cannot load its binary"):
        loaded(fmu)
    assert [p for p in os.listdir(tmp_path) if p.startswith("cosim_")] == []


def test_a_run_from_the_command_line_leaves_no_unpacked_folder(gain, tmp_path):
    result, leftovers = _cli(tmp_path, gain)
    assert result.returncode == 0, result.stderr
    assert leftovers == []


Y_VAR = ('<ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" '
         'initial="calculated"><Real/></ScalarVariable>')


@pytest.mark.parametrize("new, message", [
    (Y_VAR + Y_VAR.replace('valueReference="2"', 'valueReference="3"'),
     "variable 'y' is declared twice \\(FMI requires unique names\\)"),      # was one port y[2]
    (Y_VAR.replace('name="y"', 'name="y&#10;error: forged"'),
     "variable 'y\\\\nerror: forged': a name with a control character"),
    (Y_VAR.replace('name="y"', 'name="y&#9;"'), "a name with a control character"),
    (Y_VAR.replace('name="y"', f'name="{"y" * 5000}"'), "a name of 5000 characters \\(at most 1000\\)"),
], ids=["twice", "newline", "tab", "long"])
def test_variable_names_that_cannot_name_a_port_are_refused(gain, tmp_path, new, message):
    fmu = edited(gain, tmp_path / "names.fmu", replace=(Y_VAR, new))
    with pytest.raises(FMUError, match=message) as exc:
        FMU("f", path=fmu, step=0.1)
    one_line(exc)


@pytest.mark.parametrize("name, message", [
    ("resources/" + "a" * 60000, "member 'resources/aaaaaaaaaaaaaaaaaaaaaaaaaaaaaa'...: a name of 60010 "
                                 "characters \\(at most 1024\\)"),
    ("resources/x\nerror: forged", "member 'resources/x\\\\nerror: forged': a name with a control character"),
    ("resources/\x1b[2Jx", "a name with a control character"),
], ids=["long", "newline", "escape"])
def test_member_names_too_long_or_with_control_characters(gain, tmp_path, name, message):
    """A 60 000-character name failed at unpacking with a 60 kB error line; a newline in a name
    split the error line in two."""
    fmu = edited(gain, tmp_path / "names.fmu", add=[(name, b"x")])
    with pytest.raises(FMUError, match=message) as exc:
        FMU("f", path=fmu, step=0.1)
    one_line(exc)


K3 = '<Float64 name="k" valueReference="0" causality="parameter" variability="fixed" start="2.0"></Float64>'


@pytest.mark.parametrize("start", ["1 2", "1 2 3 4"])
def test_an_array_start_of_the_wrong_length_is_refused(tmp_path, start):
    """FMI 3: a 3-element parameter with 2 or 4 start values ran with zeros for all three."""
    gain3 = build(tmp_path, "Gain", 3, GAIN_C, GAIN_VARS, experiment='<DefaultExperiment stepSize="0.1"/>')
    array = K3.replace('start="2.0"></Float64>', f'start="{start}"><Dimension start="3"/></Float64>')
    fmu = edited(gain3, tmp_path / "starts.fmu", replace=(K3, array))
    n = len(start.split())
    with pytest.raises(FMUError, match=f"variable 'k' has {n} start values for its 3 elements") as exc:
        FMU("f", path=fmu, step=0.1)
    one_line(exc)
