"""The fallback when the hard barrier rows (61d) cannot be met inside the actuator box.

With hard rate limits (61f) the row L_gh Delta_u >= lower can be infeasible inside the box
(seen in braking cases). Then no QP solution exists and the applied change is the one that
maximises the worst barrier residual min_j (L_gh_j Delta_u - lower_j) over the box: the
command that pushes the worst-case h_dot as far up as the actuators allow.

One row: the closed form Delta_u_k = hi_k if a_k > 0, lo_k if a_k < 0, clip(0) if a_k = 0.
Several rows: rows that cannot be the worst anywhere in the box are dropped first (exact,
:func:`prune_rows`; a far obstacle's row has a large slack). If more than one remains, the
linear program

    maximise t  s.t.  a_j Delta_u - t >= lower_j (j kept),  lo <= Delta_u <= hi

is solved exactly by :func:`max_effort_into`, compiled, so the shield's fused loop
(:mod:`safety_filter.repeat`) applies it without leaving numba. Its feasible set in
(Delta_u, t) is a pointed polyhedron (the box bounds Delta_u, every row bounds t), so the
optimum is at a vertex: 5 linearly independent active constraints, some rows S (|S| >= 1)
and 5 - |S| coordinates at a bound. The kernel enumerates every such choice (rows S,
coordinates F = the |S| - 1 free ones, a bound for each other coordinate), solves the
|S| x |S| system of the rows in S for (Delta_u_F, t) and keeps the feasible candidate with
the largest t (the first in enumeration order among equal ones: where the optimum is not
unique, e.g. a coordinate no kept row depends on, that coordinate sits at its lower bound,
while the one-row closed form holds it). That is 168 small solves for three rows; with more
than ``MAX_LP_ROWS`` kept rows (combinatorially many vertices) :func:`max_effort` uses HiGHS
through scipy instead, and the compiled callers hand the sample back to Python for it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["MAX_LP_ROWS", "max_effort", "max_effort_into", "prune_rows"]

#: Most rows the compiled vertex enumeration takes (about 3,000 candidates at 8 rows).
MAX_LP_ROWS = 8


@njit(cache=True)
def prune_rows(
    rows: np.ndarray, lower: np.ndarray, lo: np.ndarray, hi: np.ndarray, keep: np.ndarray
) -> int:
    """The rows that can be the worst one somewhere in the box, written into ``keep`` (their
    indices, ascending); returns how many. Row j's residual r_j = rows_j Delta_u - lower_j
    lies in [m_j, M_j] over the box; the optimum t* of the max-min is at most min_i M_i, so a
    row with m_j >= min_i M_i never binds and is dropped. The row attaining min_i M_i (the
    first of equal ones) is kept: it binds unless it is constant, and then any Delta_u is
    optimal for it."""
    n_rows = rows.shape[0]
    M = np.empty(n_rows)
    m = np.empty(n_rows)
    i_min = 0
    for j in range(n_rows):
        top = -lower[j]
        bottom = -lower[j]
        for i in range(4):
            a = rows[j, i]
            if a > 0.0:
                top += a * hi[i]
                bottom += a * lo[i]
            else:
                top += a * lo[i]
                bottom += a * hi[i]
        M[j], m[j] = top, bottom
        if top < M[i_min]:
            i_min = j
    n = 0
    for j in range(n_rows):
        if m[j] < M[i_min] or j == i_min:
            keep[n] = j
            n += 1
    return n


@njit(cache=True)
def _one_row(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, du: np.ndarray) -> None:
    """The closed-form maximiser of the row a (4,) over the box, into du."""
    for i in range(4):
        if a[i] > 0.0:
            du[i] = hi[i]
        elif a[i] < 0.0:
            du[i] = lo[i]
        else:
            du[i] = min(max(0.0, lo[i]), hi[i])


@njit(cache=True)
def _solve_vertex(S: np.ndarray, n: int) -> bool:
    """Gaussian elimination with partial pivoting of the n x (n + 1) augmented system S in
    place (the solution in S[:, n]); False when it is (numerically) singular."""
    for col in range(n):
        p = col
        for r in range(col + 1, n):
            if abs(S[r, col]) > abs(S[p, col]):
                p = r
        scale = 0.0
        for r in range(n):
            scale = max(scale, abs(S[r, col]))
        if abs(S[p, col]) <= 1e-12 * scale or scale == 0.0:
            return False
        if p != col:
            for c in range(n + 1):
                S[p, c], S[col, c] = S[col, c], S[p, c]
        for r in range(col + 1, n):
            g = S[r, col] / S[col, col]
            for c in range(col, n + 1):
                S[r, c] -= g * S[col, c]
    for r in range(n - 1, -1, -1):
        x = S[r, n]
        for c in range(r + 1, n):
            x -= S[r, c] * S[c, n]
        S[r, n] = x / S[r, r]
    return True


@njit(cache=True)
def _best_vertex(rows, lower, lo, hi, keep, k, du) -> bool:
    """The LP of the module docstring over the k kept rows by vertex enumeration; writes the
    best vertex's Delta_u into du. False if no candidate passed (round-off only)."""
    best_t = -math.inf
    x = np.empty(4)
    S = np.empty((5, 6))
    free = np.empty(4, dtype=np.int64)
    # tolerances in the problem's own units
    tol_x = np.empty(4)
    for i in range(4):
        tol_x[i] = 1e-9 * (hi[i] - lo[i])
    tol_r = np.empty(k)
    for jj in range(k):
        j = keep[jj]
        mag = abs(lower[j])
        for i in range(4):
            mag += abs(rows[j, i]) * max(abs(lo[i]), abs(hi[i]))
        tol_r[jj] = 1e-9 * mag + 1e-300
    for rset in range(1, 1 << k):
        s = 0
        for jj in range(k):
            s += (rset >> jj) & 1
        if s > 5:
            continue
        for fset in range(16):
            nf = (fset & 1) + ((fset >> 1) & 1) + ((fset >> 2) & 1) + ((fset >> 3) & 1)
            if nf != s - 1:
                continue
            ok = True
            c = 0
            for i in range(4):
                if (fset >> i) & 1:
                    if hi[i] <= lo[i]:
                        ok = False  # a zero-width coordinate is always at its bound
                    free[c] = i
                    c += 1
            if not ok:
                continue
            for bset in range(1 << (4 - nf)):
                b = 0
                for i in range(4):
                    if not (fset >> i) & 1:
                        x[i] = hi[i] if (bset >> b) & 1 else lo[i]
                        b += 1
                # rows in rset: a_F x_F - t = lower - a_B x_B
                r = 0
                for jj in range(k):
                    if (rset >> jj) & 1:
                        j = keep[jj]
                        rhs = lower[j]
                        for i in range(4):
                            if not (fset >> i) & 1:
                                rhs -= rows[j, i] * x[i]
                        for c in range(nf):
                            S[r, c] = rows[j, free[c]]
                        S[r, nf] = -1.0
                        S[r, s] = rhs
                        r += 1
                if not _solve_vertex(S, s):
                    continue
                t = S[nf, s]
                if not t > best_t:
                    continue
                for c in range(nf):
                    i = free[c]
                    v = S[c, s]
                    if v < lo[i] - tol_x[i] or v > hi[i] + tol_x[i]:
                        ok = False
                        break
                    x[i] = min(max(v, lo[i]), hi[i])
                if not ok:
                    ok = True
                    continue
                for jj in range(k):
                    j = keep[jj]
                    res = -lower[j]
                    for i in range(4):
                        res += rows[j, i] * x[i]
                    if res < t - tol_r[jj]:
                        ok = False
                        break
                if not ok:
                    ok = True
                    continue
                best_t = t
                for i in range(4):
                    du[i] = x[i]
    return best_t > -math.inf


