"""A diagram file open for editing: its TOML kept as a tomlkit document, so that a save
writes back the user's comments, order and formatting, with every change checked by the
loader and undoable.

Edits are operations on the document (add or remove a block, set or clear a parameter,
wire or unwire two ports); each one is checked as a whole diagram (cosim.loader.loads,
then Diagram.check: units, widths, drivers, algebraic loops) and the result kept with the
text, so that the page can show where the diagram is wrong. Nothing touches the file
until save(), which refuses an invalid diagram and a file changed on disk since it was
read (the conflict is shown, never overwritten silently).
"""
import hashlib
import os
import re
import tempfile
from dataclasses import dataclass

import tomlkit
from tomlkit.exceptions import TOMLKitError

from cosim.diagram import check_name
from cosim.errors import CosimError, DiagramError
from cosim.infiles import read_bytes, text_of
from cosim.loader import MAX_FILE_BYTES

MAX_UNDO = 200
_PORT_REF = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\.[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+\])?$")


class ConflictError(CosimError):
    """The file changed on disk since the editor read it."""


@dataclass
class Check:
    """The outcome of checking the text: the loaded diagram (None when it did not load),
    the first error (None when valid) and the loader's warnings."""
    diagram: object
    error: str | None
    warnings: list


def digest(path):
    """SHA-256 of the file's bytes (None when it does not exist)."""
    raw = _raw(path)
    return None if raw is None else hashlib.sha256(raw).hexdigest()


def _raw(path):
    """The bytes of the diagram file (None when it does not exist): a regular file of at most
    the loader's MAX_FILE_BYTES (a FIFO or /dev/zero was read for ever)."""
    if not os.path.lexists(path):
        return None
    return read_bytes(path, MAX_FILE_BYTES, "diagram file")


