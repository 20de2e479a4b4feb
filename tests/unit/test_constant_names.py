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


# -- slot prefixes ------------------------------------------------------------------------
# A packed layout names its slots with a short prefix (``EP_`` the estimator's parameters,
# ``LQ_`` the LQR's, ``L_`` the loop bundle's parts). A prefix of one or two letters is a
# layout's own: one module defines names with it, so a name's prefix says where it lives.
# ``N_`` is the "number of" prefix (``N_ERR``, ``N_SENSORS``), not a layout; the paper
# modules hold the papers' own symbols (``M_MOTOR``, ``R_MOTOR``).
COUNT_PREFIX = "N_"


def _slot_prefix(name: str) -> str | None:
    head, sep, _ = name.partition("_")
    if sep and 1 <= len(head) <= 2 and head.isalpha():
        return head + "_"
    return None


def shared_prefixes(modules) -> dict[str, list[str]]:
    """prefix → [modules] for each one- or two-letter slot prefix whose integer constants
    are defined in more than one module."""
    owners: dict[str, set[str]] = defaultdict(set)
    for name, path in modules:
        if name.startswith("copterlab.papers."):
            continue
        for n in _defined_constants(path):
            prefix = _slot_prefix(n)
            if prefix is None or prefix == COUNT_PREFIX:
                continue
            value = getattr(importlib.import_module(name), n)
            if isinstance(value, int) and not isinstance(value, bool):
                owners[prefix].add(name)
    return {p: sorted(m) for p, m in owners.items() if len(m) > 1}


def test_each_slot_prefix_belongs_to_one_module():
    assert shared_prefixes(_modules()) == {}


def test_the_check_finds_a_shared_prefix(tmp_path, monkeypatch):
    (tmp_path / "pre_a.py").write_text("Q_DT = 0\nN_X = 3\nMAX_ITER = 4\n")
    (tmp_path / "pre_b.py").write_text("Q_GPS = 1\nN_Y = 2\nMAX_N = 9\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    got = shared_prefixes([("pre_a", tmp_path / "pre_a.py"), ("pre_b", tmp_path / "pre_b.py")])
    assert got == {"Q_": ["pre_a", "pre_b"]}
