"""The fused plan: a program of the plan's continuous blocks for cosim.program.

When every continuous block of a plan has a Kernel, its output, derivative and Jacobian
passes become a table of operations over the flat arrays (cosim.program), calling the
kernels through their C entry points (cosim.kernels). Nothing is compiled per plan: the
interpreter is compiled once, and each kernel once per machine, whatever the diagram.
"""
import numpy as np

from . import kernels
from . import program as pg
from .errors import DiagramError


class Fused:
    """The program of one plan and its buffer B = [d | S | P | W]: the plan's discrete states
    and signals (the plan's d and S are views of B), the kernels' parameters and the gathered
    inputs.

    band = (ml, mu): lower and upper bandwidth of the Jacobian's structure (states of
    blocks that do not interact never meet); pattern = (rows, cols) of its structural
    non-zeros; param_slices: block name -> its slice of P; checks: the kernels' check()
    (kernels calling foreign code), run after each pass."""

    def __init__(self, prog, buffer, sizes, band, pattern, param_slices, checks=()):
        nd, ns, n_p = sizes
        self.prog, self.B, self.n = prog, buffer, int(prog[0, pg.N_STATES])
        self.d, self.S, self.P = buffer[:nd], buffer[nd:nd + ns], buffer[nd + ns:nd + ns + n_p]
        self.band = band
        self.pattern = pattern
        self.param_slices = param_slices
        self.checks = tuple(checks)
        self.params_version = 0         # counts the changes of P
        self._solver_arrays = {}        # banded -> (context, dx, M, J) of solver_functions

    def outputs(self, t, x):
        pg.outputs(t, _contiguous(x), self.prog, self.B)
        self.check()

    def rhs(self, t, x):
        dx = np.empty(self.n)
        pg.rhs_into(t, _contiguous(x), self.prog, self.B, dx)
        self.check()
        return dx

    def check(self):
        """Raise the error of a call that failed inside a kernel (an FMU's)."""
        for check in self.checks:
            check()

    def solver_functions(self, t_left, banded=False):
        """(rhs, jac) for the solvers' inner loop: rhs(t, x) the derivatives, jac(t, x)
        their Jacobian, time held at t_left from there on (a left limit). They fill and
        return the plan's buffers, the same for every pair (copy what must be kept); x:
        C-contiguous float64; banded: the Jacobian in LAPACK's band storage,
        J[i - j + mu, j], (ml, mu) = band."""
        if banded not in self._solver_arrays:
            dx = np.empty(self.n)
            M, J = self._scratch(), np.zeros((sum(self.band) + 1 if banded else self.n, self.n))
            self._solver_arrays[banded] = pg.context(self.prog, self.B, dx, M, J, banded,
                                                     0.0), dx, M, J
        base, dx, M, J = self._solver_arrays[banded]
        ctx = base.copy()
        ctx.view(np.float64)[pg.T_LEFT] = t_left
        rhs_left, jacobian_left, checks = pg.rhs_left, pg.jacobian_left, self.checks

        def rhs(t, x):
            rhs_left(t, x, ctx)
            for check in checks:
                check()
            return dx

        def jac(t, x):
            jacobian_left(t, x, ctx)
            for check in checks:
                check()
            return J
        rhs.held = jac.held = (self.prog, self.B, M)    # the context's arrays, alive with it
        return rhs, jac

    def jacobian(self, t, x):
        """The exact d(rhs)/dx (n x n), chained from the blocks' partials."""
        J = np.zeros((self.n, self.n))
        pg.jacobian_into(t, _contiguous(x), self.prog, self.B, self._scratch(), J, False)
        self.check()
        return J

    def output_rows(self, times, X, index, rows):
        """rows[k] = S[index] after the outputs at each (times[k], X[k]); rows: a C-contiguous
        (len(times), len(index)) float64 array."""
        pg.output_rows(_contiguous(times), _contiguous(X), self.prog, self.B,
                       index + self.d.size, rows)
        self.check()

    def values_key(self):
        """What, with the states, all the program's results depend on: the bytes of d and S,
        and the version of P."""
        return self.B[:self.d.size + self.S.size].tobytes(), self.params_version

    def reread_parameters(self, cont):
        """Copy the kernels' parameters of the blocks `cont` into P again (a new
        params_version when they changed); False when a block's number of them changed."""
        for e in cont:
            new = np.asarray(e.block._kernel.params, dtype=float).ravel()
            held = self.P[self.param_slices[e.name]]
            if new.size != held.size:
                return False
            if not pg.same_values(held, new):
                held[:] = new
                self.params_version += 1
        return True

    def _scratch(self):
        return np.zeros(self.prog[0, pg.SCRATCH])


