"""Numba helpers that every generated plan shares (compiled once, not per plan): the chain
rule of the fused Jacobian, block by block."""
from numba import njit


@njit(cache=True)
def chain(A, r0, r1, nx, xoff, DU, out):
    """out += A[r0:r1, nx:] @ DU (inputs through the drivers), plus A[r0:r1, :nx] in the
    block's own state columns xoff.."""
    for i in range(r1 - r0):
        for k in range(DU.shape[0]):
            a = A[r0 + i, nx + k]
            if a != 0.0:
                for c in range(DU.shape[1]):
                    out[i, c] += a * DU[k, c]
        for k in range(nx):
            out[i, xoff + k] += A[r0 + i, k]


@njit(cache=True)
def put(J, r0, c0, F, banded, mu):
    """J[r0 + i, c0 + c] = F[i, c], or at [r0 + i - c0 - c + mu, c0 + c] in band storage."""
    for i in range(F.shape[0]):
        for c in range(F.shape[1]):
            if banded:
                J[r0 + i - c0 - c + mu, c0 + c] = F[i, c]
            else:
                J[r0 + i, c0 + c] = F[i, c]