@njit(cache=True)
def max_effort_into(
    rows: np.ndarray, lower: np.ndarray, lo: np.ndarray, hi: np.ndarray, du: np.ndarray
) -> int:
    """argmax over lo <= Delta_u <= hi of min_j (rows_j Delta_u - lower_j) into du (4,).

    ``rows`` is (n_rows, >= 4) (columns beyond 4 are ignored), n_rows >= 1. Returns the
    number of rows left after :func:`prune_rows`, or -1 (du untouched) when more than
    ``MAX_LP_ROWS`` are left: the caller solves that linear program otherwise.
    """
    n_rows = rows.shape[0]
    if n_rows == 1:
        _one_row(rows[0], lo, hi, du)
        return 1
    keep = np.empty(n_rows, dtype=np.int64)
    k = prune_rows(rows, lower, lo, hi, keep)
    if k == 1:
        _one_row(rows[keep[0]], lo, hi, du)
        return 1
    if k > MAX_LP_ROWS:
        return -1
    if not _best_vertex(rows, lower, lo, hi, keep, k, du):
        # round-off rejected every vertex: the closed form of the worst row at the hold
        worst, w_val = 0, math.inf
        for jj in range(k):
            j = keep[jj]
            res = -lower[j]
            for i in range(4):
                res += rows[j, i] * min(max(0.0, lo[i]), hi[i])
            if res < w_val:
                worst, w_val = j, res
        _one_row(rows[worst], lo, hi, du)
    return k


def max_effort(rows: np.ndarray, lower: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """argmax over lo <= Delta_u <= hi of min_j (rows_j Delta_u - lower_j), (4,).

    :func:`max_effort_into`; with more than ``MAX_LP_ROWS`` rows left after pruning, the
    linear program by HiGHS (scipy) over the kept rows.
    """
    rows = np.ascontiguousarray(np.atleast_2d(rows), dtype=np.float64)
    lower = np.ascontiguousarray(np.atleast_1d(lower), dtype=np.float64)
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    du = np.empty(4)
    if max_effort_into(rows, lower, lo, hi, du) > 0:
        return du
    from scipy.optimize import linprog  # only for more than MAX_LP_ROWS binding rows

    keep = np.empty(rows.shape[0], dtype=np.int64)
    keep = keep[: prune_rows(rows, lower, lo, hi, keep)]
    rows, lower = rows[keep, :4], lower[keep]
    c = np.zeros(5)
    c[-1] = -1.0  # maximise t
    A_ub = np.hstack([-rows, np.ones((rows.shape[0], 1))])  # t - a_j x <= -lower_j
    bounds = [(float(lo[i]), float(hi[i])) for i in range(4)] + [(None, None)]
    res = linprog(c, A_ub=A_ub, b_ub=-lower, bounds=bounds, method="highs")
    if res.status == 0:
        return np.clip(res.x[:4], lo, hi)
    worst = int(np.argmin(rows @ np.clip(0.0, lo, hi) - lower))
    _one_row(rows[worst], lo, hi, du)
    return du
