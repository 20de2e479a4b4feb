"""Watching numba compile and reading whether a kernel's cache is warm (copterlab.jit).

Each case runs in a fresh process with its own numba cache folder: a first process
compiles (and the watch counts one top-level compilation, the callee nested in it),
a second one loads from the cache (the watch sees nothing, the index says warm).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from copterlab.jit import DEFAULT_COMPILE_S

KERNELS = '''
from numba import njit


@njit(cache=True)
def inner(x):
    return x * 2.0 + 1.0


@njit(cache=True)
def outer(x):
    s = 0.0
    for i in range(10):
        s += inner(x + i)
    return s
'''

PROBE = '''
import json, sys, time
sys.path.insert(0, sys.argv[1])
import kernels_under_test as k
from copterlab.jit import cache_state, cached_overloads, record_compile, watch_compiles

events = []
before = cached_overloads(k.outer)
state_before = cache_state("demo")
with watch_compiles(on_start=lambda: events.append("start"),
                    on_end=lambda: events.append("end")) as w:
    value = k.outer(1.5)
record_compile("demo", w)
print(json.dumps({"before": before, "after": cached_overloads(k.outer),
                  "seconds": w.seconds, "count": w.count, "events": events,
                  "kernels": w.kernels, "compiling": w.compiling, "value": value,
                  "state_before": state_before, "state_after": cache_state("demo")}))
'''


def _probe(tmp_path: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "copterlab" / "numba" / "abc")}
    env.pop("NUMBA_DISABLE_JIT", None)
    res = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], capture_output=True,
                         text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_first_process_compiles_second_loads(tmp_path):
    (tmp_path / "kernels_under_test.py").write_text(textwrap.dedent(KERNELS))
    cold = _probe(tmp_path)
    assert cold["value"] == sum(2.0 * (1.5 + i) + 1.0 for i in range(10))
    assert cold["before"] == 0 and cold["after"] == 1
    # one top-level compilation: the callee compiles nested inside it
    assert cold["count"] == 1 and cold["events"] == ["start", "end"]
    assert cold["kernels"] == [["kernels_under_test", "outer"]]
    assert cold["seconds"] > 0.0 and not cold["compiling"]
    assert cold["state_before"][0] is False and "no demo has compiled" in cold["state_before"][1]
    assert cold["state_after"] == [True, "warm: the 1 kernels of demo are cached"]
    times = json.loads((tmp_path / "copterlab" / "numba" / "compile_s.json").read_text())
    assert times == {"demo": round(cold["seconds"], 3)}
    warm = _probe(tmp_path)
    assert warm["before"] == 1 and warm["after"] == 1 and warm["state_before"][0] is True
    assert warm["count"] == 0 and warm["seconds"] == 0.0 and warm["events"] == []
    assert warm["value"] == cold["value"]
    # the compile time of the cold run is kept (a warm run records nothing)
    assert json.loads((tmp_path / "copterlab" / "numba" / "compile_s.json").read_text()) == times
    # the kernel's cache files deleted: cold again, and which kernel says so
    for f in (tmp_path / "copterlab" / "numba" / "abc").rglob("*.nb[ic]"):
        f.unlink()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "copterlab" / "numba" / "abc")}
    res = subprocess.run([sys.executable, "-c",
                          "import sys, json; sys.path.insert(0, sys.argv[1]); "
                          "from copterlab.jit import cache_state; "
                          "print(json.dumps(cache_state('demo')))", str(tmp_path)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert json.loads(res.stdout) == [False, "cold: 1 of 1 demo kernels not cached (outer)"]


def test_cached_overloads_of_something_that_is_not_a_cached_dispatcher():
    from copterlab.jit import cached_overloads

    assert cached_overloads(len) is None


def test_compile_time_estimate(tmp_path, monkeypatch):
    """The last cold compile time is kept beside the source-keyed cache folders, so an
    upgrade (a new folder) still has an estimate; the default before the first."""
    from copterlab import jit

    cache = tmp_path / "copterlab" / "numba" / "0123abcd"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    assert jit.expected_compile_s() == jit.DEFAULT_COMPILE_S
    watch = jit.CompileWatch()
    jit.record_compile("fly", watch)  # nothing compiled: nothing recorded
    assert not (cache.parent / "compile_s.json").exists()
    watch.seconds, watch.kernels = 37.25, [("copterlab.sim.loop.closed_loop", "_run_chunk")]
    jit.record_compile("fly", watch)
    assert jit.expected_compile_s() == 37.25
    assert jit.expected_compile_s("bench") == jit.DEFAULT_COMPILE_S
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache.parent / "fedcba98"))  # an upgrade
    assert jit.expected_compile_s() == 37.25
    assert jit.cache_state()[0] is False  # but its kernels are not compiled there
    (cache.parent / "compile_s.json").write_text("not json")
    assert jit.expected_compile_s() == jit.DEFAULT_COMPILE_S


TASK_PROBE = '''
import json, sys
sys.path.insert(0, sys.argv[1])
from copterlab.tasks.flights import compile_aware_progress, compiling_label

calls = []
with compile_aware_progress(lambda d, t, label: calls.append([d, t, label]),
                            "flying demo") as step:
    import kernels_under_test as k
    step(0.25, 1.0)
    k.outer(1.5)  # compiles on a cold cache, loads on a warm one
    step(1.0, 1.0)
print(json.dumps({"calls": calls, "label": compiling_label()}))
'''


def test_fly_progress_says_when_it_compiles(tmp_path):
    """The progress line of `fly` reads "compiling the flight kernels — first run only,
    about N s" exactly while numba compiles (a cold cache), N the last cold compile on
    this machine, and not at all when the kernels load from the cache."""
    (tmp_path / "kernels_under_test.py").write_text(textwrap.dedent(KERNELS))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "copterlab" / "numba" / "abc")}
    env.pop("NUMBA_DISABLE_JIT", None)

    def run() -> dict:
        res = subprocess.run([sys.executable, "-c", TASK_PROBE, str(tmp_path)],
                             capture_output=True, text=True, env=env, timeout=300)
        assert res.returncode == 0, res.stderr
        return json.loads(res.stdout)

    cold = run()
    compiling = f"compiling the flight kernels — first run only, about {DEFAULT_COMPILE_S:.0f} s"
    assert cold["calls"] == [[0.0, 1.0, "flying demo"], [0.25, 1.0, "flying demo"],
                             [0.25, 1.0, compiling], [0.25, 1.0, "flying demo"],
                             [1.0, 1.0, "flying demo"]]
    warm = run()
    assert [c[2] for c in warm["calls"]] == ["flying demo"] * 3
    recorded = json.loads((tmp_path / "copterlab" / "numba" / "compile_s.json").read_text())
    assert warm["label"] == (f"compiling the flight kernels — first run only, about "
                             f"{recorded['fly']:.0f} s")
