"""The editor's document: edits are checked and undoable, a save keeps every comment and line
it did not change, an invalid diagram is never saved, and a change on disk is a conflict."""
import shutil
from pathlib import Path

import pytest
import tomllib

from cosim.edit.document import ConflictError, Document, parse_value
from cosim.errors import CosimError, DiagramError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def joint_step(tmp_path):
    path = tmp_path / "joint_step_ff.toml"
    shutil.copy(ROOT / "diagrams" / "joint_step_ff.toml", path)
    return path


def test_opening_changes_nothing_and_the_shipped_diagram_is_valid(joint_step):
    before = joint_step.read_bytes()
    doc = Document(joint_step)
    assert doc.check.error is None and not doc.dirty
    assert joint_step.read_bytes() == before


def test_a_gain_edit_changes_that_line_only_and_keeps_its_comment(joint_step):
    original = joint_step.read_text().splitlines()
    line = next(i for i, l in enumerate(original) if l.startswith("P ="))
    doc = Document(joint_step)
    doc.apply({"op": "set_param", "block": "controller", "key": "P", "value": "[1.0, 2.0, 1.0]"})
    assert doc.check.error is None and doc.dirty
    doc.save()
    saved = joint_step.read_text().splitlines()
    assert len(saved) == len(original)
    changed = [i for i, (a, b) in enumerate(zip(original, saved)) if a != b]
    assert changed == [line]
    assert saved[line].startswith("P = [1.0, 2.0, 1.0]")
    if "#" in original[line]:
        assert saved[line].endswith(original[line][original[line].index("#"):])
    assert tomllib.loads(joint_step.read_text())["blocks"]["controller"]["P"] == [1.0, 2.0, 1.0]


def test_every_edit_is_checked_and_an_invalid_diagram_is_not_saved(joint_step):
    doc = Document(joint_step)
    before = joint_step.read_bytes()
    doc.apply({"op": "disconnect", "src": "controller.tau", "dst": "robot.tau"})
    assert "robot" in doc.check.error and "tau" in doc.check.error
    with pytest.raises(DiagramError, match="not saved, the diagram is not valid"):
        doc.save()
    assert joint_step.read_bytes() == before
    doc.apply({"op": "set_param", "block": "controller", "key": "P", "value": "'many'"})
    assert "controller" in doc.check.error


def test_undo_and_redo_walk_the_edits(joint_step):
    doc = Document(joint_step)
    text = doc.text
    doc.apply({"op": "add_block", "name": "k", "type": "Gain"})
    doc.apply({"op": "set_param", "block": "k", "key": "k", "value": "2.5"})
    assert "[blocks.k]" in doc.text and "k = 2.5" in doc.text
    doc.undo()
    assert "k = 2.5" not in doc.text and "[blocks.k]" in doc.text
    doc.undo()
    assert doc.text == text and not doc.dirty
    with pytest.raises(CosimError, match="nothing to undo"):
        doc.undo()
    doc.redo()
    doc.redo()
    assert "k = 2.5" in doc.text
    with pytest.raises(CosimError, match="nothing to redo"):
        doc.redo()


def test_a_change_on_disk_is_a_conflict_never_overwritten(joint_step):
    doc = Document(joint_step)
    doc.apply({"op": "set_param", "block": "controller", "key": "P", "value": "[2.0, 2.0, 2.0]"})
    joint_step.write_text(joint_step.read_text() + "\n# edited elsewhere\n")
    assert doc.changed_on_disk()
    with pytest.raises(ConflictError, match="changed on disk"):
        doc.save()
    assert joint_step.read_text().endswith("# edited elsewhere\n")
    doc.reload()
    assert not doc.dirty and "# edited elsewhere" in doc.text


