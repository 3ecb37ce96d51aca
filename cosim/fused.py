"""The fused right-hand side: one numba function generated from the blocks' kernels.

When every continuous block of a plan has a Kernel, the plan's output and
derivative passes are generated as Python source calling those kernels on
slices of the flat arrays, compiled by numba and cached on disk (by a hash of
the generated text and of the kernels' source files), so later runs load it.
"""
import functools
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
    """The compiled passes of one plan, with its parameter and work buffers bound.

    band = (ml, mu): lower and upper bandwidth of the Jacobian's structure (states of
    blocks that do not interact never meet); pattern = (rows, cols) of its structural
    non-zeros."""

    def __init__(self, module, params, work, band, pattern, param_slices):
        self._outputs = module.outputs
        self._rhs = module.rhs
        self._jac = module.jacobian
        self._left = module.rhs_left, module.jacobian_left, module.jacobian_banded_left
        self._rows = module.output_rows
        self.P = params
        self.W = work
        self.band = band
        self.pattern = pattern
        self._warm = False
        self.param_slices = param_slices    # block name -> its slice of P

    def outputs(self, t, x, d, S):
        self._outputs(t, x, d, S, self.P, self.W)

    def rhs(self, t, x, d, S):
        return self._rhs(t, x, d, S, self.P, self.W)

    def warm_up(self, x, d, S, index):
        """Load (or compile) every function of the plan now, not in the middle of a run."""
        if self._warm:
            return
        for fn in self._left:
            fn(0.0, x, 1.0, d, S, self.P, self.W)
        self.jacobian(0.0, x, d, S)
        self.output_rows(np.zeros(1), x.reshape(1, -1).copy(), d, S, index)
        self.outputs(0.0, x, d, S)
        self._warm = True

    def bound(self, d, S, banded=False):
        """(rhs, jacobian, extra args) for the solvers' inner loop: call as
        rhs(t, x, t_left, *args), time held at t_left from there on (a left limit); banded:
        the Jacobian in LAPACK's band storage, J[i - j + mu, j], (ml, mu) = band."""
        rhs, jac, jac_banded = self._left
        return rhs, jac_banded if banded else jac, (d, S, self.P, self.W)

    def jacobian(self, t, x, d, S):
        """The exact d(rhs)/dx (n x n), chained from the blocks' partials."""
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
    imports, sources = {}, set()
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
            sources.add(_source_file(py))
        return imports[key]

    structure = _structure(cont)
    needed = structure[4]
    out_lines, state_lines, der_lines, calls = [], [], [], {}
    for i, e in enumerate(cont):
        k = e.block._kernel
        params = np.asarray(k.params, dtype=float).ravel()
        p_slice = f"P[{p_off}:{p_off + params.size}]"
        p_slices[e.name] = slice(p_off, p_off + params.size)
        p_parts.append(params)
        p_off += params.size
        u_expr, gather, w_off = _inputs(e, w_off)
        xs, ds = f"x[{e.xs.start}:{e.xs.stop}]", f"d[{e.ds.start}:{e.ds.stop}]"
        calls[e.name] = (xs, ds, u_expr, p_slice, gather)
        if e.block.outputs:
            y0, y1 = e.out_slices[0].start, e.out_slices[-1].stop
            call = gather + [f"{ref(k.output)}(t, {xs}, {ds}, {u_expr}, {p_slice}, S[{y0}:{y1}])"]
            out_lines += call
            if i in needed:
                state_lines += call
        if e.block.n_states:
            der_lines += gather         # again: inputs computed after this block's outputs
            der_lines.append(f"{ref(k.derivative)}(t, {xs}, {ds}, {u_expr}, {p_slice}, "
                             f"dx[{e.xs.start}:{e.xs.stop}])")
    jac_lines, band, pattern = _jacobian(plan, structure, calls, ref)
    text = _module_text(imports, out_lines, state_lines, der_lines, jac_lines, plan.n_states, band)
    digest = hashlib.sha1(text.encode())
    for src in sorted(sources):
        digest.update(_file_digest(src))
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
    return Fused(module, params, np.zeros(max(w_off, 1)), band, pattern, p_slices)


@functools.lru_cache(maxsize=None)
def _source_file(fn):
    return inspect.getsourcefile(fn)


@functools.lru_cache(maxsize=None)
def _file_digest(path):
    """SHA-1 of a kernel's source file, read once per process."""
    with open(path, "rb") as fh:
        return hashlib.sha1(fh.read()).digest()


