"""The simulation state vector is read through its named entries and slices.

``asv_gym.state`` defines the layout of the state vector ``s`` (ETA, NU, MU, ALPHA, REF,
POS, PSI, X_N, ...); every other module reads it through those names, so a change of the
layout is a change in one place. This scan finds any ``s[<integer>]`` or
``s[<integer>:<integer>]`` (also ``base.s[...]``, ``self.s[...]``) outside that module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("asv_gym", "safety_filter", "baselines", "train", "benchmarks")
LAYOUT_MODULE = ROOT / "asv_gym" / "state.py"


def _is_int(node: ast.AST | None) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) is int


def _literal_index(sub: ast.Subscript) -> bool:
    """Whether the subscript is an integer or a slice with integer (or absent) bounds and no
    step."""
    sl = sub.slice
    if _is_int(sl):
        return True
    if isinstance(sl, ast.Slice) and sl.step is None:
        bounds = [b for b in (sl.lower, sl.upper) if b is not None]
        return bool(bounds) and all(_is_int(b) for b in bounds)
    return False


def _names_state(node: ast.AST) -> bool:
    """``s`` or ``<anything>.s``: the state vector's names in this code base."""
    return (isinstance(node, ast.Name) and node.id == "s") or (
        isinstance(node, ast.Attribute) and node.attr == "s"
    )


def literal_state_indices(src: str, name: str) -> list[str]:
    """``name:line: source`` of each literal index into the state vector in the source."""
    hits = []
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Subscript) and _names_state(node.value) and _literal_index(node):
            hits.append(f"{name}:{node.lineno}: {ast.get_source_segment(src, node)}")
    return hits


def test_no_literal_index_into_the_state_vector():
    files = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    assert len(files) > 50  # the scan sees the packages
    hits = [
        h
        for p in files
        if p != LAYOUT_MODULE
        for h in literal_state_indices(p.read_text(), str(p.relative_to(ROOT)))
    ]
    assert not hits, "read the state vector through asv_gym.state's names:\n" + "\n".join(hits)


@pytest.mark.parametrize(
    ("code", "found"),
    [
        ("s[2]", True),
        ("base.s[0:3]", True),
        ("self.s[:2]", True),
        ("s[PSI]", False),
        ("s[ETA]", False),
        ("s[8 + i]", False),
        ("eta[2]", False),
        ("s[::2]", False),
    ],
)
def test_the_scan_finds_literal_indices(code, found):
    """The scan itself: it names a literal index into ``s`` and nothing else."""
    assert bool(literal_state_indices(f"x = {code}\n", "probe")) is found
