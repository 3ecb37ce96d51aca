"""FromCSV: signals read from a CSV file, in the FMI cross-check convention (`Model_in.csv`,
fmpy's input files): a header row, the first column the time (s), one column per signal;
a time written twice is a step (the first row is the value before it, the second the
value from it on).  Columns `u[1]`, `u[2]`, ... form one vector port `u` in index order.
Between rows a signal is linear, a held one (a non-float dtype, or named in `hold`)
keeps the row's value up to the next row, as fmpy sets discrete inputs; before the first
and after the last row the ends are held.  The integration stops at every step."""
import csv
import io
import re

import numpy as np

from cosim.block import Block, Kernel, Param
from cosim.errors import ParameterError
from cosim.infiles import read_text
from cosim_blocks.logic import DTYPES
from cosim_blocks.sources import table_c_code, table_output

MAX_BYTES = 256 * 2**20          # the file's size limit
_NONE = np.zeros(0)
_PORT = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


class FromCSV(Block):
    """y(t) from a CSV file: one output port per column (or group `name[i]` of columns)."""
    params = {"file": Param("", kind="path", doc="the CSV file (relative to the diagram file)"),
              "hold": Param([], kind="any", doc="names of float columns held between rows "
                            "(zero order) instead of linear"),
              "dtypes": Param({}, kind="any", doc="data type by port name, e.g. {mode = \"int\"} "
                              "(default float64; a non-float port is held)"),
              "ports": Param({}, kind="any", doc="port name -> its column names, e.g. "
                             "{u = [\"J1.u\"]} (default: the header's names)")}

    def setup(self):
        self.where = f"block '{self.name}' (FromCSV, file '{self.file}')"
        header, rows = _read(self.file, self.where)
        times = rows[:, 0]
        if times.size and np.any(np.diff(times) < 0):
            k = int(np.flatnonzero(np.diff(times) < 0)[0])
            raise ParameterError(f"{self.where}: line {k + 3}: time {times[k + 1]:g} s is before "
                                 f"the time of the line above ({times[k]:g} s)")
        groups = self._groups(header[1:])
        dtypes = self._dtypes(groups)
        held = self._held(groups, dtypes)
        columns = [c for cols in groups.values() for c in cols]
        values = rows[:, [header.index(c) for c in columns]]
        hold_mask = np.array([c in held for c in columns], dtype=bool)
        times, values = _as_linear(times, values, hold_mask)
        for name, cols in groups.items():
            self.add_output(name, len(cols), None, dtype=dtypes[name])
        self._steps = np.unique(times[1:][np.diff(times) == 0])
        self.p = np.concatenate([[times.size, 0.0], times, values.ravel()])

    def _groups(self, names):
        """{port: its columns}: the `ports` table, else the header grouped by base name."""
        if self.ports:
            if not isinstance(self.ports, dict):
                raise ParameterError(f"{self.where}: parameter 'ports' must be a table of port "
                                     f"names and lists of column names")
            groups = {}
            for port, cols in self.ports.items():
                cols = [cols] if isinstance(cols, str) else cols
                if not _PORT.match(port) or _PORT.match(port).group(2):
                    raise ParameterError(f"{self.where}: 'ports': '{port}' is not a port name")
                missing = [c for c in cols if c not in names]
                if missing or not cols:
                    raise ParameterError(f"{self.where}: 'ports': port '{port}': no column "
                                         f"'{missing[0] if missing else ''}' in the file "
                                         f"(columns: {', '.join(names)})")
                groups[port] = list(cols)
            return groups
        elements = {}
        for col in names:
            match = _PORT.match(col)
            if not match:
                raise ParameterError(f"{self.where}: column '{col}' is no port name (letters, "
                                     f"digits, '_', an index [i]): name its port in 'ports'")
            index = int(match.group(2)) if match.group(2) else 0
            elements.setdefault(match.group(1), {})[index] = col
        groups = {}
        for port, by_index in elements.items():
            if 0 in by_index and len(by_index) > 1 or 0 not in by_index and sorted(by_index) != \
                    list(range(1, len(by_index) + 1)):
                raise ParameterError(f"{self.where}: columns of '{port}': write {port} alone or "
                                     f"{port}[1] .. {port}[n] without a gap")
            groups[port] = [by_index[i] for i in sorted(by_index)]
        return groups

    def _dtypes(self, groups):
        table = self.dtypes if isinstance(self.dtypes, dict) else None
        if table is None or any(k not in groups for k in table) or any(
                v not in DTYPES for v in table.values()):
            raise ParameterError(f"{self.where}: parameter 'dtypes' must be a table of port names "
                                 f"({', '.join(groups)}) and data types ({', '.join(DTYPES)})")
        return {name: table.get(name, "float64") for name in groups}

    def _held(self, groups, dtypes):
        hold = self.hold if isinstance(self.hold, list) else None
        known = {c for cols in groups.values() for c in cols} | set(groups)
        if hold is None or any(h not in known for h in hold):
            raise ParameterError(f"{self.where}: parameter 'hold' must be a list of column or "
                                 f"port names of the file")
        return {c for name, cols in groups.items() for c in cols
                if not dtypes[name].startswith("float") or name in hold or c in hold}

    def next_time_event(self, t):
        later = self._steps[self._steps > t + 1e-12 * max(1.0, abs(t))]
        return float(later[0]) if later.size else np.inf

    def kernel(self):
        return Kernel(output=table_output, params=self.p)

    def c_code(self):
        return table_c_code(self, self.p, cubic=False, hold=0)

    def output(self, t, x, d, u):
        y = np.empty(sum(p.size for p in self.outputs))
        table_output(t, _NONE, _NONE, _NONE, self.p, y)
        out, k = [], 0
        for port in self.outputs:
            out.append(y[k:k + port.size])
            k += port.size
        return tuple(out)


