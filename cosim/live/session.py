"""A diagram run live: in soft real time, in a background thread, streamed and recorded.

The session adds one sampled block, the tap, to the diagram: at every hit (at `rate`,
Hz) it paces simulation time to the wall clock (it sleeps until the hit's wall time),
applies the parameter changes asked for since the last hit, calls the application's
`on_sample(t, values)`, appends the tapped signals to the recording (a CSV flushed row
by row, so a killed process keeps every row written) and to a ring buffer that
viewers read. Nothing else of the engine changes: the diagram is compiled and
simulated as `cosim run` would, with the fused plan when every block has a kernel.
"""
import collections
import logging
import threading
import time

import numpy as np

from cosim.block import Block, Discrete
from cosim.errors import CosimError, ParameterError, SimulationError

from .recorder import Recorder, column_names

log = logging.getLogger("cosim.live")
TAP = "live_tap"


class StopRequested(CosimError):
    """Raised by the tap to end a live run that was asked to stop."""


class _Tap(Block):
    """Reads the tapped signals at every hit and hands them to its session (no outputs)."""

    def __init__(self, session, sizes, rate):
        self.session, self._sizes, self._rate = session, sizes, rate
        super().__init__(TAP)

    def setup(self):
        for k, size in enumerate(self._sizes):
            self.add_input(f"s{k}", size)
        self.sample_time = Discrete(1.0 / self._rate)

    def output(self, t, x, d, u):
        return ()

    def update(self, t, x, d, u):
        self.session._sample(t, u)
        return d