def test_a_new_diagram_from_an_empty_file(tmp_path):
    path = tmp_path / "new.toml"
    path.write_text("")
    doc = Document(path)
    doc.apply({"op": "add_block", "name": "src", "type": "Constant"})
    doc.apply({"op": "set_param", "block": "src", "key": "value", "value": "3"})
    doc.apply({"op": "add_block", "name": "g", "type": "Gain"})
    assert "input 'g.u' is not connected" in doc.check.error
    doc.apply({"op": "connect", "src": "src.y", "dst": "g.u"})
    assert doc.check.error is None, doc.check.error
    doc.save()
    data = tomllib.loads(path.read_text())
    assert data["blocks"]["src"] == {"type": "Constant", "value": 3}
    assert data["connections"] == ["src.y -> g.u"]
    doc.apply({"op": "remove_block", "name": "src"})
    assert "src.y" not in doc.text


@pytest.mark.parametrize("op, message", [
    ({"op": "fly"}, "unknown operation 'fly'"),
    ({"op": "add_block", "name": "1x", "type": "Gain"}, "1x"),
    ({"op": "set_param", "block": "nope", "key": "k", "value": "1"}, "no block 'nope'"),
    ({"op": "connect", "src": "a", "dst": "b.u"}, "'a' is not a port"),
    ({"op": "disconnect", "src": "a.y", "dst": "b.u"}, "no wire 'a.y -> b.u'"),
    ({"op": "add_block", "name": "k"}, "operation add_block"),
])
def test_wrong_operations_are_refused_by_name(tmp_path, op, message):
    doc = Document(tmp_path / "x.toml")
    with pytest.raises(CosimError, match=message):
        doc.apply(op)


def test_typed_values_are_toml_or_else_text():
    assert parse_value("40") == 40 and parse_value("[1, 2]") == [1, 2]
    assert parse_value('{value = 1.0, unit = "cm"}') == {"value": 1.0, "unit": "cm"}
    assert parse_value("m") == "m" and parse_value("+-") == "+-" and parse_value('"N"') == "N"


def test_a_value_keeps_the_comment_on_its_line(tmp_path):
    path = tmp_path / "gain.toml"
    path.write_text('# a gain\nconnections = ["src.y -> g.u"]\n\n[blocks.src]\ntype = "Constant"\n'
                    'value = 1.0\n\n[blocks.g]\ntype = "Gain"\nk = 2.0    # the gain (-)\n')
    doc = Document(path)
    doc.apply({"op": "set_param", "block": "g", "key": "k", "value": "3.5"})
    doc.save()
    assert path.read_text().splitlines()[-1] == "k = 3.5    # the gain (-)"


def test_simulation_settings_are_edited_and_checked(tmp_path):
    path = tmp_path / "msd.toml"
    shutil.copy(ROOT / "diagrams" / "examples" / "msd_pid.toml", path)
    doc = Document(path)
    doc.apply({"op": "set_simulation", "key": "t_end", "value": "4.0"})
    assert doc.check.error is None and doc.check.diagram.settings.t_end == 4.0
    doc.apply({"op": "set_simulation", "key": "rtol", "value": "-1"})
    assert "rtol" in doc.check.error
    with pytest.raises(DiagramError, match="unknown setting 'speed'"):
        doc.apply({"op": "set_simulation", "key": "speed", "value": "1"})


def test_a_value_in_another_unit(tmp_path):
    path = tmp_path / "msd.toml"
    shutil.copy(ROOT / "diagrams" / "examples" / "msd_pid.toml", path)
    doc = Document(path)
    doc.apply({"op": "set_param", "block": "ref", "key": "final", "value": "2.5", "unit": "mm"})
    assert 'final = {value = 2.5, unit = "mm"}' in doc.text
    assert doc.check.error is None and doc.check.diagram.blocks["ref"].param_values["final"] == pytest.approx(2.5e-3)


@pytest.mark.parametrize("kind", ["fifo", "not utf-8"])
def test_a_fifo_or_a_file_that_is_not_text_is_refused(tmp_path, kind):
    """`cosim edit` of a FIFO waited for ever (the file was read with open().read())."""
    import os
    path = tmp_path / "d.toml"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.write_bytes(b"name = '\xff'\n")
    message = "is not a regular file" if kind == "fifo" else "is not UTF-8"
    with pytest.raises(CosimError, match=f"the diagram file {message}"):
        Document(path)
