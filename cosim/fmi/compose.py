"""Compose the C fragments of a diagram's blocks into one `CModel`: one FMU of a block, a
subsystem or a whole diagram.

Every chosen block gives its fragment (`c_code()`, a `CBlock`; blocks/c/block.h); the
generated `diagram_model.c` calls them in the engine's evaluation order (the Plan's), with
all signals in one buffer laid out as the Plan's. FMU inputs are the chosen blocks' inputs
wired from outside (named `block.port[i]`, or a subsystem's inports); outputs are their
outputs wired to the outside and the logged ones (or a subsystem's outports). Parameters
are `block.param[i]`, states `block.state`. A sampled block is called at its hits
t = offset + k period (time events in Model Exchange, ends of internal steps in
Co-Simulation); its outputs are held in discrete states `block.held[i]` in between.
Where every block gives its partials, the model has exact ones (compose_jacobian.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from cosim.block import Discrete
from cosim.diagram import Subsystem, _resolve_source, _resolve_targets

from .cnames import c_comment, mangle
from .cmodel import CBlock, CModel, DefaultExperiment, IntegerParameter, RealParameter, Signal, scalar_names
from .compose_jacobian import exact, jacobian_source
from .errors import ExportError

MODEL_FILE = "diagram_model.c"


@dataclass
class _Part:
    """One chosen block in the composed model, with its offsets in the global arrays."""
    name: str
    block: object
    code: CBlock
    rp: int = 0
    ip: int = 0
    mode: int = 0
    x: int = 0
    d: int = 0           # its own discrete states, then (sampled) held outputs and the hit count
    z: int = 0
    sampled: int = -1    # index among the sampled blocks
    inputs: list = field(default_factory=list)   # per input element: ("S", index) or ("u", index)
    out: int = 0         # first signal of its outputs in S
    ny: int = 0

    @property
    def n_rp(self): return sum(p.size for p in self.code.real_parameters)
    @property
    def n_ip(self): return len(self.code.integer_parameters)
    @property
    def nd(self): return self.code.n_discrete + (self.ny + 1 if self.sampled >= 0 else 0)


def c_code_of(block, name: str) -> CBlock:
    """The block's C fragment, or an ExportError naming the block."""
    c_code = getattr(block, "c_code", None)
    if c_code is None:
        raise ExportError(f"block '{name}' ({block.type_name()}) cannot be exported: it has no C code"
                          + (" (a Function runs Python code)" if block.type_name() == "Function" else ""))
    code = c_code()
    if not isinstance(code, CBlock):
        raise ExportError(f"block '{name}': c_code() returned {type(code).__name__}, not a CBlock")
    if len(code.state_names) != block.n_states:
        raise ExportError(f"block '{name}': its C fragment has {len(code.state_names)} states, "
                          f"the block {block.n_states}")
    return code


def _choose(diagram, flat, blocks):
    """(leaf names, subsystem name or None) of the chosen blocks."""
    if blocks is None:
        return list(flat.blocks), None
    where = diagram._where()
    if len(blocks) == 1 and isinstance(diagram.blocks.get(blocks[0]), Subsystem):
        prefix = blocks[0] + "/"
        return [n for n in flat.blocks if n.startswith(prefix)], blocks[0]
    chosen = []
    for name in blocks:
        leaves = [n for n in flat.blocks if n == name or n.startswith(name + "/")]
        if not leaves:
            raise ExportError(f"{where}no block named '{name}' in the diagram (blocks: "
                              f"{', '.join(sorted(diagram.blocks))})")
        chosen += [n for n in leaves if n not in chosen]
    return chosen, None


