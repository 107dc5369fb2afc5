"""The simulation state vector is read through its named entries and slices.

``asv_gym.state`` defines the layout of the state vector ``s`` (ETA, NU, MU, ALPHA, REF,
POS, PSI, X_N, ...); every other module reads it through those names, so a change of the
layout is a change in one place. This scan finds any ``s[<integer>]`` or
``s[<integer>:<integer>]`` (also ``base.s[...]``, ``self.s[...]``) outside that module, and
any such index into ``z``, the plant part of the state, in the invariant shield's package
(elsewhere ``z`` is the CLF's integral state).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("asv_gym", "safety_filter", "baselines", "train", "benchmarks")
LAYOUT_MODULE = ROOT / "asv_gym" / "state.py"
#: where ``z`` names the plant part s[PLANT] of the state vector
PLANT_Z = (ROOT / "safety_filter" / "invariant", ROOT / "benchmarks" / "bench_invariant.py")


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


def _names_state(node: ast.AST, names: tuple[str, ...]) -> bool:
    """``s`` or ``<anything>.s`` (and the further names): the state vector's names."""
    return (isinstance(node, ast.Name) and node.id in names) or (
        isinstance(node, ast.Attribute) and node.attr == "s"
    )


def literal_state_indices(src: str, name: str, names: tuple[str, ...] = ("s",)) -> list[str]:
    """``name:line: source`` of each literal index into the state vector in the source."""
    hits = []
    for node in ast.walk(ast.parse(src)):
        if (
            isinstance(node, ast.Subscript)
            and _names_state(node.value, names)
            and _literal_index(node)
        ):
            hits.append(f"{name}:{node.lineno}: {ast.get_source_segment(src, node)}")
    return hits


def _names_in(path: Path) -> tuple[str, ...]:
    plant_z = any(path == z or z in path.parents for z in PLANT_Z)
    return ("s", "z") if plant_z else ("s",)


def test_no_literal_index_into_the_state_vector():
    files = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    assert len(files) > 50  # the scan sees the packages
    hits = [
        h
        for p in files
        if p != LAYOUT_MODULE
        for h in literal_state_indices(p.read_text(), str(p.relative_to(ROOT)), _names_in(p))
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
        ("z[5]", False),
    ],
)
def test_the_scan_finds_literal_indices(code, found):
    """The scan itself: it names a literal index into ``s`` and nothing else."""
    assert bool(literal_state_indices(f"x = {code}\n", "probe")) is found


def test_the_scan_reads_z_as_the_state_in_the_invariant_package():
    assert literal_state_indices("x = z[6 + i] + z[5]\n", "probe", ("s", "z")) == ["probe:1: z[5]"]
    assert _names_in(ROOT / "safety_filter" / "invariant" / "check.py") == ("s", "z")
    assert _names_in(ROOT / "safety_filter" / "qp_arrays.py") == ("s",)
