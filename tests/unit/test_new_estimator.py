"""A new estimator kind is one module plus one registry entry
(tests/unit/dummy_estimator.py, registered from outside copterlab), and registering it
changes the numba cache key, so no loop cached without it is loaded. Each flight runs in
a fresh process (registration is process-wide) with its own numba cache folder."""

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
from copterlab.control.cascade import REF_POS, REF_SIZE
from copterlab.estimation import registry
from copterlab.jit import watch_compiles
from copterlab.missions.reference import hold_reference
from copterlab.sim.loop.closed_loop import simulate_closed_loop
from copterlab.sim.loop.sensing import resolve_sensing

register = {register}
if register:
    import dummy_estimator
    dummy_estimator.register()
af = load_airframe("tricopter")
r = np.zeros(REF_SIZE)
r[REF_POS + 2] = -1.0  # hold the trim's 1 m
ref = hold_reference(r)
out = {{"names": list(registry.estimator_names())}}
with watch_compiles() as w:
    cf = simulate_closed_loop(af, ref, 1.0, sensing=resolve_sensing("pixhawk", "complementary"),
                              sensor_seed=3)
out["compiled_loop"] = any(k[1] == "run_steps" for k in map(tuple, w.kernels))
if register:
    m = simulate_closed_loop(af, ref, 1.0, sensing=resolve_sensing("pixhawk", "mirror-cf"),
                             sensor_seed=3)
    cm, cc = m.columns(), cf.columns()
    out["mirror_equals_cf"] = bool(sorted(cm) == sorted(cc) and all(
        np.array_equal(cm[k], cc[k], equal_nan=True) for k in cc))
    out["estimate_moves"] = bool(np.any(cm["est_pos_d_m"] != cm["pos_d_m"]))
    out["mirror_finite"] = bool(np.all(np.isfinite(m.states)))
print(json.dumps(out))
"""


def _fly(cache: Path, register: bool) -> dict:
    return run_fresh(_FLY.format(here=str(HERE), register=register), cache)


@pytest.mark.slow
@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="needs numba's compiler")
def test_an_estimator_registered_from_outside_flies_and_invalidates_the_cache(tmp_path):
    cache = tmp_path / "numba"
    cold = _fly(cache, register=False)
    assert cold["compiled_loop"] and "mirror-cf" not in cold["names"]
    warm = _fly(cache, register=False)
    assert not warm["compiled_loop"]  # the same registry: the cached loop is loaded
    new = _fly(cache, register=True)
    # registering the kind changes every kernel's cache key: the loop is compiled again
    # (with the new kind in its dispatch), not loaded stale from the cache
    assert new["compiled_loop"]
    assert new["names"][-1] == "mirror-cf"
    assert new["mirror_finite"] and new["estimate_moves"] and new["mirror_equals_cf"]


def test_registering_an_estimator_salts_the_cache_key_and_the_dispatch():
    """In process, without compiling: a kernel's cache index key and the generated
    dispatch source change when a kind is registered from outside copterlab, the kind
    packs under its own code, and a second registration or a taken code is refused (the
    registry restored after)."""
    import numpy as np

    from copterlab import jit
    from copterlab.estimation import registry
    from copterlab.estimation.layout import EP_KIND, KINDS, pack_estimator
    from copterlab.estimation.registry import EstimatorKind, register_estimator
    from copterlab.estimation.step import truth_step
    from copterlab.sensors import load_profile, pack_sensors
    from copterlab.sim.loop.sensing import resolve_sensing

    saved, salt = dict(registry.ESTIMATORS), dict(jit._SALT)
    key0 = cache_key(truth_step)
    src0 = registry.dispatch_source()
    sys.path.insert(0, str(HERE))
    try:
        import dummy_estimator

        dummy_estimator.register()
        assert cache_key(truth_step) != key0
        src = registry.dispatch_source()
        assert src != src0 and "if kind == 90:" in src and "mirror_step" in src
        assert "mirror_init" in src
        assert KINDS["mirror-cf"] == 90 and "mirror-cf" in registry.estimator_names()
        p = load_profile("pixhawk")
        EP = pack_estimator("mirror-cf", pack_sensors(p, dt=0.001, seed=0), p)
        assert EP[EP_KIND] == 90.0
        assert np.array_equal(EP[EP_KIND + 1:], pack_estimator(
            "complementary", pack_sensors(p, dt=0.001, seed=0), p)[EP_KIND + 1:])
        assert resolve_sensing("kk2", "mirror-cf").estimator == "mirror-cf"
        with pytest.raises(ValueError, match="registered already"):
            dummy_estimator.register()
        with pytest.raises(ValueError, match="code 2 is taken by 'ekf'"):
            register_estimator(EstimatorKind("twin", "", code="copterlab.estimation."
                                             "layout:EST_EKF", step=dummy_estimator.ENTRY.step))
    finally:
        sys.path.remove(str(HERE))
        registry.ESTIMATORS.clear()
        registry.ESTIMATORS.update(saved)
        registry.DISPATCH.clear()
        jit._SALT.clear()
        jit._SALT.update(salt)
    assert cache_key(truth_step) == key0
    assert registry.dispatch_source() == src0


def test_the_contributing_example_is_the_dummy_module():
    """docs/contributing.md's worked example ("An estimator") is the code of
    tests/unit/dummy_estimator.py, line for line (its docstrings aside)."""
    doc = (HERE.parents[1] / "docs" / "contributing.md").read_text()
    block = doc.split("## An estimator", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    module = {line.strip() for line in (HERE / "dummy_estimator.py").read_text().splitlines()}
    code = [line.strip() for line in block.splitlines()
            if line.strip() and not line.strip().startswith("#")]
    assert len(code) > 10
    assert [line for line in code if line not in module] == []


def test_the_generated_dispatch_passes_the_truth_and_marks_an_unknown_kind():
    """Through the generated dispatch: ``truth`` is the true state itself; a kind no entry
    has (not one pack_estimator can pack) writes a NaN estimate, as an unknown controller
    kind commands NaN, rather than passing the truth off as an estimate."""
    import numpy as np

    from copterlab.estimation import estimator_init, estimator_replay, new_estimator_state
    from copterlab.estimation.layout import EP_KIND, XE_SIZE, pack_estimator
    from copterlab.sensors import (
        load_profile,
        new_measurements,
        new_sensor_state,
        pack_sensors,
        sensors_replay,
    )
    from sensor_helpers import path_truth

    _, X, XD = path_truth(0.05, 1e-3)
    p = load_profile("pixhawk")
    SP = pack_sensors(p, dt=1e-3, seed=1)
    Y, _ = sensors_replay(X, XD, SP, new_sensor_state(SP), new_measurements(SP), 0)
    EP = pack_estimator("truth", SP, p)
    es = new_estimator_state()
    estimator_init(EP, es, X[0], 0.0)
    XE, _ = estimator_replay(X, Y, EP, es, 0)
    assert np.array_equal(XE, X[:, :XE_SIZE])
    EP[EP_KIND] = 55.0
    XE, _ = estimator_replay(X, Y, EP, new_estimator_state(), 0)
    assert np.isnan(XE).all()
