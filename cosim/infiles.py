"""Reading a user's file with a bound: the one rule for every file cosim reads whole
(diagrams, subsystem files, XML documents, sweep cases and journals, CSV inputs).

The file must be a regular file (a folder, a FIFO or a device such as /dev/zero is refused
before it is opened for reading, so nothing blocks or streams forever) of at most `limit`
bytes (refused from its size before it is read, and never more than limit + 1 bytes read);
text is UTF-8 without NUL bytes. Every refusal is one line: `where` (default: the path)
names the file, `what` says what kind of file it is.
"""
import os
import stat

from .errors import CosimError


def read_bytes(path, limit, what, error=CosimError, where=None):
    """The bytes of the regular file at `path` (at most `limit` of them), else `error`."""
    where = path if where is None else where
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise error(f"{where}: {what} not found") from None
    except OSError as exc:
        raise error(f"{where}: cannot read the {what} ({exc.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{where}: the {what} is not a regular file")
    if info.st_size > limit:
        raise error(f"{where}: the {what} has {info.st_size} bytes (at most {limit})")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"{where}: cannot read the {what} ({exc.strerror})") from None
    if len(raw) > limit:            # it grew after the stat
        raise error(f"{where}: the {what} has more than {limit} bytes")
    return raw


def read_text(path, limit, what, error=CosimError, where=None):
    """The UTF-8 text of the regular file at `path` (at most `limit` bytes), else `error`."""
    where = path if where is None else where
    return text_of(read_bytes(path, limit, what, error, where), where, what, limit, error)


def text_of(raw, where, what, limit, error=CosimError):
    """The UTF-8 text of bytes read from a file (at most limit + 1 of them): `error` naming
    the line when there are too many, a NUL byte, or bytes that are not UTF-8."""
    if len(raw) > limit:
        raise error(f"{where}: the {what} has more than {limit} bytes")
    if b"\0" in raw:
        line = raw[:raw.index(b"\0")].count(b"\n") + 1
        raise error(f"{where}:{line}: the {what} contains a NUL byte (not a text file)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise error(f"{where}:{line}: the {what} is not UTF-8 text (byte {exc.start})") from None
