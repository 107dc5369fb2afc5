"""Per-call cost of passing records to a compiled kernel from Python (prints figures).

The compiled steps of the env and the filter are called once per physics sample, so the cost
of getting their data across the Python-numba boundary counts. This times a trivial kernel
that reads one field, called with the same eight fields as: eight positional arrays; twenty
positional arrays (the size of the env's step before the records); one NamedTuple; one
numba structref (the choice of :mod:`asv_gym.core` and :mod:`safety_filter.core`); one
jitclass (not cacheable with ``cache=True``). And what returning results costs: a 5-tuple
against a NamedTuple of the same five fields.

    python -m benchmarks.bench_records [--calls 100000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import time
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import jitclass, structref


class _Rec(NamedTuple):
    M: np.ndarray
    M_inv: np.ndarray
    D_l: np.ndarray
    d: np.ndarray
    mu_min: float
    mu_max: float
    rate: float
    dt: float


_FIELDS = list(_Rec._fields)


@structref.register
class _RecType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((n, types.unliteral(t)) for n, t in fields)


class _RecRef(structref.StructRefProxy):
    pass


structref.define_proxy(_RecRef, _RecType, _FIELDS)

_SPEC = [
    ("M", types.float64[:, ::1]),
    ("M_inv", types.float64[:, ::1]),
    ("D_l", types.float64[:, ::1]),
    ("d", types.float64[::1]),
    ("mu_min", types.float64),
    ("mu_max", types.float64),
    ("rate", types.float64),
    ("dt", types.float64),
]


@jitclass(_SPEC)
class _RecClass:
    def __init__(self, M, M_inv, D_l, d, mu_min, mu_max, rate, dt):
        self.M, self.M_inv, self.D_l, self.d = M, M_inv, D_l, d
        self.mu_min, self.mu_max, self.rate, self.dt = mu_min, mu_max, rate, dt


@njit
def _one(acc):
    acc[0] += 1.0
    return acc[0]


@njit
def _eight(M, M_inv, D_l, d, mu_min, mu_max, rate, dt, acc):
    acc[0] += M[0, 0] * mu_min
    return acc[0]


@njit
def _twenty(a, b, c, d, e, f, g, h, i, j, k, m, n, o, p, q, r, t, u, acc):
    acc[0] += a[0, 0]
    return acc[0]


@njit
def _record(rec, acc):
    acc[0] += rec.M[0, 0] * rec.mu_min
    return acc[0]


@njit
def _ret_tuple(x):
    return 1, True, 0, 0.0, x


class _Dec(NamedTuple):
    code: int
    safe: bool
    flag: int
    dt: float
    viol: float


@njit
def _ret_named(x):
    return _Dec(1, True, 0, 0.0, x)


def _time(fn, args, calls: int, rounds: int) -> float:
    fn(*args)
    best = []
    for _ in range(rounds):
        t0 = time.perf_counter_ns()
        for _ in range(calls):
            fn(*args)
        best.append((time.perf_counter_ns() - t0) / calls)
    return float(np.median(best))


def main() -> None:
    ap = argparse.ArgumentParser(description="Python-numba boundary cost of records")
    ap.add_argument("--calls", type=int, default=100_000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    M = np.eye(3)
    d = np.zeros(11)
    s = np.zeros(13)
    fields = (M, M.copy(), M.copy(), d, -293.0, 500.0, 160.0, 0.01)
    cases = {
        "1 array (floor)": (_one, (s,)),
        "8 positional fields": (_eight, (*fields, s)),
        "20 positional arrays": (_twenty, (*([M] * 19), s)),
        "NamedTuple": (_record, (_Rec(*fields), s)),
        "structref": (_record, (_RecRef(*fields), s)),
        "jitclass": (_record, (_RecClass(*fields), s)),
        "return 5-tuple": (_ret_tuple, (1.0,)),
        "return NamedTuple": (_ret_named, (1.0,)),
    }
    for name, (fn, a) in cases.items():
        print(f"{name:22s}: {_time(fn, a, args.calls, args.rounds):7.0f} ns per call")


if __name__ == "__main__":
    main()
