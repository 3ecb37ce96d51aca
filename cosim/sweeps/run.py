"""Running a sweep's runs: in this process (sync) or on a Dask cluster (local or by address).

Workers keep each diagram loaded once per process (keyed by path and content
hash; the compiled kernels stay in the process and on disk), take runs in
batches, and send one row per run back as each batch finishes. A run that
fails is a row with its one-line error; a batch whose worker dies is retried
by Dask, then split, so that only the run that kills its worker is recorded
as failed. How often Dask retries a task whose worker died is its setting
``distributed.scheduler.allowed-failures`` (default 3).
"""
import hashlib
import logging
import math
import os
import shutil
import tempfile
import time

from cosim.errors import CosimError

_DIAGRAMS = {}          # per process: (path, digest) -> the loaded base diagram
CONNECT_TIMEOUT = 5.0   # s to reach a scheduler given by address


def file_digest(path):
    """SHA-1 of a diagram file's bytes."""
    try:
        with open(path, "rb") as fh:
            return hashlib.sha1(fh.read()).hexdigest()
    except OSError as exc:
        raise CosimError(f"{path}: cannot read the diagram ({exc.strerror})") from None


def base_diagram(path, digest):
    """The diagram file loaded once in this process (checked against the client's digest)."""
    key = (path, digest)
    if key not in _DIAGRAMS:
        from cosim.loader import load
        if file_digest(path) != digest:
            raise CosimError(f"{path}: this worker's copy of the diagram differs from the client's")
        _DIAGRAMS[key] = load(path)
    return _DIAGRAMS[key]


def flat_metrics(metrics):
    """{'joints.overshoot_pct[2]': 3.1, 'path.max_error_m': ...} from cosim.metrics.compute's output."""
    out = {}
    for name, value in metrics.items():
        rows = value if isinstance(value, list) else [value]
        for j, row in enumerate(rows):
            suffix = f"[{j + 1}]" if isinstance(value, list) else ""
            for key, v in row.items():
                if isinstance(v, (int, float)) or v is None:
                    out[f"{name}.{key}{suffix}"] = None if v is None else float(v)
    return out


def run_one(path, digest, run, options, measure=None, signals=None):
    """One run {'run_id', 'params'} -> its row: parameters, metrics, status, wall_s."""
    from cosim.loader import load
    from cosim.metrics import compute
    from cosim.sweeps.space import overrides

    start = time.perf_counter()
    row = {"run_id": run["run_id"], "params": run["params"], "status": "ok"}
    try:
        diagram = load(path, overrides(base_diagram(path, digest), run["params"]))
        result = diagram.simulate(**options)
        if diagram.metrics:
            row.update(flat_metrics(compute(result, diagram.metrics)))
        if measure is not None:
            row.update(measure(diagram, result))
        if signals:
            os.makedirs(signals, exist_ok=True)
            result.to_csv(os.path.join(signals, f"{run['run_id']}.csv"))
    except Exception as exc:            # a failed run is a row, never the end of the sweep
        text = str(exc).strip().splitlines()
        row["status"] = (text[0] if text else type(exc).__name__) if isinstance(exc, CosimError) \
            else f"{type(exc).__name__}: {text[0] if text else ''}"
    row["wall_s"] = time.perf_counter() - start
    return row


def run_batch(path, digest, runs, options, measure=None, signals=None):
    """Rows of several runs, in order (the unit of work a Dask task carries)."""
    logging.getLogger("cosim").setLevel(logging.WARNING)
    return [run_one(path, digest, run, options, measure, signals) for run in runs]


def batch_size(n_runs, n_workers, largest=64):
    """Runs per task: about eight tasks per worker, at most ``largest``."""
    return max(1, min(largest, math.ceil(n_runs / (8 * max(1, n_workers)))))


def execute(path, runs, scheduler="local", workers=None, batch=None, options=None, measure=None,
            signals=None):
    """Yield the rows of ``runs`` (dicts with run_id and params) as they finish.

    scheduler: "sync" (this process), "local" (a LocalCluster, one process per
    core or ``workers``), or the address of a running scheduler ("tcp://host:8786").
    """
    with Pool(scheduler, workers) as pool:
        yield from pool.rows(path, runs, batch, options, measure, signals)