def compose(diagram, blocks=None, name="diagram") -> CModel:
    """The CModel of the chosen blocks of a loaded diagram (None: all; one subsystem's name:
    that subsystem with its declared interface; names "sub/inner" inside subsystems)."""
    plan = diagram.compile(fast=False)
    flat = plan.flat
    chosen, subsystem = _choose(diagram, flat, blocks)
    if not chosen:
        raise ExportError(f"{diagram._where()}no blocks to export")
    chosen_set = set(chosen)
    prefix = subsystem + "/" if subsystem else ""
    vname = lambda leaf: leaf[len(prefix):].replace("/", ".")

    parts, rp, ip, mode, x, d, z, n_sampled = {}, 0, 0, 0, 0, 0, 0, 0
    for entry in plan.entries:
        if entry.name not in chosen_set:
            continue
        block = entry.block
        part = _Part(entry.name, block, c_code_of(block, entry.name), rp, ip, mode, x, d, z,
                     out=plan.signal_offsets[(entry.name, block.outputs[0].name)] if block.outputs else 0,
                     ny=sum(o.size for o in block.outputs))
        if isinstance(block.sample_time, Discrete):
            keys = [p.name for p in part.code.real_parameters]
            if "period" not in keys or "offset" not in keys:
                raise ExportError(f"block '{entry.name}': a sampled block's C fragment needs parameters "
                                  "period and offset")
            part.sampled, n_sampled = n_sampled, n_sampled + 1
        parts[entry.name] = part
        rp, ip, mode = rp + part.n_rp, ip + part.n_ip, mode + len(part.code.modes)
        x, d, z = x + block.n_states, d + part.nd, z + part.code.n_zero_crossings

    inputs, u_of = _inputs(diagram, flat, plan, parts, subsystem, vname)
    for part in parts.values():
        for port in part.block.inputs:
            for i in range(port.size):
                src, src_port, e = flat.wires[(part.name, port.name, i)]
                key = (part.name, port.name, i)
                part.inputs.append(("u", u_of[key]) if key in u_of else
                                   ("S", plan.signal_offsets[(src, src_port)] + e))
    states = [f"{vname(p.name)}.{st}" for p in parts.values() for st in p.code.state_names]
    u_names = [n for sig in inputs for n in scalar_names(sig)]
    depends = _input_dependencies(flat, parts, u_of, u_names)
    outputs, y_index = _outputs(diagram, flat, plan, parts, subsystem, vname,
                                lambda leaf, port: tuple(states) + tuple(sorted(depends(leaf, port))))
    order = [parts[e.name] for e in plan.order if e.name in chosen_set]
    source = _c_source(diagram, list(parts.values()), order, plan.S.size, rp, ip, y_index, n_sampled)
    jacobian = exact(list(parts.values()), plan.S.size, x, len(u_names))
    if jacobian:
        source += "\n".join(jacobian_source(list(parts.values()), order, x, len(u_names), y_index, _call,
                                             _gather, _id))

    sources = {}
    for part in parts.values():
        for fname, text in part.code.sources:
            if sources.setdefault(fname, text) != text:
                raise ExportError(f"block '{part.name}': C file {fname} differs from another block's")
    sources[MODEL_FILE] = source
    settings = diagram.settings
    return CModel(
        name=name,
        description=f"{diagram.name}: " + ", ".join(vname(p) for p in parts) + " (exported by cosim)",
        c_sources=list(sources.items()),
        inputs=inputs, outputs=outputs,
        real_parameters=[RealParameter(f"{vname(p.name)}.{r.name}", r.values, r.unit, r.description, r.tunable)
                         for p in parts.values() for r in p.code.real_parameters],
        integer_parameters=[IntegerParameter(f"{vname(p.name)}.{q.name}", q.value, q.description, q.allowed)
                            for p in parts.values() for q in p.code.integer_parameters],
        states=states,
        n_event_indicators=z,
        modes=[f"{vname(p.name)}.{m}" for p in parts.values() for m in p.code.modes],
        discrete_states=[n for p in parts.values() for n in _discrete_names(p, vname(p.name))],
        time_events=True,
        jacobian=jacobian,
        default_experiment=DefaultExperiment(0.0, settings.t_end, settings.output_interval or 1e-3,
                                             min(settings.rtol, 1e-6)),
    )


