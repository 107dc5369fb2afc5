"""Compiled kernels take a few named records, never long positional lists.

Scans (``ast``, nothing imported or compiled) every function of ``asv_gym``,
``safety_filter`` and ``baselines`` decorated with numba's ``njit``/``jit`` or ``overload``
(bare, called or as ``numba.njit``) and requires at most :data:`MAX_POSITIONAL` positional
parameters: a kernel that needs more reads a record (a NamedTuple or a structref, as
:class:`asv_gym.core.EnvCore`, :class:`safety_filter.core.FilterCore` and
:class:`asv_gym.vector_kernel.BatchCore` are).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("asv_gym", "safety_filter", "baselines")
MAX_POSITIONAL = 8
#: decorator names (the last dotted part) that make a function a compiled kernel
COMPILERS = frozenset({"njit", "jit", "overload"})


def _decorator_name(node: ast.expr) -> str:
    """The last dotted name of a decorator: njit for @njit, @njit(...), @numba.njit(...)."""
    if isinstance(node, ast.Call):
        node = node.func
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Name):
        return node.id
    return ""


def kernel_arg_counts(source: str) -> dict[str, int]:
    """Positional parameter count of every compiled-kernel function in ``source`` (by
    name; nested functions included)."""
    out = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and any(
            _decorator_name(d) in COMPILERS for d in node.decorator_list
        ):
            out[node.name] = len(node.args.posonlyargs) + len(node.args.args)
    return out


def offenders(root: Path = ROOT) -> dict[str, int]:
    """The "path::function" -> positional parameter count of every kernel over the limit."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            for name, n in kernel_arg_counts(path.read_text()).items():
                if n > MAX_POSITIONAL:
                    out[f"{rel}::{name}"] = n
    return out


def test_the_scan_sees_every_decorator_form() -> None:
    src = (
        "import numba\nfrom numba import njit\nfrom numba.extending import overload\n"
        "@njit\ndef a(x1, x2, x3, x4, x5, x6, x7, x8, x9): pass\n"
        "@njit(cache=True, inline='always')\ndef b(x1, x2, /, x3): pass\n"
        "@numba.njit(cache=True)\ndef c(x1): pass\n"
        "@overload(len)\ndef d(x1, x2): pass\n"
        "def plain(x1, x2, x3, x4, x5, x6, x7, x8, x9, x10): pass\n"
    )
    assert kernel_arg_counts(src) == {"a": 9, "b": 3, "c": 1, "d": 2}


def test_no_kernel_takes_more_than_eight_positional_arguments() -> None:
    found = offenders()
    assert not found, (
        f"compiled kernels with more than {MAX_POSITIONAL} positional arguments (take a "
        f"record instead): {', '.join(f'{k} ({n})' for k, n in sorted(found.items()))}"
    )