class Document:
    """The diagram file at `path` (an empty or missing file is an empty diagram)."""

    def __init__(self, path, allow_import=()):
        self.path = os.path.abspath(os.fspath(path))
        self.allow_import = tuple(allow_import)
        self.undo_stack, self.redo_stack = [], []
        self.reload()

    # -- the file ---------------------------------------------------------------------
    def reload(self):
        """Read the file again; the edits and their history are dropped."""
        raw = _raw(self.path)
        text = "" if raw is None else text_of(raw, self.path, "diagram file", MAX_FILE_BYTES)
        self.disk_digest = digest(self.path)
        self.saved_text = text
        self._set_text(text)
        self.undo_stack.clear()
        self.redo_stack.clear()

    def changed_on_disk(self):
        """True when the file is not what the editor read or last saved."""
        return digest(self.path) != self.disk_digest

    def save(self):
        """Write the text when the diagram is valid and the file unchanged since it was read."""
        if self.changed_on_disk():
            raise ConflictError(f"{self.path}: the file changed on disk since it was opened; "
                                f"reload it (your edits are dropped) or save elsewhere")
        if self.check.error:
            raise DiagramError(f"not saved, the diagram is not valid: {self.check.error}")
        folder = os.path.dirname(self.path)
        fd, tmp = tempfile.mkstemp(prefix=".cosim-edit-", suffix=".toml", dir=folder)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(self.text)
            if os.path.exists(self.path):
                os.chmod(tmp, os.stat(self.path).st_mode & 0o7777)
            os.replace(tmp, self.path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        self.saved_text, self.disk_digest = self.text, digest(self.path)

    @property
    def dirty(self):
        return self.text != self.saved_text

    # -- history ----------------------------------------------------------------------
    def undo(self):
        if not self.undo_stack:
            raise CosimError("nothing to undo")
        self.redo_stack.append(self.text)
        self._set_text(self.undo_stack.pop())

    def redo(self):
        if not self.redo_stack:
            raise CosimError("nothing to redo")
        self.undo_stack.append(self.text)
        self._set_text(self.redo_stack.pop())

    def _set_text(self, text):
        self.text = text
        self.doc = tomlkit.parse(text)
        self.check = self._check()

    def _commit(self):
        text = tomlkit.dumps(self.doc)
        if text == self.text:
            return
        self.undo_stack.append(self.text)
        del self.undo_stack[:-MAX_UNDO]
        self.redo_stack.clear()
        self._set_text(text)

    def _check(self):
        from cosim.loader import loads
        try:
            diagram = loads(self.text, self.path, allow_import=self.allow_import)
        except CosimError as exc:
            return Check(None, str(exc), [])
        from cosim.plan import evaluation_order
        try:
            flat = diagram.check()
            evaluation_order(flat, f"{self.path}: ")
        except CosimError as exc:
            return Check(diagram, str(exc), list(diagram.warnings))
        return Check(diagram, None, list(flat.warnings))

    # -- operations -------------------------------------------------------------------
    def apply(self, op):
        """Apply one operation {"op": name, ...} from the page; CosimError when it is wrong."""
        name = op.get("op") if isinstance(op, dict) else None
        handler = {"add_block": self.add_block, "remove_block": self.remove_block,
                   "set_param": self.set_param, "connect": self.connect,
                   "disconnect": self.disconnect, "set_simulation": self.set_simulation}.get(name)
        if handler is None:
            raise CosimError(f"unknown operation {name!r}")
        args = {k: v for k, v in op.items() if k != "op"}
        try:
            handler(**args)
        except TypeError as exc:
            raise CosimError(f"operation {name}: {exc}") from None

    def add_block(self, name, type, params=None):
        """A new block table [blocks.NAME] with its type and parameters (TOML value texts)."""
        check_name(name, "")
        blocks = self._blocks()
        if name in blocks:
            raise DiagramError(f"a block named '{name}' exists already")
        table = tomlkit.table()
        table["type"] = type
        for key, text in (params or {}).items():
            table[key] = parse_value(text)
        blocks[name] = table
        self._commit()

    def remove_block(self, name):
        """Remove the block and every wire to or from it."""
        blocks = self._blocks()
        if name not in blocks:
            raise DiagramError(f"no block '{name}'")
        del blocks[name]
        wires = self.doc.get("connections")
        if wires is not None:
            for i in reversed(range(len(wires))):
                src, _, dst = str(wires[i]).partition("->")
                if name in (src.strip().split(".")[0], dst.strip().split(".")[0]):
                    del wires[i]
        logged = self.doc.get("log")
        if logged is not None:
            for i in reversed(range(len(logged))):
                if str(logged[i]).split(".")[0] == name:
                    del logged[i]
        self._commit()

    def set_param(self, block, key, value, unit=""):
        """Set parameter `key` of `block` to the TOML value text (plain text that is not a
        TOML value is a string), given in `unit` when one is named (written as
        {value = ..., unit = "..."}, converted on load); an empty text removes the parameter
        (its default then)."""
        table = self._block(block)
        if key == "type":
            raise DiagramError(f"block '{block}': its type cannot be changed (add a new block)")
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key or ""):
            raise DiagramError(f"block '{block}': '{key}' is not a parameter name")
        if str(value).strip() == "":
            if key in table:
                del table[key]
        else:
            parsed = parse_value(value)
            if str(unit or "").strip():
                parsed = tomlkit.inline_table()
                parsed.update({"value": parse_value(value), "unit": str(unit).strip()})
            if key in table:
                table[key] = _with_comment(parsed, table[key])
            else:
                table[key] = parsed
        self._commit()

    def set_simulation(self, key, value):
        """Set a [simulation] setting (t_end, solver, rtol, ...) to a TOML value text; an
        empty text removes it."""
        from cosim.loader import SIM_KEYS
        if key not in SIM_KEYS:
            raise DiagramError(f"[simulation]: unknown setting '{key}' (known: {', '.join(SIM_KEYS)})")
        table = self.doc.get("simulation")
        if str(value).strip() == "":
            if table is not None and key in table:
                del table[key]
        else:
            if table is None:
                table = self.doc["simulation"] = tomlkit.table()
            parsed = parse_value(value)
            table[key] = _with_comment(parsed, table[key]) if key in table else parsed
        self._commit()

    def connect(self, src, dst):
        """Wire output `src` ('block.port') to input `dst`."""
        for ref in (src, dst):
            if not _PORT_REF.match(str(ref)):
                raise DiagramError(f"'{ref}' is not a port (write block.port or block.port[i])")
        wires = self.doc.get("connections")
        if wires is None:
            wires = tomlkit.array()
            wires.multiline(True)
            self.doc["connections"] = wires
        if any(_ends(w) == (src, dst) for w in wires):
            raise DiagramError(f"'{src} -> {dst}' is wired already")
        wires.append(f"{src} -> {dst}")
        self._commit()

    def disconnect(self, src, dst):
        wires = self.doc.get("connections") or []
        for i, wire in enumerate(wires):
            if _ends(wire) == (src, dst):
                del wires[i]
                self._commit()
                return
        raise DiagramError(f"no wire '{src} -> {dst}'")

    def _blocks(self):
        if "blocks" not in self.doc:
            self.doc["blocks"] = tomlkit.table(is_super_table=True)
        return self.doc["blocks"]

    def _block(self, name):
        blocks = self.doc.get("blocks") or {}
        if name not in blocks:
            raise DiagramError(f"no block '{name}'")
        return blocks[name]


def parse_value(text):
    """The TOML value of a text typed in a form; text that is not a TOML value is a string."""
    text = str(text).strip()
    try:
        return tomlkit.parse(f"v = {text}\n")["v"]
    except (TOMLKitError, ValueError):
        return tomlkit.string(text)


def _with_comment(value, old):
    """The new value, keeping the comment the old one had on its line."""
    comment = getattr(getattr(old, "trivia", None), "comment", "")
    if comment and hasattr(value, "trivia"):
        value.trivia.comment = comment
        value.trivia.comment_ws = old.trivia.comment_ws
    return value


def _ends(wire):
    src, _, dst = str(wire).partition("->")
    return src.strip(), dst.strip()