def _structure(cont):
    """(owner, inputs, drivers, live, needed) of the continuous blocks (by index in cont):
    owner maps a signal index to (block, row in its outputs); inputs are a block's input
    signal indices; drivers the blocks driving them; live: reached from a state; needed:
    reaching a derivative (the blocks the right-hand side must evaluate)."""
    owner = {}
    for i, e in enumerate(cont):
        if e.block.outputs:
            y0 = e.out_slices[0].start
            for s in range(y0, e.out_slices[-1].stop):
                owner[s] = (i, s - y0)
    inputs = [_input_indices(e) for e in cont]
    drivers = [sorted({owner[s][0] for s in idx if s in owner}) for idx in inputs]
    consumers = [[] for _ in cont]
    for i, ds in enumerate(drivers):
        for j in ds:
            consumers[j].append(i)
    stateful = [i for i, e in enumerate(cont) if e.block.n_states]
    return owner, inputs, drivers, _reach(stateful, consumers), _reach(stateful, drivers)


def _reach(start, edges):
    seen, todo = set(start), list(start)
    while todo:
        for j in edges[todo.pop()]:
            if j not in seen:
                seen.add(j)
                todo.append(j)
    return seen


def _jacobian(plan, structure, calls, ref):
    """Lines of the chained Jacobian, its band (ml, mu) and structural pattern (rows, cols).

    Only blocks between states count: reached from a state (live) and reaching a
    derivative (needed). Each block's partials A (its kernel's, or forward differences of
    its kernels) are chained in evaluation order: D_b = dy_b/dx over the columns of its
    connected component, from A and the D of the blocks that drive its inputs."""
    cont = plan.cont
    owner, inputs, drivers, live, needed = structure
    active = live & needed
    root = list(range(len(cont)))              # union-find: connected components of the wiring

    def find(i):
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i
    for i in active:
        for j in drivers[i]:
            if j in active:
                root[find(i)] = find(j)
    window = {}
    for i in active:
        xs = cont[i].xs
        if xs.stop > xs.start:
            lo, hi = window.get(find(i), (xs.start, xs.stop))
            window[find(i)] = (min(lo, xs.start), max(hi, xs.stop))
    feeds = {j for i in active for j in drivers[i] if j in active}
    lines, ml, mu, rows, cols = ["J = np.zeros(shape)"], 0, 0, [], []
    pass2 = []
    for i, e in enumerate(cont):
        if i not in active:
            continue
        lo, hi = window[find(i)]
        b = e.block
        ny, nx, nu = sum(p.size for p in b.outputs), b.n_states, inputs[i].size
        xoff = e.xs.start - lo
        xs, ds, u_expr, p_slice, gather = calls[e.name]
        lines += gather
        lines.append(f"A{i} = np.zeros(({ny + nx}, {nx + nu}))")
        if b._kernel.jacobian is not None:
            lines.append(f"{ref(b._kernel.jacobian)}(t, {xs}, {ds}, {u_expr}, {p_slice}, A{i})")
        else:
            lines += _difference_lines(i, b, xs, ds, u_expr, p_slice, ref)
        du = _gather_lines(i, inputs[i], owner, active, lo, hi)
        if i in feeds:
            early = [ln for ln, j in du if j < i]     # later drivers: no feedthrough
            lines.append(f"DU{i} = np.zeros(({nu}, {hi - lo}))")
            lines += early
            lines.append(f"D{i} = np.zeros(({ny}, {hi - lo}))")
            lines.append(f"chain(A{i}, 0, {ny}, {nx}, {xoff}, DU{i}, D{i})")
        if nx:
            pass2.append(f"DU{i} = np.zeros(({nu}, {hi - lo}))")
            pass2 += [ln for ln, _ in du]
            pass2.append(f"F = np.zeros(({nx}, {hi - lo}))")
            pass2.append(f"chain(A{i}, {ny}, {ny + nx}, {nx}, {xoff}, DU{i}, F)")
            pass2.append(f"put(J, {e.xs.start}, {lo}, F, banded, mu)")
            ml = max(ml, e.xs.stop - 1 - lo)
            mu = max(mu, hi - 1 - e.xs.start)
            r, c = np.meshgrid(np.arange(e.xs.start, e.xs.stop), np.arange(lo, hi), indexing="ij")
            rows.append(r.ravel())
            cols.append(c.ravel())
    lines += pass2
    pattern = (np.concatenate(rows), np.concatenate(cols)) if rows else (np.zeros(0, int),) * 2
    return lines, (ml, mu), pattern


def _input_indices(e):
    views = e.in_views
    if not views:
        return np.zeros(0, dtype=np.intp)
    return np.concatenate([np.arange(v.start, v.stop) if isinstance(v, slice) else v
                           for v in views]).astype(np.intp)


