"""Compiled scalar arithmetic in the rounding order of numpy's and CPython's own routines.

The compiled tracking law and thrust allocation (:mod:`asv_gym.residual`,
:mod:`asv_gym.allocation`) give the results of their numpy formulation bit for bit, so their
products and norms are summed as numpy's matrix-vector product and CPython's ``math.hypot``
sum them (numba contracts nothing to a fused multiply-add unless told to, so each rounding
below is written out):

- :func:`fma`: x y + z rounded once (LLVM's ``llvm.fma.f64``);
- :func:`row_dot3`: one entry of ``A @ x`` for a C-ordered A (..., 3): numpy hands it to
  OpenBLAS's ``dgemv_t``, which sums a row as 0 + fma(a_2, x_2, fma(a_0, x_0, a_1 x_1));
- :func:`col_dot3`: one entry of ``A.T @ x`` (A C-ordered, so A.T Fortran-ordered): OpenBLAS's
  ``dgemv_n`` adds the columns in turn, ((0 + a_0 x_0) + a_1 x_1) + a_2 x_2, unfused;
- :func:`hypot`: ``math.hypot(x, y)`` as CPython computes it (its ``vector_norm``: lossless
  scaling by a power of two, exact squares, compensated sums and one differential correction
  of the square root), which libm's ``hypot`` (numba's) differs from in the last bit.

``tests/test_tracking_kernel.py`` checks them against numpy and ``math.hypot``.
"""

from __future__ import annotations

import math

from numba import njit, types
from numba.extending import intrinsic

__all__ = ["col_dot3", "fma", "hypot", "row_dot3"]


@intrinsic
def _fma(typingctx, x, y, z):
    """LLVM's fused multiply-add of three float64 (one rounding)."""
    if not all(isinstance(t, types.Float) for t in (x, y, z)):
        return None
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        a, b, c = (context.cast(builder, v, t, types.float64)
                   for v, t in zip(args, signature.args, strict=True))  # fmt: skip
        return builder.fma(a, b, c)

    return sig, codegen


@njit(cache=True, inline="always")
def fma(x: float, y: float, z: float) -> float:
    """x y + z with one rounding."""
    return _fma(x, y, z)


@njit(cache=True, inline="always")
def row_dot3(a0: float, a1: float, a2: float, x0: float, x1: float, x2: float) -> float:
    """sum_j a_j x_j as numpy's ``A @ x`` sums a row of a C-ordered A (module docstring)."""
    return 0.0 + _fma(a2, x2, _fma(a0, x0, a1 * x1))


@njit(cache=True, inline="always")
def col_dot3(a0: float, a1: float, a2: float, x0: float, x1: float, x2: float) -> float:
    """sum_j a_j x_j as numpy's ``A.T @ x`` sums a column of a C-ordered A (module
    docstring)."""
    return 0.0 + a0 * x0 + a1 * x1 + a2 * x2


@njit(cache=True, inline="always")
def _two_prod(x: float, y: float) -> tuple[float, float]:
    """(x y rounded, its exact rounding error)."""
    p = x * y
    return p, _fma(x, y, -p)


@njit(cache=True, inline="always")
def _fast_two_sum(a: float, b: float) -> tuple[float, float]:
    """(a + b rounded, its exact rounding error) for |a| >= |b|."""
    s = a + b
    return s, (a - s) + b


@njit(cache=True)
def hypot(x: float, y: float) -> float:
    """sqrt(x^2 + y^2) as CPython's ``math.hypot(x, y)`` rounds it (module docstring)."""
    ax, ay = abs(x), abs(y)
    if math.isinf(ax) or math.isinf(ay):
        return math.inf
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    mx = ax if ax > ay else ay
    if mx == 0.0:
        return mx
    unit = 1.0
    _, e = math.frexp(mx)
    if e < -1023:  # subnormal: scaled up by DBL_MIN first, as CPython does
        unit = 2.2250738585072014e-308
        ax, ay, mx = ax / unit, ay / unit, mx / unit
        _, e = math.frexp(mx)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax, ay):
        p, plo = _two_prod(v * scale, v * scale)
        csum, slo = _fast_two_sum(csum, p)
        frac1 += plo
        frac2 += slo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    p, plo = _two_prod(-h, h)
    csum, slo = _fast_two_sum(csum, p)
    frac1 += plo
    frac2 += slo
    r = csum - 1.0 + (frac1 + frac2)
    h += r / (2.0 * h)
    return unit * (h / scale)