def _discrete_names(part, name):
    names = [f"{name}.d[{i + 1}]" for i in range(part.code.n_discrete)]
    if part.sampled >= 0:
        names += [f"{name}.held[{i + 1}]" for i in range(part.ny)] + [f"{name}.samples"]
    return names


def _unit(port):
    return port.unit or "1"


def _inputs(diagram, flat, plan, parts, subsystem, vname):
    """FMU input signals and {(leaf, port, element): index in u}."""
    signals, u_of = [], {}
    if subsystem:
        sub = diagram.blocks[subsystem]
        for port in sub.inputs:
            for target in sub.diagram.inports[port.name]:
                for leaf, leaf_port, elems in _resolve_targets(sub.diagram, subsystem + "/", target, ""):
                    for k, e in enumerate(elems):
                        u_of[(leaf, leaf_port, e)] = _offset(signals) + k
            signals.append(Signal(port.name, port.size, _unit(port), port.doc or f"input {port.name}"))
        return signals, u_of
    for part in parts.values():
        for port in part.block.inputs:
            outside = [i for i in range(port.size) if flat.wires[(part.name, port.name, i)][0] not in parts]
            if len(outside) == port.size:
                for i in outside:
                    u_of[(part.name, port.name, i)] = _offset(signals) + i
                signals.append(Signal(f"{vname(part.name)}.{port.name}", port.size, _unit(port), port.doc))
            else:
                for i in outside:
                    u_of[(part.name, port.name, i)] = _offset(signals)
                    signals.append(Signal(f"{vname(part.name)}.{port.name}[{i + 1}]", 1, _unit(port), port.doc))
    return signals, u_of


def _offset(signals):
    return sum(s.size for s in signals)


def _input_dependencies(flat, parts, u_of, u_names):
    """depends(leaf, output port): the FMU input scalars the output depends on directly, through
    the feedthrough of the chosen blocks (an FMU importer orders its loops by them)."""
    memo = {}

    def depends(leaf, port_name):         # depth-first without recursion: chains of any length
        stack, visiting = [(leaf, port_name)], set()
        while stack:
            node = stack[-1]
            if node in memo:
                stack.pop()
                continue
            visiting.add(node)
            block, found, missing = parts[node[0]].block, set(), []
            feedthrough = block.output_port(node[1]).feedthrough
            for port in block.inputs:
                for i in range(port.size if port.name in feedthrough else 0):
                    key = (node[0], port.name, i)
                    if key in u_of:
                        found.add(u_names[u_of[key]])
                        continue
                    source = tuple(flat.wires[key][:2])
                    if source in memo:
                        found |= memo[source]
                    elif source not in visiting:      # (a loop is refused by the plan)
                        missing.append(source)
            if missing:
                stack += missing
                continue
            memo[node] = found
            stack.pop()
        return memo[(leaf, port_name)]
    return depends


def _outputs(diagram, flat, plan, parts, subsystem, vname, depends_on):
    """FMU output signals (with the states and inputs they depend on) and the index in S of
    each of their scalars."""
    signals, index = [], []
    if subsystem:
        sub = diagram.blocks[subsystem]
        for port in sub.outputs:
            leaf, leaf_port, elems = _resolve_source(sub.diagram, subsystem + "/", sub.diagram.outports[port.name], "")
            signals.append(Signal(port.name, port.size, _unit(port), port.doc or f"output {port.name}",
                                  depends_on=depends_on(leaf, leaf_port)))
            index += [plan.signal_offsets[(leaf, leaf_port)] + e for e in elems]
        return signals, index
    wanted = {(b, p) for (dst, _, _), (b, p, _) in flat.wires.items() if dst not in parts and b in parts}
    wanted |= {(entry[0], entry[1]) for entry in flat.logged if entry[0] in parts}
    if not wanted:
        wanted = {(n, o.name) for n, part in parts.items() for o in part.block.outputs}
    for name, part in parts.items():
        for port in part.block.outputs:
            if (name, port.name) in wanted:
                signals.append(Signal(f"{vname(name)}.{port.name}", port.size, _unit(port), port.doc,
                                      depends_on=depends_on(name, port.name)))
                index += [plan.signal_offsets[(name, port.name)] + i for i in range(port.size)]
    return signals, index


