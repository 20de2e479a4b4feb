"""What the new-kind tests share (tests/unit/test_new_kind.py, test_new_estimator.py): a
flight script run in a fresh process with its own numba cache folder (registration is
process-wide), and a kernel's numba cache index key, read without compiling."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path


def run_fresh(script: str, cache: Path) -> dict:
    """Run ``script`` in a fresh Python with ``NUMBA_CACHE_DIR=cache``; the JSON object
    on its last line of output."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       env=env, timeout=1200)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


class _Codegen:
    def magic_tuple(self):
        return ("machine",)


def cache_key(kernel) -> tuple:
    """The index key numba's cache of ``kernel`` files a compiled version under (for an
    empty signature on a fixed machine: what the salt of registered kinds changes)."""
    from copterlab import jit

    fn = getattr(kernel, "py_func", kernel)
    return jit._KernelCache(fn)._index_key((), _Codegen())
