"""Hostile export requests (issue 24, item 14): an --out folder that does not exist, infinite
parameters and steps, a 2000-block chain (a RecursionError before) and archives of thousands
of components: each one `error:` line and exit 2, or a result, in bounded time."""
import pytest

import cosim
from cosim.cli import main
from cosim.fmi.compose import compose
from cosim.fmi.errors import ExportError
from cosim.ssp import exporter
from cosim_blocks.ccode import real


def chain(path, n, k="1.0"):
    """A Constant then n Gains in a row (g0 ... g{n-1}), the last logged."""
    wires = ", ".join(['"c.y -> g0.u"'] + [f'"g{i}.y -> g{i + 1}.u"' for i in range(n - 1)])
    text = f'connections = [{wires}]\nlog = ["g{n - 1}.y"]\n[simulation]\nt_end = 1.0\n' \
           '[blocks.c]\ntype = "Constant"\n' + "".join(f'[blocks.g{i}]\ntype = "Gain"\nk = {k}\n' for i in range(n))
    path.write_text(text)
    return str(path)


def _error(capsys, *argv):
    code = main(list(argv))
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    return err


def test_an_out_folder_that_does_not_exist(tmp_path, capsys):
    d = chain(tmp_path / "d.toml", 1)
    for command, name in (("export-fmu", "g.fmu"), ("export-ssp", "g.ssp")):
        out = tmp_path / "missing" / name
        extra = ["--all"] if command == "export-fmu" else []
        assert _error(capsys, command, d, *extra, "--out", str(out)) == \
            f"error: --out {out}: the folder {tmp_path}/missing does not exist"
    assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize("value", ["inf", "-inf"])
def test_an_infinite_gain_is_not_exported(tmp_path, capsys, value):
    d = chain(tmp_path / "d.toml", 1, k=value)
    err = _error(capsys, "export-fmu", d, "--all", "--out", str(tmp_path / "g.fmu"))
    assert err == f"error: block 'g0' (Gain), parameter 'k': {value} cannot be exported (finite values only)"
    assert not (tmp_path / "g.fmu").exists()


def test_an_infinite_limit_is_exported_as_no_limit():
    from cosim.registry import resolve
    saturation = resolve("Saturation")("s", upper=float("inf"))
    assert real(saturation, "upper").values == (1.7976931348623157e308,)
    assert real(saturation, "lower", values=[-float("inf")]).values == (-1.7976931348623157e308,)
    with pytest.raises(ExportError, match=r"block 'g' \(Gain\), parameter 'k': inf cannot be exported"):
        real(resolve("Gain")("g", k=1.0), "k", values=[float("inf")])


@pytest.mark.parametrize("step", ["inf", "nan", "0", "-1"])
def test_an_ssp_step_that_is_not_a_finite_positive_number(tmp_path, capsys, step):
    d = chain(tmp_path / "d.toml", 1)
    assert "--step must be a finite number > 0" in _error(capsys, "export-ssp", d, "--step", step,
                                                          "--out", str(tmp_path / "x.ssp"))


def test_a_2000_block_chain_composes_with_its_input_dependency(tmp_path):
    diagram = cosim.load(chain(tmp_path / "d.toml", 2000))
    model = compose(diagram, [f"g{i}" for i in range(2000)], "chain")
    assert [(o.name, o.depends_on) for o in model.outputs] == [("g1999.y", ("g0.u",))]


def test_an_archive_of_more_components_than_the_limit_is_refused_before_any_compile(tmp_path, capsys):
    d = chain(tmp_path / "d.toml", exporter.MAX_COMPONENTS + 10)
    err = _error(capsys, "export-ssp", d, "--out", str(tmp_path / "x.ssp"))
    assert err == f"error: {d}: more than 256 components, one FMU each (--group puts blocks together)"
    groups = [f"--group=x{i}=g{i}" for i in range(2000)]
    d = chain(tmp_path / "d.toml", 2000)
    err = _error(capsys, "export-ssp", d, "--out", str(tmp_path / "x.ssp"), *groups)
    assert err == f"error: {d}: 2000 groups: more than 256 components"


def test_the_components_of_2000_blocks_in_groups():
    d = cosim.Diagram("many")
    from cosim.registry import resolve
    for i in range(2000):
        d.add(resolve("Constant")(f"b{i}"))
    flat = d.check()
    members = exporter._components(d, flat, {f"x{j}": [f"b{i}" for i in range(j * 10, j * 10 + 10)]
                                             for j in range(200)})
    assert len(members) == 200 and members["x3"] == [f"b{i}" for i in range(30, 40)]


@pytest.mark.parametrize("argv, message", [
    (["--blocks", "g0,,c"], "error: --blocks 'g0,,c': an empty block name"),
    (["--blocks", "g0,"], "error: --blocks 'g0,': an empty block name"),
    (["--blocks", "g0, c, g0"], "error: --blocks 'g0, c, g0': block 'g0' is given twice"),
    (["--all", "--out", ""], "error: --out: an empty path (name the FMU file to write)"),
])
def test_block_lists_and_paths_that_name_nothing(tmp_path, capsys, monkeypatch, argv, message):
    """Empty and repeated names were dropped or kept silently ('wrote b.fmu (pid, pid)'), an
    empty --out wrote the default fmus/build/d.fmu."""
    d = chain(tmp_path / "d.toml", 1)
    monkeypatch.chdir(tmp_path)
    out = [] if "--out" in argv else ["--out", str(tmp_path / "g.fmu")]
    assert _error(capsys, "export-fmu", d, *argv, *out) == message
    assert not (tmp_path / "g.fmu").exists() and not (tmp_path / "fmus").exists()
