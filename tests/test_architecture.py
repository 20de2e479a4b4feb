"""The layer table of docs/architecture.md, enforced from the real import statements.

Every module under src/copterlab is parsed with ``ast`` (nothing is imported).
A module may import copterlab code only from strictly lower layers; a same-layer
import is allowed only inside one folder package (``airframe/loader.py`` may import
``airframe/model.py``). A module whose layer is not in the table fails, so a new
module has to be given a layer here and in docs/architecture.md (the test below
fails when the two tables differ). matplotlib may be imported
only by ``plots``/``report``/``papers`` (the page-building modules of layer 10),
python-control only by ``linearize``/``control``.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = "copterlab"
SRC = Path(__file__).resolve().parents[1] / "src" / PACKAGE

LAYERS: dict[str, int] = {
    "jit": -1,  # the kernel decorator, below everything that compiles kernels
    "units": 0, "frames": 0, "errors": 0, "tomltable": 0, "htmlpage": 0, "logschema": 0,
    "noise": 0,
    "airframe": 1,
    "propulsion": 2, "actuators": 2, "aero": 2,
    "dynamics": 3, "sensors": 3,  # sensor models beside the plant they measure
    # estimators read only sensor layouts and frames; below linearize (5) and control (6)
    # so the linearization and the controllers can include an estimator's filters
    "integrate": 4, "trim": 4, "estimation": 4,
    "allocation": 5, "linearize": 5, "budget": 5, "identify": 5,
    "control": 6,
    "missions": 7,
    "sim": 8, "sweep": 8,
    "io": 9, "envs": 9,  # gymnasium environments on the closed loop (sim)
    "plots": 10, "report": 10, "papers": 10,
    "sitl": 10,  # ArduPilot SITL server: writes its run folder through io (9)
    "tasks": 11,
    "cli": 12, "__main__": 12,
}

# `python -m copterlab` exists to call the CLI: the one same-layer import between
# two top-level modules that the table allows.
ENTRY_POINT = ("__main__", "cli")

# third-party packages confined to some components
CONFINED: dict[str, set[str]] = {
    # papers builds its own pages (a layer-10 page-building folder, like report)
    "matplotlib": {"plots", "report", "papers"},
    "mpl_toolkits": {"plots", "report", "papers"},
    "control": {"linearize", "control"},
}


@dataclass(frozen=True)
class Imp:
    target: str  # absolute dotted name
    lineno: int
    lazy: bool  # inside a function body (runs only when called)


@dataclass(frozen=True)
class Module:
    name: str  # dotted, e.g. copterlab.airframe.model
    is_package: bool  # an __init__.py
    source: str

    @property
    def component(self) -> str:
        """The top-level module or folder under the package ('' for the package root)."""
        parts = self.name.split(".")
        return parts[1] if len(parts) > 1 else ""

    @property
    def in_folder(self) -> bool:
        """Whether the module lives inside a folder package (copterlab/<folder>/...)."""
        return len(self.name.split(".")) > 2 or (self.is_package and self.component != "")


def _literal_import_call(node: ast.Call) -> str | None:
    """``importlib.import_module("x")`` / ``__import__("x")`` with a literal name."""
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
    if name not in ("import_module", "__import__") or not node.args:
        return None
    arg = node.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return None if arg.value.startswith(".") else arg.value
    return None


def module_imports(mod: Module) -> list[Imp]:
    """Every import in ``mod`` as an absolute dotted target (relative ones resolved)."""
    tree = ast.parse(mod.source, filename=mod.name)
    package = mod.name.split(".") if mod.is_package else mod.name.split(".")[:-1]
    found: list[Imp] = []

    def visit(node: ast.AST, lazy: bool) -> None:
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.append(Imp(alias.name, node.lineno, lazy))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level - 1 > len(package) - 1:
                    raise AssertionError(f"{mod.name}:{node.lineno}: relative import beyond "
                                         "the top-level package")
                base = package[: len(package) - (node.level - 1)]
                parts = base + (node.module.split(".") if node.module else [])
            else:
                parts = node.module.split(".")
            absolute = ".".join(parts)
            if absolute == PACKAGE:
                # `from copterlab import x`: x is a submodule, or a name of the root package
                for alias in node.names:
                    found.append(Imp(f"{PACKAGE}.{alias.name}", node.lineno, lazy))
            else:
                found.append(Imp(absolute, node.lineno, lazy))
        elif isinstance(node, ast.Call):
            target = _literal_import_call(node)
            if target is not None:
                found.append(Imp(target, node.lineno, lazy))
        inner = lazy or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    visit(tree, False)
    return found


def violations(modules: list[Module]) -> list[str]:
    """Every breach of the layer table and of the third-party confinement rules."""
    out: list[str] = []
    for mod in modules:
        comp = mod.component
        imps = module_imports(mod)
        own = [i for i in imps if i.target == PACKAGE or i.target.startswith(PACKAGE + ".")]
        if comp == "":
            # the package root re-exports the API; it may do so only lazily
            out += [f"{mod.name}:{i.lineno}: the package __init__ imports {i.target} eagerly; "
                    "use a lazy import (inside a function or __getattr__)"
                    for i in own if not i.lazy]
            continue
        if comp not in LAYERS:
            out.append(f"{mod.name}: module '{comp}' has no layer in the DESIGN.md table")
            continue
        layer = LAYERS[comp]
        for i in own:
            parts = i.target.split(".")
            tcomp = parts[1] if len(parts) > 1 else ""
            if tcomp == "" or tcomp not in LAYERS:
                what = ("the package root" if tcomp == "" else
                        f"'{tcomp}', which has no layer: a module missing from the table, "
                        "or a name of the package root, which modules must not import")
                out.append(f"{mod.name}:{i.lineno}: imports {i.target} ({what})")
                continue
            tlayer = LAYERS[tcomp]
            if tlayer < layer:
                continue
            if tlayer == layer and tcomp == comp and mod.in_folder:
                continue  # within one folder package
            if (comp, tcomp) == ENTRY_POINT:
                continue
            out.append(f"{mod.name}:{i.lineno}: layer {layer} ({comp}) imports {i.target} "
                       f"(layer {tlayer}); only strictly lower layers are allowed")
        for i in imps:
            top = i.target.split(".")[0]
            if top in CONFINED and comp not in CONFINED[top]:
                out.append(f"{mod.name}:{i.lineno}: imports {i.target}; {top} belongs only in "
                           f"{', '.join(sorted(CONFINED[top]))}")
    return out


def package_modules() -> list[Module]:
    mods = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC.parent).with_suffix("")
        parts = list(rel.parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        mods.append(Module(".".join(parts), is_pkg, path.read_text(encoding="utf-8")))
    return mods


# --- the real package ----------------------------------------------------------------


def test_package_found():
    names = {m.name for m in package_modules()}
    assert {"copterlab.frames", "copterlab.dynamics", "copterlab.airframe.model"} <= names


def test_every_module_has_a_layer():
    unknown = sorted({m.name for m in package_modules()
                      if m.component and m.component not in LAYERS})
    assert not unknown, f"modules without a layer (add them to DESIGN.md and LAYERS): {unknown}"


def test_layers_respected():
    problems = violations(package_modules())
    assert not problems, "\n".join(problems)


def test_imports_resolve_to_existing_modules():
    """A copterlab import names a module that exists (or a name in an existing package)."""
    mods = {m.name for m in package_modules()}
    bad = []
    for m in package_modules():
        for i in module_imports(m):
            if not i.target.startswith(PACKAGE + "."):
                continue
            parts = i.target.split(".")
            # `from copterlab.airframe import Airframe` → copterlab.airframe must exist
            if not any(".".join(parts[:n]) in mods for n in range(len(parts), 1, -1)):
                bad.append(f"{m.name}:{i.lineno}: {i.target}")
    assert not bad, "\n".join(bad)


# --- the checker itself can fail ---------------------------------------------------------


def _mod(name: str, source: str, *, is_package: bool = False) -> Module:
    return Module(name, is_package, source)


@pytest.mark.parametrize(
    ("name", "source", "is_package", "fragment"),
    [
        # upward import
        ("copterlab.frames", "from copterlab.dynamics import derivative\n", False, "layer 0"),
        # same layer, different modules
        ("copterlab.budget", "import copterlab.allocation\n", False, "layer 5"),
        ("copterlab.frames", "from copterlab import units\n", False, "layer 0"),
        # relative import upwards (from a folder module)
        ("copterlab.airframe.loader", "from ..dynamics import pack_params\n", False, "layer 1"),
        ("copterlab.trim", "from . import sim\n", False, "layer 4"),
        # lazy imports count for ordinary modules
        ("copterlab.dynamics", "def f():\n    from copterlab.sim import simulate_open_loop\n",
         False, "layer 3"),
        # importing the package root from inside it
        ("copterlab.sim", "from copterlab import hover_trim\n", False, "package root"),
        ("copterlab.sim", "from copterlab import sim, hover_trim\n", False, "no layer"),
        ("copterlab.sim", "import copterlab\n", False, "package root"),
        # unknown module, unknown import target
        ("copterlab.gizmo", "x = 1\n", False, "no layer"),
        ("copterlab.control.pid", "from copterlab.gizmo import x\n", False, "no layer"),
        # confined third-party packages
        ("copterlab.sim", "import matplotlib.pyplot as plt\n", False, "matplotlib"),
        ("copterlab.sim", "def f():\n    from matplotlib import pyplot\n", False,
         "matplotlib"),
        ("copterlab.trim", "import control as ct\n", False, "control"),
        ("copterlab.io", "import importlib\nimportlib.import_module('matplotlib')\n", False,
         "matplotlib"),
        # the paper pages are their own layer-10 folder: not plots/report, no CLI
        ("copterlab.papers.p003", "from copterlab.plots import plot_step\n", False, "layer 10"),
        ("copterlab.papers.page", "from copterlab.report import write_report\n", False,
         "layer 10"),
        ("copterlab.papers", "from copterlab.cli import app\n", True, "layer 10"),
        # the run folder's files (io) sit below what draws them, above what computes them
        ("copterlab.io.rundir", "from copterlab.plots import plot_run\n", False, "layer 9"),
        ("copterlab.sim.loop.core", "from copterlab.io import write_log\n", False, "layer 8"),
        ("copterlab.logschema", "from copterlab.airframe import Airframe\n", False,
         "layer 0"),
        # the command functions are below the command line, above everything else
        ("copterlab.tasks.flights", "from copterlab.cli.common import err\n", False,
         "layer 11"),
        ("copterlab.papers.p002", "import control\n", False, "control"),
        # the entry point may call the CLI, nothing the same layer may import it
        ("copterlab.cli", "from copterlab.__main__ import main\n", False, "layer 12"),
        # root __init__ importing eagerly
        ("copterlab", "from copterlab.sim import simulate_open_loop\n", True, "eagerly"),
        ("copterlab", "from .trim import hover_trim\n", True, "eagerly"),
    ],
)
def test_checker_flags(name, source, is_package, fragment):
    problems = violations([_mod(name, source, is_package=is_package)])
    assert problems and any(fragment in p for p in problems), problems


@pytest.mark.parametrize(
    ("name", "source", "is_package"),
    [
        ("copterlab.dynamics", "from copterlab.frames import quat_to_rotmat\n", False),
        ("copterlab.airframe.loader", "from copterlab.airframe.model import Airframe\n", False),
        ("copterlab.airframe.loader", "from .model import Airframe\n", False),
        ("copterlab.airframe", "from copterlab.airframe.model import Airframe\n", True),
        ("copterlab.airframe", "from .model import Airframe\n", True),
        ("copterlab.control.lqr", "from ..linearize import linearize\nimport control\n", False),
        ("copterlab.control.cascade", "from copterlab.control.pid import Pid\n", False),
        ("copterlab.plots", "import matplotlib\nfrom copterlab.sim import SimResult\n", False),
        ("copterlab.cli", "from copterlab import sim, trim\n", False),
        ("copterlab.papers.figs", "import matplotlib\nfrom copterlab.sim import SimResult\n",
         False),
        ("copterlab.papers.p003", "from copterlab.papers.claims import Claim\n", False),
        ("copterlab.cli", "from copterlab.papers import build_paper\n", False),
        ("copterlab.plots", "from copterlab.io import read_log\n", False),
        ("copterlab.io.logfile", "from copterlab.logschema import TIME\n", False),
        ("copterlab.airframe.model", "from copterlab.logschema import ROTOR_SPEED\n", False),
        ("copterlab.tasks.flights", "from copterlab.plots import plot_run\n"
         "from copterlab.report import write_report\n", False),
        ("copterlab.cli.flights", "from copterlab.tasks.flights import fly\n", False),
        ("copterlab.__main__", "from copterlab.cli import main\n", False),
        ("copterlab.__main__", "from .cli import main\n", False),
        ("copterlab", "def __getattr__(name):\n    from copterlab import sim\n"
         "    return getattr(sim, name)\n", True),
        # third-party `control` is not copterlab.control, and vice versa
        ("copterlab.missions", "from copterlab.control import pid\n", False),
    ],
)
def test_checker_allows(name, source, is_package):
    assert violations([_mod(name, source, is_package=is_package)]) == []


DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"


def doc_layers() -> dict[str, int]:
    """The layer table of docs/architecture.md: module names in backticks per row."""
    import re

    text = DOC.read_text(encoding="utf-8")
    start = text.index("<!-- layers:")
    out: dict[str, int] = {}
    for line in text[start:].splitlines()[1:]:
        if not line.startswith("|"):
            if out:
                break
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if not re.fullmatch(r"-?\d+", cells[0]):
            continue
        for name in re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", cells[1]):
            out[name] = int(cells[0])
    return out


def test_the_architecture_document_is_the_enforced_table():
    doc = doc_layers()
    assert doc, "no layer table found in docs/architecture.md"
    missing = sorted(set(LAYERS) - set(doc))
    extra = sorted(set(doc) - set(LAYERS))
    moved = sorted(k for k in set(doc) & set(LAYERS) if doc[k] != LAYERS[k])
    assert not (missing or extra or moved), (
        f"docs/architecture.md and tests/test_architecture.py differ: not in the document "
        f"{missing}, only in the document {extra}, other layer {moved}")