def _gather_lines(i, idx, owner, active, lo, hi):
    """[(line, driver)]: copy the rows of the drivers' D into DU{i}, in runs."""
    out, k = [], 0
    while k < idx.size:
        src = owner.get(int(idx[k]))
        if src is None or src[0] not in active:
            k += 1
            continue
        j, r = src
        n = 1
        while k + n < idx.size and owner.get(int(idx[k + n])) == (j, r + n):
            n += 1
        out.append((f"DU{i}[{k}:{k + n}, :] = D{j}[{r}:{r + n}, :]", j))
        k += n
    return out


def _difference_lines(i, b, xs, ds, u_expr, p_slice, ref):
    """Forward differences of a block's own kernels into A{i} (a block without jacobian)."""
    k = b._kernel
    ny, nx = sum(p.size for p in b.outputs), b.n_states
    out = [f"xb = {xs}.copy()", f"ub = {u_expr}.copy()"]
    if ny:
        out += [f"y0 = np.empty({ny})", f"{ref(k.output)}(t, xb, {ds}, ub, {p_slice}, y0)"]
    if nx:
        out += [f"f0 = np.empty({nx})", f"{ref(k.derivative)}(t, xb, {ds}, ub, {p_slice}, f0)"]
    out += ["for j in range(xb.size + ub.size):",
            "    if j < xb.size:",
            "        h = 1.49e-8 * max(1.0, abs(xb[j]))",
            "        xb[j] += h",
            "    else:",
            "        h = 1.49e-8 * max(1.0, abs(ub[j - xb.size]))",
            "        ub[j - xb.size] += h"]
    if ny:
        out += [f"    y1 = np.empty({ny})", f"    {ref(k.output)}(t, xb, {ds}, ub, {p_slice}, y1)",
                f"    A{i}[0:{ny}, j] = (y1 - y0) / h"]
    if nx:
        out += [f"    f1 = np.empty({nx})", f"    {ref(k.derivative)}(t, xb, {ds}, ub, {p_slice}, f1)",
                f"    A{i}[{ny}:{ny + nx}, j] = (f1 - f0) / h"]
    out += ["    xb[:] = " + xs, "    ub[:] = " + u_expr]
    return out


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


def _module_text(imports, out_lines, state_lines, der_lines, jac_lines, n_states, band):
    head = ["# generated by cosim.fused: the fused passes of one plan", "import numpy as np",
            "from numba import njit", "from cosim.chain import chain, put"]
    head += [f"from {mod} import {qual} as {alias}" for (mod, qual), alias in imports.items()]
    body = ["", "", "@njit(cache=True)", "def outputs(t, x, d, S, P, W):"]
    body += ["    " + line for line in out_lines] or ["    pass"]
    body += ["", "", "@njit(cache=True)", "def state_outputs(t, x, d, S, P, W):",
             "    # only the outputs that the derivatives need"]
    body += ["    " + line for line in state_lines] or ["    pass"]
    body += ["", "", "@njit(cache=True)", "def rhs(t, x, d, S, P, W):", "    state_outputs(t, x, d, S, P, W)",
             f"    dx = np.empty({n_states})"]
    body += ["    " + line for line in der_lines]
    body += ["    return dx", ""]
    body += ["", "@njit(cache=True)", "def _jacobian(t, x, d, S, P, W, shape, banded, mu):",
             "    state_outputs(t, x, d, S, P, W)"]
    body += ["    " + line for line in jac_lines]
    body += ["    return J", ""]
    body += JACOBIAN.format(n=n_states, ml=band[0], mu=band[1]).splitlines()
    return "\n".join(head + body)


JACOBIAN = """
@njit(cache=True)
def jacobian(t, x, d, S, P, W):
    return _jacobian(t, x, d, S, P, W, ({n}, {n}), False, 0)


@njit(cache=True)
def rhs_left(t, x, t_left, d, S, P, W):
    return rhs(min(t, t_left), x, d, S, P, W)


@njit(cache=True)
def jacobian_left(t, x, t_left, d, S, P, W):
    return _jacobian(min(t, t_left), x, d, S, P, W, ({n}, {n}), False, 0)


@njit(cache=True)
def jacobian_banded_left(t, x, t_left, d, S, P, W):
    return _jacobian(min(t, t_left), x, d, S, P, W, ({ml} + {mu} + 1, {n}), True, {mu})


@njit(cache=True)
def output_rows(times, X, d, S, P, W, index):
    rows = np.empty((times.size, index.size))
    for k in range(times.size):
        outputs(times[k], X[k], d, S, P, W)
        for j in range(index.size):
            rows[k, j] = S[index[j]]
    return rows
"""
