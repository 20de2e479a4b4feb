"""copterlab: model, simulate, analyse and design control for multirotors.

The public API is imported lazily so ``import copterlab`` (and the CLI's
``--help``) stays fast; numba kernels compile on first use and are cached.
"""

from __future__ import annotations

import hashlib
import os
import sys
from importlib import import_module
from pathlib import Path
from typing import Any

__version__ = "0.1.0"


# numba environment settings that change the generated code
_CODEGEN_ENV = ("NUMBA_OPT", "NUMBA_BOUNDSCHECK", "NUMBA_ENABLE_PROFILING", "NUMBA_DEBUGINFO",
                "NUMBA_FASTMATH", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_LOOP_VECTORIZE",
                "NUMBA_SLP_VECTORIZE", "NUMBA_ENABLE_AVX", "NUMBA_DISABLE_INTEL_SVML")


def _numba_cache_dir() -> str:
    """A numba cache folder keyed by a hash of copterlab's own sources.

    numba's ``cache=True`` checks only the source file of the function it
    loads, not the functions it calls in other files: after an edit or an
    upgrade that touched only ``dynamics.py``, a cached ``integrate.rk4_run``
    would still run the old derivative. Keying the whole cache on the sources
    makes a stale kernel impossible.

    numba's code-generation settings are part of the key too: its cache index
    does not record them, so one run with, say, ``NUMBA_ENABLE_PROFILING=1``
    would otherwise leave kernels 2x slower for every later run (seen while
    profiling, docs/performance.md).
    """
    h = hashlib.sha256(__version__.encode())
    for var in _CODEGEN_ENV:
        h.update(f"{var}={os.environ.get(var, '')}".encode())
    root = Path(__file__).parent
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "copterlab", "numba", h.hexdigest()[:16])


if "NUMBA_CACHE_DIR" not in os.environ and "numba" not in sys.modules:
    os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()

_EXPORTS = {
    "load_airframe": "copterlab.airframe",
    "list_presets": "copterlab.airframe",
    "Airframe": "copterlab.airframe",
    "derivative": "copterlab.dynamics",
    "pack_params": "copterlab.dynamics",
    "hover_trim": "copterlab.trim",
    "TrimResult": "copterlab.trim",
    "simulate_open_loop": "copterlab.sim",
    "simulate_batch": "copterlab.sim.loop.batch",
    "SimResult": "copterlab.sim",
    "to_iosystem": "copterlab.linearize",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'copterlab' has no attribute {name!r}")
