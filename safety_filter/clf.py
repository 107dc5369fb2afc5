"""Integral exponentially stabilising CLFs (43)-(55) for position (i = 1) and heading (i = 2).

xi_i = (z_i, y_i, y_i_dot) with z_i_dot = y_i; xi_i_dot = F_i xi_i + G_i (A_i Delta_u + b_i)
(44), (46)-(47); V_i = xi_i^T P_i xi_i (48) with P_i the stabilising solution of the CARE
(49) with R = I, and gamma_i = lambda_min(Q_i) / lambda_max(P_i).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.linalg import solve_continuous_are

from safety_filter.errors import ParameterError

__all__ = ["IntegralCLF", "clf_terms", "clf_terms_into"]


@dataclass(frozen=True)
class IntegralCLF:
    """The CLF of one output block of dimension ``k`` (2: position, 1: heading).

    ``Q`` is the diagonal of Q_i (length 3k). Attributes F, G (46)-(47), P (49),
    FP = F^T P + P F (51) and gamma are computed once at construction.
    """

    Q: tuple[float, ...]
    k: int
    F: np.ndarray = field(init=False, repr=False, compare=False)
    G: np.ndarray = field(init=False, repr=False, compare=False)
    P: np.ndarray = field(init=False, repr=False, compare=False)
    FP: np.ndarray = field(init=False, repr=False, compare=False)
    gamma: float = field(init=False, compare=False)

    def __post_init__(self) -> None:
        k = self.k
        if k not in (1, 2):
            raise ParameterError(f"CLF block dimension must be 1 or 2, got {k!r}")
        q = np.asarray(self.Q, dtype=float)
        if q.shape != (3 * k,) or not np.all(np.isfinite(q)) or np.any(q <= 0.0):
            raise ParameterError(f"Q must be {3 * k} positive finite entries, got {self.Q!r}")
        n = 3 * k
        F = np.zeros((n, n))
        F[0:k, k : 2 * k] = np.eye(k)  # (46)
        F[k : 2 * k, 2 * k : 3 * k] = np.eye(k)
        G = np.zeros((n, k))
        G[2 * k :, :] = np.eye(k)  # (47)
        Q = np.diag(q)
        P = solve_continuous_are(F, G, Q, np.eye(k))  # (49), R = I
        P = 0.5 * (P + P.T)
        gamma = float(q.min() / np.linalg.eigvalsh(P).max())
        for name, val in (("F", F), ("G", G), ("P", P), ("FP", F.T @ P + P @ F)):
            object.__setattr__(self, name, np.ascontiguousarray(val))
        object.__setattr__(self, "gamma", gamma)

    def V(self, xi: np.ndarray) -> float:
        """V_i(xi_i) = xi_i^T P_i xi_i (48)."""
        return float(xi @ self.P @ xi)

    def terms(
        self, xi: np.ndarray, A_i: np.ndarray, b_i: np.ndarray
    ) -> tuple[float, float, np.ndarray]:
        """(V, L_fV, L_gV) of (48), (51), (52) for this block."""
        V, LfV, LgV = clf_terms(
            np.ascontiguousarray(xi, dtype=float), self.P, self.FP,
            np.ascontiguousarray(A_i, dtype=float), np.ascontiguousarray(b_i, dtype=float),
        )  # fmt: skip
        return V, LfV, LgV


@njit(cache=True)
def clf_terms(
    xi: np.ndarray, P: np.ndarray, FP: np.ndarray, A_i: np.ndarray, b_i: np.ndarray
) -> tuple[float, float, np.ndarray]:
    """(V_i, L_fV_i, L_gV_i): xi^T P xi (48), xi^T FP xi + 2 xi^T P G b (51), 2 xi^T P G A (52).

    G_i = [0; 0; I] selects the last k components of P xi.
    """
    LgV = np.zeros(A_i.shape[1])
    V, LfV = clf_terms_into(xi, P, FP, A_i, b_i, LgV)
    return V, LfV, LgV


@njit(cache=True)
def clf_terms_into(
    xi: np.ndarray, P: np.ndarray, FP: np.ndarray, A_i: np.ndarray, b_i: np.ndarray,
    LgV: np.ndarray,
) -> tuple[float, float]:  # fmt: skip
    """:func:`clf_terms` as loop code without temporaries: (V_i, L_fV_i), with L_gV_i
    written into ``LgV`` (A_i.shape[1],)."""
    k = b_i.shape[0]
    n = xi.shape[0]
    m = A_i.shape[1]
    V = 0.0
    LfV = 0.0
    for r in range(n):
        Pr = 0.0
        FPr = 0.0
        for c in range(n):
            Pr += P[r, c] * xi[c]
            FPr += FP[r, c] * xi[c]
        V += xi[r] * Pr
        LfV += xi[r] * FPr
    for c in range(m):
        LgV[c] = 0.0
    for j in range(k):
        r = 2 * k + j
        w = 0.0  # (P G)^T xi, component j (P symmetric): row 2k + j of P xi
        for c in range(n):
            w += P[r, c] * xi[c]
        LfV += 2.0 * w * b_i[j]
        for c in range(m):
            LgV[c] += 2.0 * w * A_i[j, c]
    return V, LfV
