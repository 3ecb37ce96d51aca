"""The fused right-hand side: one numba function generated from the blocks' kernels.

When every continuous block of a plan has a Kernel, the plan's output and
derivative passes are generated as Python source calling those kernels on
slices of the flat arrays, compiled by numba and cached on disk (by a hash of
the generated text and of the kernels' source files), so later runs load it.
"""
import hashlib
import importlib.util
import inspect
import logging
import os
import sys

import numpy as np

from ._cache import cache_root

log = logging.getLogger("cosim")


def cache_dir():
    """Where generated plans live ($COSIM_CACHE or ~/.cache/cosim, then plans/)."""
    path = os.path.join(cache_root(), "plans")
    os.makedirs(path, exist_ok=True)
    return path


class Fused:
    """The compiled passes of one plan, with its parameter and work buffers bound."""

    def __init__(self, module, params, work, param_slices):
        self._outputs = module.outputs
        self._rhs = module.rhs
        self._jac = module.jacobian
        self._rows = module.output_rows
        self.P = params
        self.W = work
        self.param_slices = param_slices    # block name -> its slice of P

    def outputs(self, t, x, d, S):
        self._outputs(t, x, d, S, self.P, self.W)

    def rhs(self, t, x, d, S):
        return self._rhs(t, x, d, S, self.P, self.W)

    def warm_up(self, x, d, S, index):
        """Load (or compile) every function of the plan now, not in the middle of a run."""
        self.rhs(0.0, x, d, S)
        self.jacobian(0.0, x, d, S)
        self.output_rows(np.zeros(1), x.reshape(1, -1).copy(), d, S, index)
        self.outputs(0.0, x, d, S)

    def bound(self, d, S):
        """(rhs, jacobian, extra args): call as rhs(t, x, *args), for the solvers' inner loop."""
        return self._rhs, self._jac, (d, S, self.P, self.W)

    def jacobian(self, t, x, d, S):
        return self._jac(t, x, d, S, self.P, self.W)

    def output_rows(self, times, X, d, S, index):
        """S[index] after the outputs at each (times[k], X[k]): a (len(times), len(index)) array."""
        return self._rows(times, X, d, S, self.P, self.W, index)


def build_fused(plan):
    """A Fused for the plan, or None when some continuous block has no kernel."""
    cont = plan.cont
    for e in cont:
        k = e.block._kernel
        if k is None or (e.block.outputs and k.output is None) or \
                (e.block.n_states and k.derivative is None):
            return None
    if any(e not in cont for e in plan.stateful) or any(e.only is not None for e in plan.order):
        return None
    lines, imports, sources = [], {}, set()
    p_parts, p_off, w_off = [], 0, 0
    p_slices = {}

    def ref(fn):
        py = getattr(fn, "py_func", None)
        if py is None:
            raise TypeError(f"kernel {fn!r} is not a numba function")
        alias = f"k{len(imports)}"
        key = (py.__module__, py.__qualname__)
        if key not in imports:
            imports[key] = alias
            sources.add(inspect.getsourcefile(py))
        return imports[key]

    out_lines, der_lines = [], []
    for e in cont:
        k = e.block._kernel
        params = np.asarray(k.params, dtype=float).ravel()
        p_slice = f"P[{p_off}:{p_off + params.size}]"
        p_slices[e.name] = slice(p_off, p_off + params.size)
        p_parts.append(params)
        p_off += params.size
        u_expr, gather, w_off = _inputs(e, w_off)
        xs, ds = f"x[{e.xs.start}:{e.xs.stop}]", f"d[{e.ds.start}:{e.ds.stop}]"
        if e.block.outputs:
            y0, y1 = e.out_slices[0].start, e.out_slices[-1].stop
            out_lines += gather
            out_lines.append(f"{ref(k.output)}(t, {xs}, {ds}, {u_expr}, {p_slice}, S[{y0}:{y1}])")
        if e.block.n_states:
            der_lines += gather         # again: inputs computed after this block's outputs
            der_lines.append(f"{ref(k.derivative)}(t, {xs}, {ds}, {u_expr}, {p_slice}, "
                             f"dx[{e.xs.start}:{e.xs.stop}])")
    text = _module_text(imports, out_lines, der_lines, plan.n_states)
    digest = hashlib.sha1(text.encode())
    for src in sorted(sources):
        with open(src, "rb") as fh:
            digest.update(fh.read())
    name = f"cosim_plan_{digest.hexdigest()[:16]}"
    path = os.path.join(cache_dir(), name + ".py")
    if not os.path.exists(path):
        log.info("compiling the fused plan of '%s' with numba (first run; cached in %s)",
                 plan.diagram.name, os.path.dirname(path))
        tmp = path + f".{os.getpid()}.tmp"
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
    params = np.concatenate(p_parts) if p_parts else np.zeros(0)
    return Fused(module, params, np.zeros(max(w_off, 1)), p_slices)


def _inputs(e, w_off):
    """Expression for a block's concatenated inputs and the gather lines it needs."""
    views = e.in_views
    if not views:
        return "W[0:0]", [], w_off
    idx = np.concatenate([np.arange(v.start, v.stop) if isinstance(v, slice) else v for v in views])
    if idx.size and np.all(np.diff(idx) == 1):
        return f"S[{idx[0]}:{idx[-1] + 1}]", [], w_off
    lines, start = [], w_off
    j = 0
    while j < idx.size:          # copy runs of consecutive indices as slices
        k = j
        while k + 1 < idx.size and idx[k + 1] == idx[k] + 1:
            k += 1
        n = k - j + 1
        lines.append(f"W[{w_off + j}:{w_off + j + n}] = S[{idx[j]}:{idx[j] + n}]")
        j = k + 1
    return f"W[{start}:{start + idx.size}]", lines, w_off + idx.size


def _module_text(imports, out_lines, der_lines, n_states):
    head = ["# generated by cosim.fused: the fused passes of one plan", "import numpy as np",
            "from numba import njit"]
    head += [f"from {mod} import {qual} as {alias}" for (mod, qual), alias in imports.items()]
    body = ["", "", "@njit(cache=True)", "def outputs(t, x, d, S, P, W):"]
    body += ["    " + line for line in out_lines] or ["    pass"]
    body += ["", "", "@njit(cache=True)", "def rhs(t, x, d, S, P, W):", "    outputs(t, x, d, S, P, W)",
             f"    dx = np.empty({n_states})"]
    body += ["    " + line for line in der_lines]
    body += ["    return dx", ""]
    body += JACOBIAN.splitlines()
    return "\n".join(head + body)


JACOBIAN = """
@njit(cache=True)
def jacobian(t, x, d, S, P, W):
    # forward differences of rhs, column by column (step sqrt(eps) scaled by |x|)
    n = x.size
    f0 = rhs(t, x, d, S, P, W)
    J = np.empty((n, n))
    xp = x.copy()
    for j in range(n):
        h = 1.49e-8 * max(1.0, abs(x[j]))
        xp[j] = x[j] + h
        fj = rhs(t, xp, d, S, P, W)
        for i in range(n):
            J[i, j] = (fj[i] - f0[i]) / h
        xp[j] = x[j]
    rhs(t, x, d, S, P, W)
    return J


@njit(cache=True)
def output_rows(times, X, d, S, P, W, index):
    rows = np.empty((times.size, index.size))
    for k in range(times.size):
        outputs(times[k], X[k], d, S, P, W)
        for j in range(index.size):
            rows[k, j] = S[index[j]]
    return rows
"""