def _contiguous(a):
    return np.ascontiguousarray(a, dtype=float)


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
    entries = {e.name: _entry_points(e) for e in cont}
    params = [np.asarray(e.block._kernel.params, dtype=float).ravel() for e in cont]
    nd, ns, n_p = plan.d.size, plan.S.size, sum(p.size for p in params)
    base = _Base(nd, nd + ns, nd + ns + n_p)
    p_off, w_off, p_slices = 0, 0, {}
    structure = _structure(cont)
    needed, feeding = structure[4], structure[5]
    sections = {pg.OUTPUTS: [], pg.STATE_OUTPUTS: [], pg.DERIVATIVES: []}
    calls = {}
    for i, (e, p) in enumerate(zip(cont, params)):
        p_slices[e.name] = slice(p_off, p_off + p.size)
        u_ref, gather, w_off = _inputs(e, w_off, base)
        operands = [e.xs.start, e.xs.stop, e.ds.start, e.ds.stop, *u_ref, base.P + p_off,
                    base.P + p_off + p.size]
        p_off += p.size
        # the state outputs gather a block's inputs before its derivative or partials need
        # them (a block with states or between states is needed for the derivatives)
        again = [] if e.block.outputs else gather
        calls[e.name] = (operands, again)
        if e.block.outputs:
            y0, y1 = e.out_slices[0].start + base.S, e.out_slices[-1].stop + base.S
            call = gather + [[pg.OUT, entries[e.name][0], *operands, y0, y1]]
            sections[pg.OUTPUTS] += call
            if i in feeding:
                sections[pg.STATE_OUTPUTS] += call
            elif i in needed:       # a block with states whose outputs no derivative reads
                sections[pg.STATE_OUTPUTS] += gather
        if e.block.n_states:
            sections[pg.DERIVATIVES] += again + [[pg.DER, entries[e.name][1], *operands,
                                                  e.xs.start, e.xs.stop]]
    jac_rows, scratch, band, pattern = _jacobian(plan, structure, calls, entries)
    sections[pg.JACOBIAN] = jac_rows
    prog = _table(sections, plan.n_states, scratch, band)
    buffer = np.zeros(base.W + w_off)
    buffer[:nd], buffer[nd:nd + ns] = plan.d, plan.S
    if params:
        buffer[base.P:base.W] = np.concatenate(params)
    checks = [e.block._kernel.check for e in cont if e.block._kernel.check is not None]
    return Fused(prog, buffer, (nd, ns, n_p), band, pattern, p_slices, checks)


class _Base:
    """Where d, S, P and W start in the buffer (d at 0)."""

    def __init__(self, S, P, W):
        self.S, self.P, self.W = S, P, W


def _table(sections, n_states, scratch, band):
    """The program: header row, then each section's rows, padded to pg.WIDTH."""
    rows, header = [], np.zeros(pg.WIDTH, dtype=np.int64)
    for key in (pg.OUTPUTS, pg.STATE_OUTPUTS, pg.DERIVATIVES, pg.JACOBIAN):
        header[key] = len(rows) + 1
        rows += sections[key]
        header[key + 1] = len(rows) + 1
    header[[pg.N_STATES, pg.SCRATCH, pg.LOWER, pg.UPPER]] = n_states, max(scratch, 1), *band
    prog = np.zeros((len(rows) + 1, pg.WIDTH), dtype=np.int64)
    prog[0] = header
    for k, row in enumerate(rows, start=1):
        prog[k, :len(row)] = row
    return prog


def _structure(cont):
    """(owner, inputs, drivers, live, needed, feeding) of the continuous blocks (by index in
    cont): owner maps a signal index to (block, row in its outputs); inputs are a block's
    input signal indices; drivers the blocks driving them; live: reached from a state;
    needed: reaching a derivative (the blocks the right-hand side must evaluate); feeding:
    those of them whose outputs a derivative reads (the state outputs)."""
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
    fed = {j for i in stateful for j in drivers[i]}
    return (owner, inputs, drivers, _reach(stateful, consumers), _reach(stateful, drivers),
            _reach(fed, drivers))


def _reach(start, edges):
    seen, todo = set(start), list(start)
    while todo:
        for j in edges[todo.pop()]:
            if j not in seen:
                seen.add(j)
                todo.append(j)
    return seen


def _entry_points(e):
    """(output, derivative, jacobian) entry-point addresses of a block's kernel (0: none)."""
    k = e.block._kernel
    try:
        return tuple(kernels.address(fn, matrix=m) if fn is not None else 0
                     for fn, m in ((k.output, False), (k.derivative, False), (k.jacobian, True)))
    except TypeError as exc:
        raise DiagramError(f"block '{e.name}': {exc} (a fused plan calls module-level numba "
                           f"kernels; fast = false runs the block without)") from None


