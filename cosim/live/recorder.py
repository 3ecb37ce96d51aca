"""Recording of a live run: the CSV of `cosim run` (time, then block.port[i]), row by row.

Every row is flushed as it is written, so a closed page, a lost connection, Ctrl-C or a
killed process keeps every row recorded until then. An existing recording is appended to
only when its header has the same columns (rows of another diagram were appended under it).
"""
import csv
import os

from cosim import outfiles
from cosim.errors import CosimError

HEADER_BYTES = 2**20        # read of an existing recording's header line, at most


def column_names(signals, sizes):
    """CSV columns of output references of these sizes: 'block.port' or 'block.port[i]'."""
    columns = []
    for ref, size in zip(signals, sizes):
        columns += [f"{ref}[{i + 1}]" for i in range(size)] if size > 1 else [ref]
    return columns


class Recorder:
    """Appends rows (t, values) to a CSV file with a header of `columns`."""

    def __init__(self, path, columns):
        self.path = os.path.abspath(path)
        folder = os.path.dirname(self.path)
        if not os.path.isdir(folder):
            raise OSError(f"cannot record to '{path}': folder '{folder}' does not exist")
        exists = os.path.exists(self.path) and os.path.getsize(self.path) > 0
        self._fh = outfiles.open_append(self.path, "--record", newline="")   # no link, FIFO, device
        if exists:
            self._same_columns(["time"] + list(columns))
        self._csv = csv.writer(self._fh)
        if not exists:
            self._csv.writerow(["time"] + list(columns))
        self.rows = 0

    def _same_columns(self, header):
        with outfiles.open_read(self.path, "--record") as fh:
            try:
                line = fh.readline(HEADER_BYTES)
            except UnicodeDecodeError:
                line = ""
        found = next(csv.reader([line]), [])
        if found != header:
            self._fh.close()
            raise CosimError(f"--record {self.path}: it records other columns ({_first(found)}) "
                             f"than this run ({_first(header)}): choose another file")

    def write(self, t, values):
        self._csv.writerow([repr(float(t))] + [repr(float(v)) for v in values])
        self._fh.flush()
        self.rows += 1

    def close(self):
        if not self._fh.closed:
            self._fh.close()


def _first(columns, n=3):
    """'time, a.y, b.y, ...': the first columns of a header, for a message."""
    text = ", ".join(str(c)[:40] for c in columns[:n])
    return text + (", ..." if len(columns) > n else "") if columns else "no header"
