"""The rows a run records: a growing buffer, and the output grid's times."""
import functools
import math

import numpy as np

GRID_ROWS_AT_ONCE = 2**16   # rows of an output grid the recording holds before it grows


class Recording:
    """The recorded rows (time, then one value per logged column), in order, in one buffer
    that doubles when full (a run on an output grid of up to GRID_ROWS_AT_ONCE points sizes
    it for the grid: no copy)."""

    def __init__(self, width, capacity):
        self.times, self.data = np.empty(capacity), np.empty((capacity, width))
        self._count = 0

    def __len__(self):
        return self._count

    def append(self, t, row):
        if self._count == self.times.size:
            self._grow(1)
        self.times[self._count] = t
        self.data[self._count] = row
        self._count += 1

    def space(self, n):
        """(times, rows): views of n new rows at the end for the caller to fill; they count
        once committed (an interrupted fill leaves no rows unfilled)."""
        if self._count + n > self.times.size:
            self._grow(n)
        return self.times[self._count:self._count + n], self.data[self._count:self._count + n]

    def commit(self, n):
        """Count the first n rows of the last space() as recorded."""
        self._count = min(self._count + n, self.times.size)

    def _grow(self, n):
        size = max(2 * self.times.size, self._count + n)
        self.times = np.resize(self.times, size)
        self.data = np.resize(self.data, (size, self.data.shape[1]))

    def last_time(self):
        """The time of the last row (0.0 when there is none)."""
        return float(self.times[self._count - 1]) if self._count else 0.0

    def truncate(self, n):
        """Keep the first n rows."""
        self._count = min(self._count, n)

    def arrays(self):
        """(times, data): all the rows so far; views of the buffer when it is full, else
        copies (a result keeps no spare rows alive)."""
        if self._count == self.times.size:
            return self.times, self.data
        return self.times[:self._count].copy(), self.data[:self._count].copy()


@functools.lru_cache(maxsize=16)
def output_grid(t_start, t_end, interval):
    """t_start, t_start + interval, ... up to t_end, and t_end (s; read-only: runs share it)."""
    span = t_end - t_start
    n = int(math.floor(span / interval + 1e-9))
    grid = np.append(t_start + np.arange(n + 1) * interval,
                     [t_end] if n * interval < span - 1e-12 else [])
    grid.flags.writeable = False
    return grid
