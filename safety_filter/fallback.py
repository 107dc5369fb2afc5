"""The fallback when the hard barrier rows (61d) cannot be met inside the actuator box.

With hard rate limits (61f) the row L_gh Delta_u >= lower can be infeasible inside the box
(seen in braking cases). Then no QP solution exists and the applied change is the one that
maximises the worst barrier residual min_j (L_gh_j Delta_u - lower_j) over the box: the
command that pushes the worst-case h_dot as far up as the actuators allow.

One row: the closed form Delta_u_k = hi_k if a_k > 0, lo_k if a_k < 0, clip(0) if a_k = 0.
Several rows: rows that cannot be the worst anywhere in the box are dropped first (exact,
:func:`_prune`; a far obstacle's row has a large slack), and if more than one remains, the
linear program max t s.t. a_j Delta_u - t >= lower_j, lo <= Delta_u <= hi (HiGHS through
scipy; only on this rare path).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

__all__ = ["max_effort"]


def _prune(
    rows: np.ndarray, lower: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The rows that can be the worst one somewhere in the box. Row j's residual
    r_j = rows_j Delta_u - lower_j lies in [m_j, M_j] over the box; the optimum t* of the
    max-min is at most min_i M_i, so a row with m_j >= min_i M_i never binds and is dropped.
    The row attaining min_i M_i is kept (it binds unless it is constant, and then any
    Delta_u is optimal for it)."""
    pos, neg = np.maximum(rows, 0.0), np.minimum(rows, 0.0)
    M = pos @ hi + neg @ lo - lower
    m = pos @ lo + neg @ hi - lower
    keep = m < M.min()
    keep[int(np.argmin(M))] = True
    return rows[keep], lower[keep]


def max_effort(rows: np.ndarray, lower: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """argmax over lo <= Delta_u <= hi of min_j (rows_j Delta_u - lower_j), (4,)."""
    rows = np.atleast_2d(rows)
    lower = np.atleast_1d(lower)
    if rows.shape[0] > 1:
        rows, lower = _prune(rows, lower, lo, hi)
    if rows.shape[0] == 1:
        a = rows[0]
        return np.where(a > 0.0, hi, np.where(a < 0.0, lo, np.clip(0.0, lo, hi)))
    n = rows.shape[1]
    c = np.zeros(n + 1)
    c[-1] = -1.0  # maximise t
    A_ub = np.hstack([-rows, np.ones((rows.shape[0], 1))])  # t - a_j x <= -lower_j
    bounds = [(float(lo[i]), float(hi[i])) for i in range(n)] + [(None, None)]
    res = linprog(c, A_ub=A_ub, b_ub=-lower, bounds=bounds, method="highs")
    if res.status == 0:
        return np.clip(res.x[:n], lo, hi)
    worst = int(np.argmin(rows @ np.clip(0.0, lo, hi) - lower))
    return max_effort(rows[worst : worst + 1], lower[worst : worst + 1], lo, hi)
