"""Small dense linear algebra and array helpers, written as loops numba inlines.

The step loop is compiled without numba's reference counting, so nothing here allocates
or slices; the systems are small (up to the body's 5 DOFs, or two rows per foot).
"""

from __future__ import annotations

import math

import numba as nb

from .layout import FASTMATH


@nb.njit(cache=True, inline="always")
def greater(a, b):
    """``max(a, b)`` for floats, inlined (numba compiles the builtin to a function call)."""
    return a if a > b else b


@nb.njit(cache=True, inline="always")
def lesser(a, b):
    """``min(a, b)`` for floats, inlined."""
    return a if a < b else b


@nb.njit(cache=True, inline="always")
def copy_vector(src, dst):
    """``dst[:] = src`` as a loop (a slice assignment needs numba's reference counting)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@nb.njit(cache=True, inline="always")
def copy_rows(src, dst):
    """``dst[:, :] = src`` as a loop, for the same reason as :func:`copy_vector`."""
    for i in range(src.shape[0]):
        for k in range(src.shape[1]):
            dst[i, k] = src[i, k]


@nb.njit(cache=True, fastmath=FASTMATH)
def solve_small(a, b, out):
    """Solve ``a out = b`` in place for a small symmetric positive definite ``a`` (Cholesky)."""
    n = a.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = math.sqrt(s) if i == j else s / a[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * out[k]
        out[i] = s / a[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= a[k, i] * out[k]
        out[i] = s / a[i, i]


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def lu_factor(a, m, piv):
    """LU factorization with partial pivoting of ``a[:m, :m]`` in place; False if singular."""
    for col in range(m):
        p = col
        best = abs(a[col, col])
        for r in range(col + 1, m):
            if abs(a[r, col]) > best:
                best = abs(a[r, col])
                p = r
        if not best > 0.0:
            return False
        piv[col] = p
        if p != col:
            for c in range(m):
                a[col, c], a[p, c] = a[p, c], a[col, c]
        inv = 1.0 / a[col, col]
        for r in range(col + 1, m):
            f = a[r, col] * inv
            a[r, col] = f
            for c in range(col + 1, m):
                a[r, c] -= f * a[col, c]
    return True


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")
def lu_solve(a, m, piv, b):
    """Solve ``a x = b`` in place from :func:`lu_factor`'s factors."""
    for i in range(m):
        p = piv[i]
        if p != i:
            b[i], b[p] = b[p], b[i]
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * b[k]
        b[i] = s
    for i in range(m - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, m):
            s -= a[i, k] * b[k]
        b[i] = s / a[i, i]
