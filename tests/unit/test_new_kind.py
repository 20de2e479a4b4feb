"""A new controller kind is one module plus one registry entry
(tests/unit/dummy_controller.py, registered from outside copterlab), and registering
it changes the numba cache key, so no loop cached without it is loaded. Each check runs
in a fresh process (registration is process-wide) with its own numba cache folder."""

from __future__ import annotations

import sys
from pathlib import Path

import numba
import pytest
from kind_helpers import cache_key, run_fresh

HERE = Path(__file__).parent

_FLY = """
import json, sys
sys.path.insert(0, {here!r})
import numpy as np
from copterlab.airframe import load_airframe
from copterlab.control import registry
from copterlab.jit import watch_compiles
from copterlab.control.cascade import REF_POS, REF_SIZE
from copterlab.missions.reference import hold_reference
from copterlab.sim.loop.closed_loop import simulate_closed_loop
from copterlab.sim.loop.stages import run_steps

register = {register}
if register:
    import dummy_controller
    dummy_controller.register()
af = load_airframe("tricopter")
r = np.zeros(REF_SIZE)
r[REF_POS + 2] = -1.0  # hold the trim's 1 m
ref = hold_reference(r)
out = {{"names": list(registry.controller_names())}}
with watch_compiles() as w:
    pid = simulate_closed_loop(af, ref, 0.5, controller="pid")
out["compiled_loop"] = any(k[1] == "run_steps" for k in map(tuple, w.kernels))
if register:
    m = simulate_closed_loop(af, ref, 0.5, controller="mirror")
    out["mirror_equals_pid"] = bool(np.array_equal(m.states, pid.states))
    out["mirror_finite"] = bool(np.all(np.isfinite(m.states)))
    out["mirror_kind"] = m.metadata["controller"]
print(json.dumps(out))
"""


def _fly(cache: Path, register: bool) -> dict:
    return run_fresh(_FLY.format(here=str(HERE), register=register), cache)


@pytest.mark.slow
@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="needs numba's compiler")
def test_a_kind_registered_from_outside_flies_and_invalidates_the_cache(tmp_path):
    cache = tmp_path / "numba"
    cold = _fly(cache, register=False)
    assert cold["compiled_loop"] and "mirror" not in cold["names"]
    warm = _fly(cache, register=False)
    assert not warm["compiled_loop"]  # the same registry: the cached loop is loaded
    new = _fly(cache, register=True)
    # registering the kind changes every kernel's cache key: the loop is compiled again
    # (with the new kind in its dispatch), not loaded stale from the cache
    assert new["compiled_loop"]
    assert new["names"][-1] == "mirror" and new["mirror_kind"] == "mirror"
    assert new["mirror_finite"] and new["mirror_equals_pid"]


def test_registering_a_kind_salts_the_cache_key_and_the_dispatch():
    """In process, without compiling: a kernel's cache index key and the generated
    dispatch source both change when a kind is registered from outside copterlab (the
    registry restored after)."""
    from copterlab import jit
    from copterlab.control import registry
    from copterlab.control.cascade import cascade_kind_step

    saved, salt = dict(registry.CONTROLLERS), dict(jit._SALT)
    key0 = cache_key(cascade_kind_step)
    src0 = registry.dispatch_source()
    sys.path.insert(0, str(HERE))
    try:
        import dummy_controller

        dummy_controller.register()
        assert cache_key(cascade_kind_step) != key0
        src = registry.dispatch_source()
        assert src != src0 and "if kind == 90:" in src and "mirror_step" in src
        assert registry.loop_controllers([90.0]) is True
        assert registry.loop_controllers([1.0]) is None
        assert "mirror" in registry.controller_names()
        with pytest.raises(ValueError, match="registered already"):
            dummy_controller.register()
    finally:
        sys.path.remove(str(HERE))
        registry.CONTROLLERS.clear()
        registry.CONTROLLERS.update(saved)
        registry.DISPATCH.clear()
        jit._SALT.clear()
        jit._SALT.update(salt)
    assert cache_key(cascade_kind_step) == key0
