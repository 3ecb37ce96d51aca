"""Simulation results: a time vector and named signals, written as CSV or plotted."""
import csv
import re

import numpy as np

_ELEMENT = re.compile(r"^(.*)\[(\d+)\]$")


class Result:
    """Time (s) and logged signals; columns are named `block.port` or `block.port[i]`."""

    def __init__(self, time, columns, data, units=None, info=None):
        self.time = np.asarray(time, dtype=float)
        self.columns = list(columns)
        self.data = np.asarray(data, dtype=float).reshape(len(self.time), len(self.columns))
        self.units = dict(units or {})
        self.info = dict(info or {})
        self._index = {c: i for i, c in enumerate(self.columns)}

    def __contains__(self, name):
        return name in self._index or bool(self._port_columns(name))

    def __getitem__(self, name):
        """`result["robot.qa[2]"]` -> (n,) array; `result["robot.qa"]` -> (n, 3) or (n,) if scalar."""
        if name == "time":
            return self.time
        if name in self._index:
            return self.data[:, self._index[name]]
        cols = self._port_columns(name)
        if not cols:
            raise KeyError(f"no signal '{name}' in the result (logged: {', '.join(self.ports())})")
        return self.data[:, cols]

    def _port_columns(self, port):
        return [i for i, c in enumerate(self.columns)
                if (m := _ELEMENT.match(c)) and m.group(1) == port]

    def ports(self):
        """Logged port names (without element indices), in column order."""
        seen = []
        for c in self.columns:
            m = _ELEMENT.match(c)
            base = m.group(1) if m else c
            if base not in seen:
                seen.append(base)
        return seen

    def at(self, name, t):
        """Value of a signal at time t (s), linearly interpolated."""
        values = self[name]
        if values.ndim == 1:
            return np.interp(t, self.time, values)
        return np.array([np.interp(t, self.time, values[:, j]) for j in range(values.shape[1])])

    def to_csv(self, path):
        """Write `time` then one column per logged element."""
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["time"] + self.columns)
            for t, row in zip(self.time, self.data):
                writer.writerow([repr(float(t))] + [repr(float(v)) for v in row])

    @classmethod
    def from_csv(cls, path):
        """Read a CSV written by to_csv."""
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        header, body = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
        return cls(body[:, 0], header[1:], body[:, 1:])

    def plot(self, path, signals=None, title=None):
        """One subplot per logged port (or per name in `signals`), saved to path (PNG, PDF, SVG)."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        names = signals or self.ports()
        fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 2.2 * len(names) + 0.6),
                                 squeeze=False)
        for ax, name in zip(axes[:, 0], names):
            values = self[name]
            values = values[:, None] if values.ndim == 1 else values
            for j in range(values.shape[1]):
                label = f"{name}[{j + 1}]" if values.shape[1] > 1 else name
                ax.plot(self.time, values[:, j], label=label)
            unit = self.units.get(name)
            ax.set_ylabel(f"{name} [{unit}]" if unit else name)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize="small")
        axes[-1, 0].set_xlabel("time [s]")
        if title:
            fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path