# ---------------------------------------------------------------- C

def _call(part, fn, tail, writable=False):
    """A call of the part's fragment function `fn` with its inputs in ub and `tail` args."""
    c = part.code
    ip = "ib" if c.modes else f"ip + {part.ip}"
    x, dd = f"x + {part.x}", f"{'dw' if writable else 'd'} + {part.d}"
    return f"{c.prefix}_{fn}(N_{_id(part)}, rp + {part.rp}, {ip}, t, {x}, {dd}, ub{tail});"


def _id(part):
    return mangle(part.name)


def _gather(part):
    lines = [f"    inputs_{_id(part)}(S, u, ub);"]
    if part.code.modes:
        lines.append(f"    block_ip(ib, ip, {part.ip}, {part.n_ip}, {part.mode}, {len(part.code.modes)});")
    return lines


def _c_source(diagram, parts, order, ns, nrp, nip, y_index, n_sampled):
    max_u = max([len(p.inputs) for p in parts] + [1])
    max_i = max([p.n_ip + len(p.code.modes) for p in parts] + [1])
    max_x = max([p.block.n_states for p in parts] + [p.nd for p in parts] + [1])
    protos = {}
    args = {"outputs": "BLOCK_ARGS, double *y", "derivatives": "BLOCK_ARGS, double *dx",
            "zero_crossings": "BLOCK_ARGS, double *z", "event": "BLOCK_EVENT_ARGS",
            "update": "const int *n, const double *p, const int *ip, double t, const double *x, double *d, "
                      "const double *u",
            "initial": "const int *n, const double *p, const int *ip, double *x0, double *d0",
            "next_event": "const int *n, const double *p, const int *ip, double t",
            "jacobian": "BLOCK_ARGS, double *A"}
    result = {"event": "int", "next_event": "double"}
    for p in parts:
        for fn in p.code.functions:
            protos[f"{p.code.prefix}_{fn}"] = f"{result.get(fn, 'void')} {p.code.prefix}_{fn}({args[fn]});"
    L = [f"/* Generated by cosim.fmi.compose from {c_comment(diagram.source or diagram.name)}: do not edit.",
         "   Blocks in evaluation order: " + c_comment(", ".join(p.name for p in order)) + ". */",
         "#include <math.h>", "#include <string.h>", "", '#include "block.h"', '#include "model.h"', "",
         *sorted(protos.values()), "",
         f"#define NS {max(ns, 1)}", f"#define NRP_ALL {nrp}", f"#define NIP_ALL {nip}",
         f"#define NSAMPLED {n_sampled}", f"#define MAX_U {max_u}", f"#define MAX_I {max_i}",
         f"#define MAX_X {max_x}", ""]
    for p in parts:
        dims = ", ".join(map(str, p.code.dims)) or "0"
        L.append(f"static const int N_{_id(p)}[] = {{{dims}}};  "
                 f"/* {c_comment(f'{p.name} ({p.block.type_name()})')} */")
    L += ["", "/* a block's integer parameters, then its modes (after all parameters in ip) */",
          "static void block_ip(int *ib, const int *ip, int at, int n_int, int mode_at, int n_modes) {",
          "    for (int k = 0; k < n_int; k++) ib[k] = ip[at + k];",
          "    for (int k = 0; k < n_modes; k++) ib[n_int + k] = ip[NIP_ALL + mode_at + k];", "}", ""]
    for p in parts:
        body = [f"    ub[{k}] = {'S' if kind == 'S' else 'u'}[{i}];" for k, (kind, i) in enumerate(p.inputs)]
        L += [f"static void inputs_{_id(p)}(const double *S, const double *u, double *ub) {{",
              "    (void)S; (void)u; (void)ub;", *body, "}", ""]
    # evaluate: every output into S; a sampled block computes at its hits (due) and is held otherwise
    L += ["/* All outputs into S in evaluation order; due[k]: sampled block k has a hit now. */",
          "static void evaluate(double t, const double *x, const double *u, const double *rp, const int *ip,",
          "                     double *S, const int *due) {",
          "    double ub[MAX_U];", "    int ib[MAX_I];", "    const double *d = rp + NRP_ALL;",
          "    (void)ib; (void)due; (void)d;"]
    for p in order:
        held = p.d + p.code.n_discrete
        L.append(f"    /* {c_comment(p.name)} */")
        if p.sampled >= 0:
            L.append(f"    if (due && due[{p.sampled}]) {{")
            L += ["    " + line for line in _gather(p)]
            L.append("        " + _call(p, "outputs", f", S + {p.out}"))
            L.append(f"    }} else {{\n        memcpy(S + {p.out}, d + {held}, sizeof(double) * {p.ny});\n    }}")
        else:
            L += _gather(p)
            L.append("    " + _call(p, "outputs", f", S + {p.out}"))
    L += ["}", ""]

    L += ["void model_initial_state(const double *rp, const int *ip, double *x0) {",
          "    int ib[MAX_I];", "    double scratch[MAX_X];", "    (void)ib; (void)scratch; (void)rp; (void)ip; (void)x0;"]
    for p in parts:
        n = p.block.n_states
        if "initial" in p.code.functions:
            if p.code.modes:
                L.append(f"    block_ip(ib, ip, {p.ip}, {p.n_ip}, {p.mode}, {len(p.code.modes)});")
            ipa = "ib" if p.code.modes else f"ip + {p.ip}"
            L.append(f"    {p.code.prefix}_initial(N_{_id(p)}, rp + {p.rp}, {ipa}, "
                     f"{'x0 + ' + str(p.x) if n else 'scratch'}, scratch);")
        elif n:
            L.append(f"    for (int i = 0; i < {n}; i++) x0[{p.x} + i] = 0.0;")
    L += ["}", ""]

    L += ["void model_outputs(double t, const double *x, const double *u, const double *rp, const int *ip, double *y) {",
          "    double S[NS];", "    memset(S, 0, sizeof S);", "    evaluate(t, x, u, rp, ip, S, NULL);",
          *[f"    y[{k}] = S[{i}];" for k, i in enumerate(y_index)], "    (void)y;", "}", ""]
    L += ["void model_derivatives(double t, const double *x, const double *u, const double *rp, const int *ip, double *dx) {",
          "    double S[NS], ub[MAX_U];", "    int ib[MAX_I];", "    const double *d = rp + NRP_ALL;",
          "    (void)ib; (void)d; (void)ub; (void)dx;",
          "    memset(S, 0, sizeof S);", "    evaluate(t, x, u, rp, ip, S, NULL);"]
    for p in parts:
        if p.block.n_states:
            L += _gather(p) + ["    " + _call(p, "derivatives", f", dx + {p.x}")]
    L += ["}", ""]
    L += ["void model_event_indicators(double t, const double *x, const double *u, const double *rp, const int *ip, double *z) {",
          "    double S[NS], ub[MAX_U];", "    int ib[MAX_I];", "    const double *d = rp + NRP_ALL;",
          "    (void)ib; (void)d; (void)ub; (void)z;",
          "    memset(S, 0, sizeof S);", "    evaluate(t, x, u, rp, ip, S, NULL);"]
    for p in parts:
        if p.code.n_zero_crossings:
            L += _gather(p) + ["    " + _call(p, "zero_crossings", f", z + {p.z}")]
    L += ["}", ""]
    L += ["int model_event(double t, double *x, const double *u, const double *rp, int *ip) {",
          "    double S[NS], ub[MAX_U];", "    int ib[MAX_I], changed = 0;",
          "    double *dw = (double *)rp + NRP_ALL;  /* the discrete states follow the parameters */",
          "    (void)ib; (void)dw; (void)ub;",
          "    memset(S, 0, sizeof S);", "    evaluate(t, x, u, rp, ip, S, NULL);"]
    for p in parts:
        if "event" in p.code.functions:
            L += _gather(p)
            L.append(f"    changed |= {_call(p, 'event', '', writable=True)[:-1]};")
            if p.code.modes:
                L.append(f"    for (int k = 0; k < {len(p.code.modes)}; k++) ip[NIP_ALL + {p.mode} + k] = ib[{p.n_ip} + k];")
    L += ["    return changed;", "}", ""]

    # time events: start values, sample hits, the next event time
    L += ["double model_time_event(double t, int initial, double *x, const double *u, double *rp, int *ip) {",
          "    double S[NS], ub[MAX_U], scratch[MAX_X];", "    int ib[MAX_I], due[NSAMPLED + 1], any = 0;",
          "    double *d = rp + NRP_ALL, next = INFINITY;",
          "    (void)ib; (void)ub; (void)scratch; (void)x; (void)u; (void)due; (void)any; (void)d;",
          "    if (initial) {",
          f"        for (int k = 0; k < {sum(p.nd for p in parts)}; k++) d[k] = 0.0;"]
    for p in parts:
        if "initial" in p.code.functions and p.code.n_discrete:
            ipa = "ib" if p.code.modes else f"ip + {p.ip}"
            if p.code.modes:
                L.append(f"        block_ip(ib, ip, {p.ip}, {p.n_ip}, {p.mode}, {len(p.code.modes)});")
            L.append(f"        {p.code.prefix}_initial(N_{_id(p)}, rp + {p.rp}, {ipa}, scratch, d + {p.d});")
    L.append("    }")
    sampled = [p for p in parts if p.sampled >= 0]
    for p in sampled:
        period, offset = _param_index(p, "period"), _param_index(p, "offset")
        count = p.d + p.code.n_discrete + p.ny
        L += [f"    due[{p.sampled}] = rp[{offset}] + d[{count}] * rp[{period}] <= t + 1e-12 * fmax(1.0, fabs(t));",
              f"    any |= due[{p.sampled}];"]
    if sampled:
        L += ["    if (any) {", "        memset(S, 0, sizeof S);", "        evaluate(t, x, u, rp, ip, S, due);"]
        for p in sampled:
            held = p.d + p.code.n_discrete
            L.append(f"        if (due[{p.sampled}]) memcpy(d + {held}, S + {p.out}, sizeof(double) * {p.ny});")
        for p in sampled:
            if "update" in p.code.functions:
                L.append(f"        if (due[{p.sampled}]) {{")
                L += ["        " + line for line in _gather(p)]
                ipa = "ib" if p.code.modes else f"ip + {p.ip}"
                L.append(f"            {p.code.prefix}_update(N_{_id(p)}, rp + {p.rp}, {ipa}, t, x + {p.x}, "
                         f"d + {p.d}, ub);")
                L.append("        }")
        for p in sampled:
            L.append(f"        if (due[{p.sampled}]) d[{p.d + p.code.n_discrete + p.ny}] += 1.0;")
        L.append("    }")
    for p in sampled:
        period, offset = _param_index(p, "period"), _param_index(p, "offset")
        L.append(f"    next = fmin(next, rp[{offset}] + d[{p.d + p.code.n_discrete + p.ny}] * rp[{period}]);")
    for p in parts:
        if "next_event" in p.code.functions:
            ipa = f"ip + {p.ip}"
            L.append(f"    next = fmin(next, {p.code.prefix}_next_event(N_{_id(p)}, rp + {p.rp}, {ipa}, t));")
    L += ["    return next;", "}", ""]
    return "\n".join(L)


def _param_index(part, key):
    """Index in the global rp of the part's scalar real parameter `key`."""
    at = part.rp
    for r in part.code.real_parameters:
        if r.name == key:
            return at
        at += r.size
    raise ExportError(f"block '{part.name}': no parameter {key}")


