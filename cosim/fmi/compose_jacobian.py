"""The composed model's exact partials (`model_jacobian` of cosim/fmi/cmodel.py), chained from
its blocks' C Jacobians (`<prefix>_jacobian`, blocks/c/block.h) in the engine's evaluation
order, as the fused program chains the blocks' numba Jacobian kernels.

Every signal of the model's buffer S gets its row of partials dS/d[x, u]; a block's output
rows are its partials with respect to its own states plus, through the wiring, those of its
inputs (another block's outputs, earlier in the order, or the FMU's inputs). The state
derivatives' rows follow once all signals have theirs. A sampled block's outputs are held
between its hits: zero partials. A block with neither inputs nor states (a source) has zero
partials and needs no Jacobian.
"""
from __future__ import annotations

MAX_ENTRIES = 1 << 15        # doubles of dS (NS x (NX + NU)) and the blocks' partials, on the stack:
#                              larger models take differences


def needs_jacobian(part) -> bool:
    """Does the part's partials need its C Jacobian (else they are zero)?"""
    continuous_outputs = part.ny > 0 and part.sampled < 0
    return part.block.n_states > 0 or (continuous_outputs and len(part.inputs) > 0)


def _size(part) -> int:
    """Entries of the part's partials: (ny + nx) x (nx + nu)."""
    return (part.ny + part.block.n_states) * (part.block.n_states + len(part.inputs))


def exact(parts, ns, nx, nu) -> bool:
    """Can the composed model give exact partials: every block that needs one has a Jacobian
    (and they fit MAX_ENTRIES)?"""
    used = [p for p in parts if needs_jacobian(p)]
    return (all("jacobian" in p.code.functions for p in used)
            and max(ns, 1) * (nx + nu) + sum(map(_size, used)) <= MAX_ENTRIES)


def jacobian_source(parts, order, nx, nu, y_index, call, gather, ident) -> list[str]:
    """C lines of model_jacobian (call, gather, ident: compose's helpers for a part's call of
    a fragment function, its input gathering and its C name)."""
    used = [p for p in order if needs_jacobian(p)]
    at, total = {}, 0
    for p in used:
        at[p.name], total = total, total + _size(p)
    L = [f"#define NC ({nx} + {nu})",
         "/* rows r0 .. r0 + nr of a block's partials A (nxb + nub columns) chained into out (NC",
         "   columns, added to): its states at column xat, its inputs through in[] (>= 0: a signal",
         "   of S with its row in dS; < 0: the FMU input -1 - in) */",
         "static void chain(const double *A, int r0, int nr, int nxb, int nub, int xat, const int *in,",
         "                  const double *dS, double *out) {",
         "    for (int r = 0; r < nr; r++) {",
         "        const double *a = A + (r0 + r) * (nxb + nub);",
         "        double *o = out + r * NC;",
         "        for (int k = 0; k < nxb; k++) o[xat + k] += a[k];",
         "        for (int i = 0; i < nub; i++) {",
         "            double c = a[nxb + i];",
         "            if (c == 0.0) continue;",
         f"            if (in[i] < 0) {{ o[{nx} - 1 - in[i]] += c; continue; }}",
         "            const double *s = dS + in[i] * NC;",
         "            for (int k = 0; k < NC; k++) o[k] += c * s[k];",
         "        }",
         "    }",
         "}", ""]
    for p in used:
        wires = [i if kind == "S" else -1 - i for kind, i in p.inputs] or [0]
        L.append(f"static const int IN_{ident(p)}[] = {{{', '.join(map(str, wires))}}};")
    L += ["", "void model_jacobian(double t, const double *x, const double *u, const double *rp, const int *ip,",
          "                    double *J) {",
          "    double S[NS], dS[NS * NC], ub[MAX_U], A[" + str(max(total, 1)) + "];",
          "    int ib[MAX_I];", "    const double *d = rp + NRP_ALL;",
          "    (void)ib; (void)d; (void)ub; (void)J;",
          "    memset(S, 0, sizeof S);", "    memset(dS, 0, sizeof dS);", "    memset(A, 0, sizeof A);",
          "    evaluate(t, x, u, rp, ip, S, NULL);"]
    for p in used:
        L.append(f"    /* {ident(p)} */")
        L += gather(p) + ["    " + call(p, "jacobian", f", A + {at[p.name]}")]
        if p.ny and p.sampled < 0:
            L.append(f"    chain(A + {at[p.name]}, 0, {p.ny}, {p.block.n_states}, {len(p.inputs)}, {p.x}, "
                     f"IN_{ident(p)}, dS, dS + {p.out} * NC);")
    for p in used:
        if p.block.n_states:
            L.append(f"    chain(A + {at[p.name]}, {p.ny}, {p.block.n_states}, {p.block.n_states}, {len(p.inputs)}, "
                     f"{p.x}, IN_{ident(p)}, dS, J + ({len(y_index)} + {p.x}) * NC);")
    L += [f"    memcpy(J + {k} * NC, dS + {i} * NC, sizeof(double) * NC);" for k, i in enumerate(y_index)]
    L += ["}", ""]
    return L