def _read(path, where):
    """(header, rows as a float array with the time first) of the CSV file."""
    if not path:
        raise ParameterError(f"{where}: parameter 'file' (the CSV file) is not set")
    text = read_text(path, MAX_BYTES, "CSV file", ParameterError, where)
    lines = [row for row in csv.reader(io.StringIO(text)) if row and any(c.strip() for c in row)]
    if not lines:
        raise ParameterError(f"{where}: the file is empty (a header row: time, then the signals)")
    header = [c.strip() for c in lines[0]]
    if len(header) < 2 or len(set(header)) < len(header):
        raise ParameterError(f"{where}: line 1: the header needs the time and at least one "
                             f"signal, each named once")
    if len(lines) < 2:
        raise ParameterError(f"{where}: the file has a header and no rows")
    rows = np.empty((len(lines) - 1, len(header)))
    for k, row in enumerate(lines[1:]):
        if len(row) != len(header):
            raise ParameterError(f"{where}: line {k + 2}: {len(row)} values for "
                                 f"{len(header)} columns")
        for j, cell in enumerate(row):
            rows[k, j] = _number(cell, f"{where}: line {k + 2}, column '{header[j]}'")
    return header, rows


def _number(cell, where):
    text = cell.strip().lower()
    if text in ("true", "false"):
        return float(text == "true")
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"{where}: '{cell.strip()[:40]}' is not a number") from None
    if not np.isfinite(value):
        raise ParameterError(f"{where}: {cell.strip()} is not a finite number")
    return value


def _as_linear(times, values, hold):
    """The table as one linear table with steps: a held column gets a row at each later
    time carrying its old value (a step there); rows before the last at the first time
    are dropped (the value from t0 on is the last)."""
    first = int(np.flatnonzero(times == times[0])[-1])
    times, values = times[first:], values[first:]
    if not hold.any():
        return times, values
    out_t, out_v = [times[0]], [values[0]]
    for k in range(1, times.size):
        if times[k] > times[k - 1] and np.any(values[k, hold] != values[k - 1, hold]):
            before = values[k].copy()
            before[hold] = values[k - 1, hold]
            out_t.append(times[k])
            out_v.append(before)
        out_t.append(times[k])
        out_v.append(values[k])
    return np.array(out_t), np.array(out_v)
