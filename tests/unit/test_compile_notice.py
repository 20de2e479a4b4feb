"""Every first compile says so, on a terminal or not (issue 33): the one line of
``copterlab.jit.compile_notice`` on stderr as numba starts compiling, once a process,
and nothing when the kernels load from the cache.

The cheap cases compile two tiny kernels in fresh processes with their own numba cache
folder (a cold process, then a warm one); the slow ones run ``copterlab fly``,
``copterlab montecarlo`` and ``gymnasium``'s ``check_env`` on a fresh cache, stderr a
pipe (tests/conftest.py SLOW)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

KERNELS = '''
from numba import njit


@njit(cache=True)
def first(x):
    return x * 2.0 + 1.0


@njit(cache=True)
def second(x):
    return x - 3.0
'''

PROBE = '''
import json, sys
sys.path.insert(0, sys.argv[1])
import kernels_under_test as k
from copterlab.jit import announce_compiles
from copterlab.envs.notice import EnvCompiles
from copterlab.tasks.flights import compile_aware_progress

what = sys.argv[2]
if what == "env":
    c = EnvCompiles()
    with c():
        k.first(1.0)
    with c():
        k.second(1.0)
    c.done()
    print(json.dumps({"open": c.open, "kernels": c.kernels}))
elif what == "fly-bar":  # a progress bar given, stderr a pipe: the bar says nothing
    calls = []
    with compile_aware_progress(lambda d, t, label: calls.append(label), "flying") as step:
        k.first(1.0)
        k.second(1.0)
    print(json.dumps({"labels": calls}))
else:
    with announce_compiles(what):
        k.first(1.0)
    with announce_compiles(what):  # a second compile in the same process: said once
        k.second(1.0)
    print("{}")
'''


def _run(tmp_path: Path, what: str) -> tuple[dict, str]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "copterlab" / "numba" / "abc")}
    env.pop("NUMBA_DISABLE_JIT", None)
    res = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path), what],
                         capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout), res.stderr


def _times(tmp_path: Path) -> dict:
    return json.loads((tmp_path / "copterlab" / "numba" / "compile_s.json").read_text())


@pytest.fixture
def kernels(tmp_path):
    (tmp_path / "kernels_under_test.py").write_text(textwrap.dedent(KERNELS))
    return tmp_path


def test_a_cold_study_says_so_once_and_a_warm_one_says_nothing(kernels):
    _, cold = _run(kernels, "montecarlo")
    # no time measured yet for this command: no number is made up
    assert cold == ("[copterlab] compiling the Monte Carlo kernels — first run only, this "
                    "takes a while; later runs load them from the cache\n")
    _, warm = _run(kernels, "montecarlo")
    assert warm == ""
    for f in (kernels / "copterlab" / "numba" / "abc").rglob("*.nb[ic]"):
        f.unlink()  # cold again: now with the time the first cold run took here
    _, again = _run(kernels, "montecarlo")
    assert again == (f"[copterlab] compiling the Monte Carlo kernels — first run only, about "
                     f"{_times(kernels)['montecarlo']:.0f} s; later runs load them from "
                     "the cache\n")


def test_fly_with_its_bar_on_a_pipe_says_so_in_one_line(kernels):
    """A bar not drawn on a terminal shows nothing live, so the line is said as well;
    before any time is recorded fly says the reference machine's estimate."""
    from copterlab.jit import DEFAULT_COMPILE_S

    out, cold = _run(kernels, "fly-bar")
    assert cold == (f"[copterlab] compiling the flight kernels — first run only, about "
                    f"{DEFAULT_COMPILE_S:.0f} s; later runs load them from the cache\n")
    assert out["labels"][0] == "flying" and any("compiling" in x for x in out["labels"])
    out, warm = _run(kernels, "fly-bar")
    assert warm == "" and out["labels"] == ["flying"]


def test_an_environment_says_so_once_and_records_its_compiles_together(kernels):
    out, cold = _run(kernels, "env")
    assert cold.startswith("[copterlab] compiling the environment kernels — first run only")
    assert cold.count("\n") == 1
    assert out["open"] is False
    assert [tuple(k) for k in out["kernels"]] == [("kernels_under_test", "first"),
                                                  ("kernels_under_test", "second")]
    recorded = json.loads((kernels / "copterlab" / "numba" / "abc" /
                           "copterlab-kernels.json").read_text())
    assert [tuple(k) for k in recorded["env"]] == [tuple(k) for k in out["kernels"]]
    assert _times(kernels)["env"] > 0  # both parts' time, recorded once
    _, warm = _run(kernels, "env")
    assert warm == ""


def test_only_a_bar_on_a_terminal_says_it_compiles_itself():
    from copterlab.tasks.flights import bar_says_compiling

    assert bar_says_compiling(True, True)
    assert not bar_says_compiling(True, False)  # stderr a file or a pipe
    assert not bar_says_compiling(False, True)  # --json, or a library call


def test_the_notice_is_said_once_a_process(monkeypatch):
    import io

    from copterlab import jit

    monkeypatch.setattr(jit, "_ANNOUNCED", set())
    s = io.StringIO()
    assert jit.say_compile_notice("sweep", s) and not jit.say_compile_notice("sweep", s)
    assert s.getvalue().count("\n") == 1 and "sweep kernels" in s.getvalue()


# the real commands, cold: each compiles its kernels (tests/conftest.py SLOW)

def _cold_env(tmp_path: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache" / "numba" / "abc")}
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def test_a_cold_check_env_says_it_compiles(tmp_path):
    code = ("import gymnasium as gym, copterlab.envs\n"
            "from gymnasium.utils.env_checker import check_env\n"
            "env = gym.make('copterlab/Hover-v0')\n"
            "check_env(env.unwrapped)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_cold_env(tmp_path), timeout=900)
    assert res.returncode == 0, res.stderr
    lines = [x for x in res.stderr.splitlines() if "compiling the" in x]
    assert lines and lines[0].startswith("[copterlab] compiling the environment kernels")
    assert len(lines) == 1 and res.stdout == ""


def test_a_cold_montecarlo_says_it_compiles(tmp_path):
    res = subprocess.run([sys.executable, "-m", "copterlab", "montecarlo", "hover", "--n", "2",
                          "--vary", "mass_kg=±1%", "--out", str(tmp_path / "mc")],
                         capture_output=True, text=True, env=_cold_env(tmp_path),
                         timeout=900, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = [x for x in res.stderr.splitlines() if "compiling the" in x]
    assert lines == ["[copterlab] compiling the Monte Carlo kernels — first run only, this "
                     "takes a while; later runs load them from the cache"]


def test_a_cold_fly_into_a_pipe_says_it_compiles(tmp_path):
    res = subprocess.run([sys.executable, "-m", "copterlab", "fly", "hover", "--no-plots",
                          "--out", str(tmp_path / "run")], capture_output=True, text=True,
                         env=_cold_env(tmp_path), timeout=900, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = [x for x in res.stderr.splitlines() if "compiling the" in x]
    assert len(lines) == 1
    assert lines[0].startswith("[copterlab] compiling the flight kernels — first run only, "
                               "about ")
    assert "[copterlab]" not in res.stdout  # the notice is on stderr only
