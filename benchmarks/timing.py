"""Wall-clock timing of repeated runs and the rows of the results table."""
import gc
import statistics
import time
from dataclasses import dataclass, field


@dataclass
class Row:
    """One implementation on one experiment (times in s, agreement in deg)."""
    impl: str
    experiment: str
    t_end: float
    wall: float | None = None          # median wall time of the warm runs
    first: float | None = None         # the first run in this process
    n_rhs: int | None = None
    compile_cold: float | None = None
    compile_warm: float | None = None
    agreement: float | None = None     # max |qa - qa_reference| at t_end (deg)
    ok: bool = True                    # ran (False: failed or disagreed)
    solver: str = ""                   # the engine's solver, when it is the engine
    note: str = ""
    runs: list = field(default_factory=list)

    @property
    def skipped(self):
        return self.wall is None and self.ok

    @property
    def realtime_factor(self):
        return self.t_end / self.wall if self.wall else None


SLOW_FIRST_S = 2.0     # a first run this long has nothing left to warm up: it counts as timed


def measure(run, repeats, compiles=False):
    """Call run() once to warm up, then `repeats` times; returns (first, median, times, output).

    With repeats = 0 the first run is the only one timed; a first run longer than
    SLOW_FIRST_S counts as one of the `repeats` unless the implementation `compiles` (its first
    run may load or build code)."""
    t0 = time.perf_counter()
    output = run()
    first = time.perf_counter() - t0
    if repeats == 0:
        return first, first, [first], output
    times = [first] if first > SLOW_FIRST_S and not compiles else []
    while len(times) < repeats:
        t0 = time.perf_counter()
        output = run()
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times), times, output


def _timed(run):
    """(wall s, output) of one call with the garbage collector off, as timeit does."""
    gc.collect()
    gc.disable()
    try:
        t0 = time.perf_counter()
        out = run()
        return time.perf_counter() - t0, out
    finally:
        gc.enable()


def in_turns(runs, repeats):
    """Time the calls `runs` in turns: one warm-up call of each (loads, compiles), then
    `repeats` rounds calling each once, in order, with the collector off. A drift of the
    machine (another job, the clock) reaches all alike, so ratios of the medians compare
    their costs. Returns (medians in s, the outputs of the last round)."""
    outs = [run() for run in runs]
    walls = [[] for _ in runs]
    for _ in range(repeats):
        for k, run in enumerate(runs):
            wall, outs[k] = _timed(run)
            walls[k].append(wall)
    return [statistics.median(w) for w in walls], outs