def _jacobian(plan, structure, calls, entries):
    """Rows of the chained Jacobian, the scratch it needs, its band (ml, mu) and structural
    pattern (rows, cols).

    Only blocks between states count: reached from a state (live) and reaching a
    derivative (needed). Each block's partials A (its kernel's, or forward differences of
    its kernels) are chained in evaluation order: D_b = dy_b/dx over the columns of its
    connected component, from A and the D of the blocks that drive its inputs."""
    cont = plan.cont
    owner, inputs, drivers, live, needed = structure[:5]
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
    scratch = [0]

    def alloc(size):
        scratch[0] += size
        return scratch[0] - size
    rows, pass2, D, span = [], [], {}, {}
    ml, mu, p_rows, p_cols = 0, 0, [], []
    for i, e in enumerate(cont):
        if i not in active:
            continue
        lo, hi = window[find(i)]
        w = hi - lo
        b = e.block
        ny, nx, nu = sum(p.size for p in b.outputs), b.n_states, inputs[i].size
        xoff = e.xs.start - lo
        operands, gather = calls[e.name]
        rows += gather
        a = alloc((ny + nx) * (nx + nu))
        out, der, jac = entries[e.name]
        if jac:
            rows.append([pg.JAC, jac, *operands, a, ny + nx, nx + nu])
        else:
            rows.append([pg.DIFF, out, *operands, a, ny, nx, der])   # called as ny, nx ask
        du_rows = _gather_rows(inputs[i], owner, active)

        def chain(r0, r1, out, early, i=i, a=a, nx=nx, nu=nu, w=w, xoff=xoff, du_rows=du_rows):
            """Rows for out (r1 - r0 rows of w) = A[r0:r1] through the states and the
            drivers' D (later drivers: no feedthrough), and the columns it can fill."""
            ops = [[pg.STATES, a, nx + nu, r0, r1, nx, xoff, w, out]] if nx else []
            cols = [(xoff, xoff + nx)] if nx else []
            for row, j, r, n in du_rows:
                if not early or j < i:
                    ops.append([pg.CHAIN, a, nx + nu, r0, r1, nx + row, n, D[j] + r * w, w, out,
                                *span[j]])
                    cols.append(span[j])
            return ops, (min(c[0] for c in cols), max(c[1] for c in cols)) if cols else (0, 0)
        if i in feeds:
            D[i] = alloc(ny * w)
            ops, span[i] = chain(0, ny, D[i], early=True)
            rows += ops
        if nx:              # after every block's D is known
            f = alloc(nx * w)
            pass2.append((chain, ny, ny + nx, f, [pg.PUT, f, nx, w, e.xs.start, lo]))
            ml = max(ml, e.xs.stop - 1 - lo)
            mu = max(mu, hi - 1 - e.xs.start)
            r, c = np.meshgrid(np.arange(e.xs.start, e.xs.stop), np.arange(lo, hi), indexing="ij")
            p_rows.append(r.ravel())
            p_cols.append(c.ravel())
    pattern = ((np.concatenate(p_rows), np.concatenate(p_cols)) if p_rows
               else (np.zeros(0, int),) * 2)
    for chain, r0, r1, f, put in pass2:
        rows += chain(r0, r1, f, early=False)[0] + [put]
    return rows, scratch[0], (ml, mu), pattern


def _input_indices(e):
    views = e.in_views
    if not views:
        return np.zeros(0, dtype=np.intp)
    return np.concatenate([np.arange(v.start, v.stop) if isinstance(v, slice) else v
                           for v in views]).astype(np.intp)


def _gather_rows(idx, owner, active):
    """[(input row, driver, row in its D, n)]: the runs of a block's input elements that
    active drivers' outputs give (each through n rows of the driver's D)."""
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
        out.append((k, j, r, n))
        k += n
    return out


def _inputs(e, w_off, base):
    """([start, stop] in the buffer of a block's concatenated inputs, the COPY rows
    gathering them into W, the next free offset of W)."""
    idx = _input_indices(e)
    if not idx.size:
        return [base.W, base.W], [], w_off
    if np.all(np.diff(idx) == 1):
        return [base.S + int(idx[0]), base.S + int(idx[-1]) + 1], [], w_off
    rows, j = [], 0
    while j < idx.size:          # copy runs of consecutive indices
        k = j
        while k + 1 < idx.size and idx[k + 1] == idx[k] + 1:
            k += 1
        rows.append([pg.COPY, base.W + w_off + j, base.S + int(idx[j]), k - j + 1])
        j = k + 1
    return [base.W + w_off, base.W + w_off + idx.size], rows, w_off + idx.size
