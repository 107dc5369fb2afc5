"""The batched infos of :class:`asv_gym.vector.ASVFerryVectorEnv`, built from its arrays.

The layout is Gymnasium's (:meth:`gymnasium.vector.VectorEnv._add_info`): ``info[key]`` an
array over the envs (an object array for strings, None and per-env arrays of different
shapes), ``info["_" + key]`` the mask of the envs that reported it, nested dicts likewise.
The values are those of the single envs' infos (``ASVFerryEnv`` under ``ActionRepeat``, the
Shield's report); ``tests/test_vector.py`` checks them against Gymnasium's own merge.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from asv_gym.env import TERMINATION_REASONS

__all__ = [
    "REASONS",
    "TIME_LIMIT_CODE",
    "all_reported",
    "inactive_report_columns",
    "interleave",
    "put_report",
    "select",
]

#: ``info["termination_code"]`` of a truncation that did not terminate (ASVFerryEnv._info)
TIME_LIMIT_CODE = next(c for c, r in TERMINATION_REASONS.items() if r == "time_limit")

#: the env's termination reasons by code, for a vectorised look-up
REASONS = np.array([TERMINATION_REASONS[c] for c in range(len(TERMINATION_REASONS))], object)


def all_reported(keys: Any, n: int) -> dict[str, np.ndarray]:
    """``{key: mask}`` with every env reporting each key: a True (n,) bool array of its own
    per key (the rows of one block)."""
    keys = list(keys)
    return dict(zip(keys, np.ones((len(keys), n), dtype=np.bool_), strict=True))


def interleave(cols: dict[str, Any], masks: dict[str, np.ndarray], keep: bool) -> dict:
    """``{key: values, "_key": mask}`` in the order of ``cols`` (VectorEnv._add_info's
    layout), keeping only the keys some env reported (all when ``keep``)."""
    out: dict[str, Any] = {}
    for key, col in cols.items():
        m = masks[key]
        if keep or m.any():
            out[key], out["_" + key] = col, m
    return out


def select(infos: dict[str, Any], rows: np.ndarray, copy: bool) -> dict[str, Any]:
    """The batched info restricted to ``rows``: masks and-ed with it (the values kept, or
    copied)."""
    out: dict[str, Any] = {}
    for key, val in infos.items():
        if key.startswith("_"):
            continue
        mask = infos["_" + key] & rows
        if not mask.any():
            continue
        if isinstance(val, dict):
            out[key] = select(val, rows, copy)
        else:
            out[key] = val.copy() if copy else val
        out["_" + key] = mask
    return out


def inactive_report_columns(
    stepped: np.ndarray, status: str, cmd: np.ndarray, a: np.ndarray, h: np.ndarray,
    binding: np.ndarray, counts: np.ndarray, counter_names: tuple[str, ...],
) -> dict[str, Any]:  # fmt: skip
    """The Shield's report (``Shield._inactive_report``) of a substep whose QP was inactive,
    as columns over the envs (rows not ``stepped`` zero / None): ``cmd`` the nominal
    commands, ``a`` the clipped actions (N, 4), h and binding (N, n) or object arrays,
    ``counts`` (N, len(counter_names)). The arrays are copied."""
    n = stepped.shape[0]
    off = ~stepped
    qp_status = np.full(n, None, dtype=object)
    qp_status[stepped] = status
    cmd, a, h, binding, counts = (x.copy() for x in (cmd, a, h, binding, counts))
    for x in (cmd, a, counts, h, binding):
        x[off] = None if x.dtype == object else 0
    return {
        "nominal_command": cmd,
        "applied_command": cmd.copy(),
        "intervened": np.zeros(n, dtype=np.bool_),
        "qp_status": qp_status,
        "solve_time": np.zeros(n),
        "slack": np.zeros(n),
        "h": h,
        "binding_estimate": binding,
        "fallback": np.zeros(n, dtype=np.bool_),
        "counters": {name: counts[:, j] for j, name in enumerate(counter_names)},
        "nominal_action": a,
        "applied_action": a.copy(),
    }


def put_report(cols: dict[str, Any], i: int, report: dict[str, Any]) -> None:
    """Write one env's report (a dict of the keys of ``cols``, nested dicts alike) into row
    i of the columns."""
    for key, col in cols.items():
        if isinstance(col, dict):
            put_report(col, i, report[key])
        else:
            col[i] = report[key]
