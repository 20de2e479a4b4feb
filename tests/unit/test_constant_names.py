"""One name, one meaning: a module-level UPPER_CASE constant (a slot, a size, a code)
defined in two copterlab modules must have the same value in both. A kernel cannot
check a slot, so importing ``CS_SIZE`` or ``R_POS`` from the wrong module was silently
wrong when two modules gave the name two values (issue 30)."""

from __future__ import annotations

import ast
import importlib
from collections import defaultdict
from pathlib import Path

import copterlab

ROOT = Path(copterlab.__file__).parent

# each paper module answers the papers registry's protocol with these names
# (copterlab.papers: one module a paper), so each holds its own value by design
PROTOCOL = {"AIRFRAME", "ID", "SUMMARY"}


def _modules():
    for p in sorted(ROOT.rglob("*.py")):
        rel = p.relative_to(ROOT.parent).with_suffix("").parts
        if "vendor" in rel or rel[-1] == "__main__":
            continue
        yield ".".join(rel[:-1] if rel[-1] == "__init__" else rel), p


def _defined_constants(path: Path) -> set[str]:
    """The UPPER_CASE names a module assigns at its top level (imports left out: a
    re-export is the same object)."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, ast.AnnAssign) else []
        for t in targets:
            if isinstance(t, ast.Name) and t.id.isupper() and not t.id.startswith("_"):
                names.add(t.id)
    return names


def duplicates(modules) -> dict[str, dict[str, list[str]]]:
    """name → {repr(value): [modules]} for each scalar constant name that two modules
    define with different values."""
    seen: dict[str, dict[str, list[str]]] = defaultdict(dict)
    for name, path in modules:
        names = _defined_constants(path) - PROTOCOL
        if not names:
            continue
        module = importlib.import_module(name)
        for n in names:
            v = getattr(module, n)
            if isinstance(v, int | float | str | tuple):
                seen[n].setdefault(repr(v), []).append(name)
    return {n: d for n, d in seen.items() if len(d) > 1}


def test_no_constant_name_has_two_values():
    assert duplicates(_modules()) == {}


def test_the_check_finds_a_name_with_two_values(tmp_path, monkeypatch):
    (tmp_path / "dup_a.py").write_text("R_POS = 0\nSHARED = 2\n")
    (tmp_path / "dup_b.py").write_text("R_POS = 3\nSHARED = 2\nfrom dup_a import R_POS as X\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    got = duplicates([("dup_a", tmp_path / "dup_a.py"), ("dup_b", tmp_path / "dup_b.py")])
    assert got == {"R_POS": {"0": ["dup_a"], "3": ["dup_b"]}}