class LiveSession:
    """Run `diagram` live. signals: output references ('block.port') to stream and record.

    rate: tap rate (Hz, also the pacing and streaming rate); duration: longest run (s of
    simulation time); record: CSV path (None: no recording); on_sample(t, values): called
    in the simulation thread at every hit with a dict name -> array of the tapped
    signals; history: seconds of samples kept for viewers."""

    def __init__(self, diagram, signals, rate=50.0, duration=8 * 3600.0, record=None,
                 on_sample=None, history=60.0, time_offset=0.0, first_sample=0):
        if not rate > 0:
            raise ParameterError(f"live session: rate must be > 0 Hz, got {rate}")
        self.diagram, self.signals, self.rate = diagram, list(signals), float(rate)
        self.duration, self.on_sample = float(duration), on_sample
        self.time_offset = time_offset      # s added to the recorded time (a restarted session)
        flat = diagram.check()
        self.sizes = [_output(flat, ref).size for ref in self.signals]
        self.columns = column_names(self.signals, self.sizes)
        self.units = {ref: _output(flat, ref).unit for ref in self.signals}
        self.recorder = Recorder(record, self.columns) if record else None
        self._buffer = collections.deque(maxlen=max(1, int(history * rate)))
        self._lock = threading.Lock()
        self._pending = []                  # (block, {param: value}) to apply at the next hit
        self._stop = threading.Event()
        self.seq = first_sample             # samples taken so far (numbering goes on
                                            # from `first_sample` for a restarted session)
        self.late = 0                       # hits that came later than one period
        self.periods = collections.deque(maxlen=500)
        self.error = None                   # the run's error message, if it failed
        self.latest = None                  # (t, {name: array}) of the last hit
        self.plan = None
        self._thread = None
        self._wall0 = self._last = None

    # -- running ----------------------------------------------------------------------
    def start(self):
        """Compile (with the tap added) and start the simulation thread."""
        tap = self.diagram.add(_Tap(self, self.sizes, self.rate))
        for k, ref in enumerate(self.signals):
            self.diagram.connect(ref, f"{TAP}.s{k}")
        self.plan = self.diagram.compile()
        self._thread = threading.Thread(target=self._run, name="cosim-live", daemon=True)
        self._thread.start()
        return tap

    def _run(self):
        try:
            self.diagram.simulate(t_end=self.duration, plan=self.plan,
                                  output_interval=max(1.0, 1.0 / self.rate))
        except SimulationError as exc:
            if not isinstance(exc.__cause__, StopRequested):
                self.error = str(exc)
                log.error("live run stopped: %s", exc)
        except Exception as exc:        # the thread must not die silently
            self.error = f"{type(exc).__name__}: {exc}"
            log.exception("live run failed")
        finally:
            if self.recorder is not None:
                self.recorder.close()

    @property
    def running(self):
        return self._thread is not None and self._thread.is_alive()

    def stop(self, timeout=10.0):
        """Ask the run to end at its next hit and wait for it (the blocks finalize)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    # -- what the tap does at each hit ------------------------------------------------
    def _sample(self, t, u):
        now = time.monotonic()
        if self._wall0 is None:
            self._wall0 = now - t
        target = self._wall0 + t
        if target > now:
            time.sleep(target - now)
        elif now - target > 1.0 / self.rate:
            self.late += 1
        stamp = time.monotonic()
        if self._last is not None:
            self.periods.append(stamp - self._last)
        self._last = stamp
        self._apply_pending()
        values = {ref: np.array(v, dtype=float) for ref, v in zip(self.signals, u)}
        if self.on_sample is not None:
            self.on_sample(t, values)
        row = np.concatenate([values[ref] for ref in self.signals])
        t_rec = t + self.time_offset
        if self.recorder is not None:
            self.recorder.write(t_rec, row)
        with self._lock:
            self.seq += 1
            self._buffer.append((self.seq, t_rec, row))
            self.latest = (t, values)
        if self._stop.is_set():
            raise StopRequested("stopped")

    def samples_since(self, seq):
        """[(seq, t, row)] taken after sample number seq (rows follow `columns`)."""
        with self._lock:
            if not self._buffer or self._buffer[-1][0] <= seq:
                return []
            first = self._buffer[0][0]
            return list(self._buffer)[max(0, seq + 1 - first):]

    def timing(self):
        """The tap's loop: median period and jitter (p99 - median), s; late hits."""
        p = np.array(self.periods)
        if p.size == 0:
            return {"period": None, "jitter": None, "late": self.late}
        median = float(np.median(p))
        return {"period": median, "jitter": float(np.percentile(p, 99)) - median, "late": self.late}

    # -- changes while running --------------------------------------------------------
    def set_parameters(self, block, values):
        """Change parameters of a block at the next hit; checked now (ParameterError)."""
        entry = self._entry(block)
        new = _rebuilt(entry.block, values)
        with self._lock:
            self._pending.append((entry, new))

    def _apply_pending(self):
        with self._lock:
            pending, self._pending = self._pending, []
        for entry, new in pending:
            entry.block.__dict__.update(new.__dict__)
            self._bind_kernel_params(entry)

    def write_kernel_params(self, block, params):
        """Replace a block's kernel parameters in place (same size); call from on_sample."""
        entry = self._entry(block)
        k = entry.block._kernel
        params = np.asarray(params, dtype=float).ravel()
        if k is None or k.params.size != params.size:
            raise ParameterError(f"block '{block}': kernel parameters of size "
                                 f"{0 if k is None else k.params.size} cannot take {params.size}")
        k.params[:] = params
        self._bind_kernel_params(entry)

    def _bind_kernel_params(self, entry):
        fused = self.plan.fused
        k = entry.block._kernel
        if fused is not None and k is not None and entry.name in fused.param_slices:
            fused.reread_parameters([entry])

    def _entry(self, block):
        for e in self.plan.entries:
            if e.name == block:
                return e
        raise ParameterError(f"live session: no block '{block}' in the diagram")


def _output(flat, ref):
    name, _, port = ref.partition(".")
    if name not in flat.blocks:
        raise ParameterError(f"live session: no block '{name}' for signal '{ref}'")
    return flat.blocks[name].output_port(port)


def _rebuilt(block, values):
    """A new instance of block's type with `values` changed; its layout must be the same."""
    where = f"block '{block.name}' ({block.type_name()})"
    if type(block).initialize is not Block.initialize:
        raise ParameterError(f"{where} keeps run-time state: its parameters cannot change "
                             "while running")
    unknown = sorted(set(values) - set(block.params))
    if unknown:
        raise ParameterError(f"{where}: unknown parameter '{unknown[0]}'")
    new = type(block)(block.name, **{**block.param_values, **values})
    same = ([(p.name, p.size) for p in new.inputs] == [(p.name, p.size) for p in block.inputs]
            and [(p.name, p.size) for p in new.outputs] == [(p.name, p.size) for p in block.outputs]
            and new.n_states == block.n_states and new.d0.size == block.d0.size
            and new.n_zero_crossings == block.n_zero_crossings
            and (new._kernel is None) == (block._kernel is None)
            and (new._kernel is None or new._kernel.params.size == block._kernel.params.size))
    if not same:
        raise ParameterError(f"{where}: these values change the block's ports, states or "
                             "kernel size, which cannot change while running")
    return new
