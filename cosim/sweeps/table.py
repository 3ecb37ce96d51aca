"""A sweep's results: a journal of rows (JSON lines, appended as runs finish, read back to resume),
one table (Parquet and CSV via pyarrow), and the worst cases."""
import json
import math
import os

from cosim import outfiles
from cosim.errors import CosimError
from cosim.infiles import text_of

from .check import MAX_JOURNAL_BYTES, journal_row

JOURNAL = "runs.jsonl"
ROW_KEYS = ("run", "run_id", "params", "status", "wall_s")
DESCRIPTIVE = ("step", "final", "reference")     # what a step metric's row describes rather than measures


class Journal:
    """Rows already recorded in an output folder, and the appending of new ones."""

    def __init__(self, folder):
        self.folder = folder
        self.path = os.path.join(folder, JOURNAL)
        self.rows = {}
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as exc:
            raise CosimError(f"--out {folder}: cannot create the folder ({exc.strerror})") from None
        what = f"--out {folder}: the journal"
        fh = outfiles.open_read(self.path, what)      # a regular file in the folder, not a link
        cut = None
        if fh is not None:
            with fh:
                self.rows, cut = read_rows(self.path, fh.buffer.read(MAX_JOURNAL_BYTES + 1))
        self.fh = outfiles.open_append(self.path, what)
        if cut is not None:         # drop the line a killed sweep cut short
            self.fh.truncate(cut)

    def add(self, row):
        self.rows[row["run_id"]] = row
        self.fh.write(json.dumps(row, default=float) + "\n")
        self.fh.flush()

    def close(self):
        self.fh.close()


def read_rows(path, raw):
    """({run_id: row}, None or the bytes before a last line cut short by a killed sweep) of the
    journal `path` whose bytes are raw; every row is checked (cosim.sweeps.check.journal_row),
    the line cut short is left out."""
    text = text_of(raw, path, "sweep journal", MAX_JOURNAL_BYTES)
    lines = text.split("\n")
    rows = {}
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            if number == len(lines):
                continue
            raise CosimError(f"{path}:{number}: not a row of a sweep journal ({exc.msg}); move "
                             f"the file away to run the sweep afresh") from None
        journal_row(row, f"{path}:{number}")
        rows[row["run_id"]] = row
    return rows, (None if lines[-1] == "" else len(text.encode()) - len(lines[-1].encode()))


def columns(rows):
    """Rows -> {column: values}: run, run_id, one column per parameter, the metrics, status, wall_s."""
    params, metrics = [], []
    for row in rows:
        params += [p for p in row["params"] if p not in params]
        metrics += [k for k in row if k not in ROW_KEYS and k not in metrics]
    out = {"run": [row.get("run") for row in rows], "run_id": [row["run_id"] for row in rows]}
    for p in params:
        values = [row["params"].get(p) for row in rows]
        scalar = all(v is None or isinstance(v, (int, float, bool, str)) for v in values)
        kinds = {type(v) for v in values if v is not None}
        if not scalar or len(kinds) > 1 and not kinds <= {int, float}:
            values = [None if v is None else json.dumps(v) for v in values]
        elif kinds <= {int, float} and kinds:
            values = [None if v is None else float(v) for v in values]
        out[p] = values
    for m in metrics:
        out[m] = [row.get(m) for row in rows]
    out["status"] = [row["status"] for row in rows]
    out["wall_s"] = [row["wall_s"] for row in rows]
    return out


def write(rows, folder, stem="runs"):
    """Write the table as folder/stem.parquet and folder/stem.csv; returns their paths."""
    import pyarrow as pa
    import pyarrow.csv
    import pyarrow.parquet

    table = pa.table(columns(rows))
    paths = os.path.join(folder, f"{stem}.parquet"), os.path.join(folder, f"{stem}.csv")
    with outfiles.written(paths[0], "--out: the table") as partial:
        pyarrow.parquet.write_table(table, partial)
    with outfiles.written(paths[1], "--out: the table") as partial:
        pyarrow.csv.write_csv(table, partial)
    return paths


def measured(key):
    """Whether a row key is a figure of merit (not the run's bookkeeping or a step's description)."""
    return key not in ROW_KEYS and key.split("[")[0].rpartition(".")[2] not in DESCRIPTIVE


def metric_families(rows):
    """Metric columns grouped by name without the element index: {'joints.overshoot_pct': [cols]}."""
    families = {}
    for row in rows:
        for key in row:
            if not measured(key):
                continue
            families.setdefault(key.split("[")[0], [])
            if key not in families[key.split("[")[0]]:
                families[key.split("[")[0]].append(key)
    return families


def worst(rows):
    """Per metric column the largest value over the ok runs: {column: (value, row)}."""
    out = {}
    for row in rows:
        if row["status"] != "ok":
            continue
        for key, value in row.items():
            if not measured(key) or value is None or \
                    not isinstance(value, float) or math.isnan(value):
                continue
            if key not in out or value > out[key][0]:
                out[key] = (value, row)
    return out


def summary(rows):
    """Text: runs ok and failed, the worst value of every metric and the parameters of its run."""
    failed = [row for row in rows if row["status"] != "ok"]
    lines = [f"{len(rows)} runs: {len(rows) - len(failed)} ok, {len(failed)} failed"]
    for row in failed[:5]:
        lines.append(f"  failed {_params_text(row['params'])}: {row['status']}")
    if len(failed) > 5:
        lines.append(f"  ... and {len(failed) - 5} more failed runs (see the table's status column)")
    worst_cases = worst(rows)
    if worst_cases:
        lines.append("worst cases:")
        for key, (value, row) in worst_cases.items():
            lines.append(f"  {key:<34} {value:12.6g}   at {_params_text(row['params'])}")
    return "\n".join(lines)


def _params_text(params):
    return ", ".join(f"{k}={json.dumps(v, default=float)}" for k, v in params.items()) or "(the diagram as written)"