class Pool:
    """Where runs execute: this process ("sync"), a new LocalCluster ("local") or a scheduler's
    address; a context manager that closes what it started. Reused, it keeps the workers warm."""

    def __init__(self, scheduler="local", workers=None, idle_limit=120.0):
        self.scheduler, self.workers, self.cluster, self.client = scheduler, workers, None, None
        self.idle_limit = idle_limit          # s without any worker before the pending runs fail
        self._before = set()                  # child processes that were there before the cluster
        self._scratch = None                  # the cluster's private folder (Dask's worker spaces)
        from .check import scheduler as check_scheduler
        check_scheduler(scheduler)
        check_workers(workers)

    def __enter__(self):
        if self.scheduler == "sync":
            return self
        import multiprocessing

        from distributed import Client, LocalCluster

        logging.getLogger("distributed").setLevel(logging.ERROR)     # its notes are not the user's
        if self.scheduler == "local":
            import dask

            self._before = set(multiprocessing.active_children())
            self._scratch = tempfile.mkdtemp(prefix="cosim_dask_")
            try:
                with dask.config.set({"temporary-directory": self._scratch}):
                    self.cluster = LocalCluster(n_workers=self.workers or os.cpu_count() or 1,
                                                threads_per_worker=1, processes=True,
                                                dashboard_address=":0", silence_logs=logging.ERROR,
                                                local_directory=self._scratch)
                self.client = Client(self.cluster)
            except BaseException:                 # Ctrl-C while the workers start
                self.__exit__()
                raise
        else:
            try:
                self.client = Client(self.scheduler, timeout=CONNECT_TIMEOUT)
            except OSError as exc:
                raise CosimError(f"--scheduler {self.scheduler}: cannot reach the Dask scheduler within "
                                 f"{CONNECT_TIMEOUT:g} s ({str(exc).splitlines()[0][:200]})") from None
        return self

    def __exit__(self, *exc):
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            if self.scheduler == "local":
                _end_workers(self._before)
            if self._scratch is not None:       # Dask leaves its dask-scratch-space behind
                shutil.rmtree(self._scratch, ignore_errors=True)
                self._scratch = None
        return False

    @property
    def n_workers(self):
        if self.client is None:
            return 1
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def rows(self, path, runs, batch=None, options=None, measure=None, signals=None):
        """Yield one row per run as runs finish (in this process: in order)."""
        path = os.path.abspath(path)
        digest = file_digest(path)
        options = dict(options or {})
        if self.client is None:
            for run in runs:
                yield run_batch(path, digest, [run], options, measure, signals)[0]
            return
        yield from _on_dask(self.client, path, digest, runs, batch or batch_size(len(runs), self.n_workers),
                            options, measure, signals, self.idle_limit)


MAX_WORKERS_PER_CORE = 8


def check_workers(workers):
    """CosimError unless `workers` is None or a count from 1 to MAX_WORKERS_PER_CORE per core."""
    if workers is None:
        return
    limit = MAX_WORKERS_PER_CORE * (os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= limit:
        raise CosimError(f"--workers {workers}: give a number of worker processes from 1 to {limit} "
                         f"({MAX_WORKERS_PER_CORE} per core)")


def _end_workers(before, grace=5.0):
    """End the child processes the local cluster started that are still running (after its
    close, or when Ctrl-C came in between): terminate, then kill after `grace` s."""
    import multiprocessing
    left = [p for p in multiprocessing.active_children() if p not in before]
    for p in left:
        p.terminate()
    deadline = time.monotonic() + grace
    for p in left:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)


def _on_dask(client, path, digest, runs, size, options, measure, signals, idle_limit):
    from distributed import as_completed

    pending, suspects, alone = {}, [], set()   # suspects: runs of a batch whose worker died, run one at a time

    def submit(group):
        future = client.submit(run_batch, path, digest, group, options, measure, signals, pure=False)
        pending[future.key] = group
        return future

    queue = as_completed([submit(runs[i:i + size]) for i in range(0, len(runs), size)])
    watchdog = _Watchdog(client, pending, idle_limit)
    try:
        yield from _rows_of(queue, pending, suspects, alone, submit, watchdog)
    finally:
        watchdog.stop()


def _rows_of(queue, pending, suspects, alone, submit, watchdog):
    from concurrent.futures import CancelledError
    from distributed.scheduler import KilledWorker

    for future in queue:
        group = pending.pop(future.key)
        try:
            rows = future.result()
        except KilledWorker:
            if future.key not in alone:        # find the run that kills its worker: each alone
                suspects += group
                rows = []
            else:
                rows = [dict(run_id=group[0]["run_id"], params=group[0]["params"], wall_s=float("nan"),
                             status="failed: the run crashed its worker (retried, crashed every time)")]
        except CancelledError:
            rows = [dict(run_id=r["run_id"], params=r["params"], wall_s=float("nan"),
                         status=f"failed: no Dask worker for {watchdog.limit:g} s") for r in group]
        except Exception as exc:
            rows = [dict(run_id=r["run_id"], params=r["params"], wall_s=float("nan"),
                         status=f"failed on the cluster: {type(exc).__name__}: {exc}".splitlines()[0])
                    for r in group]
        alone.discard(future.key)
        future.release()
        if suspects and not alone:
            suspect = submit([suspects.pop(0)])
            alone.add(suspect.key)
            queue.add(suspect)
        yield from rows


class _Watchdog:
    """Cancels the pending tasks when the cluster has had no worker for ``limit`` s (a worker
    that died and was not replaced), so that a sweep ends instead of waiting for ever."""

    def __init__(self, client, pending, limit, every=1.0):
        import threading
        self.client, self.pending, self.limit = client, pending, limit
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._watch, args=(every,), daemon=True)
        self.thread.start()

    def _watch(self, every):
        seen = time.monotonic()
        while not self.done.wait(every):
            try:
                if self.client.scheduler_info().get("workers"):
                    seen = time.monotonic()
                    continue
            except Exception:           # the scheduler is gone too: the same outcome
                pass
            if time.monotonic() - seen > self.limit:
                from distributed import Future
                self.client.cancel([Future(key, self.client) for key in list(self.pending)])
                seen = time.monotonic()

    def stop(self):
        self.done.set()
