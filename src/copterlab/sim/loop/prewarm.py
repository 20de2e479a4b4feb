"""A cold first flight compiles on two cores (layer 8).

On a cold numba cache a flight compiles two large trees one after the other: the
plant's derivative (``derivative_into`` and the aerodynamics, propulsion and battery
kernels under it: the hover trim's first call) and the closed loop (``run_steps`` with
every stage). They share only the derivative, which ``run_steps`` reaches about half way
through its typing. :func:`compile_loop_first` compiles the closed loop first, in this
process, from the signature the flight will call it with (argument types depend on
dtypes and layouts only, not on values, so no trim is needed for them), and — once numba
really starts compiling, so never on a warm cache — starts a helper process
(``python -m copterlab.sim.loop.prewarm``) that compiles the derivative through a hover trim
of the same airframe, then the kernels the figures use. Both write numba's cache; when
``run_steps`` reaches the derivative it loads the helper's, and the trim that follows
finds it compiled. If the helper is late, slow or fails, this process compiles what it
needs itself, as before: the helper can only save time, never change a result.
"""

from __future__ import annotations

import atexit
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from copterlab.airframe.model import Airframe


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def controller_code(name: str) -> float | None:
    """The packed kind (``C[0]``) a registered controller ``name`` flies as
    (:func:`copterlab.control.registry.kind_code`); None for a name not flown by name
    (then nothing is precompiled)."""
    from copterlab.control.registry import controller_names, kind_code

    return float(kind_code(name)) if name in controller_names() else None


def loop_signature(*, sensing: bool, controller: str, W: np.ndarray) -> tuple | None:
    """The numba argument types of the single-vehicle ``run_steps`` call
    (:func:`copterlab.sim.loop.closed_loop._run_chunk`) flying ``controller`` in the packed
    wind ``W`` without a flight board, its compile-time options from
    :func:`copterlab.sim.loop.stages.loop_options`; None with a board or an unknown
    controller (not precompiled). Each type is ``numba.typeof`` of what the flight
    passes: its arrays' bundle (:func:`copterlab.sim.loop.loopargs.loop_args_type`), the
    step counters (Python ints), the board's four arguments left out, the options."""
    code = controller_code(controller)
    if sensing or code is None:
        return None
    import numba
    from numba.core import types

    from copterlab.integrate import DEFAULT_DT
    from copterlab.sim.loop.layout import loop_config
    from copterlab.sim.loop.loopargs import loop_args_type
    from copterlab.sim.loop.stages import loop_options

    opts = loop_options((code,), W, loop_config(DEFAULT_DT, 1, 0))
    return ((loop_args_type(),) + tuple(numba.typeof(v) for v in (0, 1, 1))
            + (types.Omitted(None),) * 4
            + tuple(numba.typeof(opts[k]) for k in ("ctrl", "gusts", "metrics")))


def _spawn_helper(airframe: Airframe) -> subprocess.Popen | None:
    fd, path = tempfile.mkstemp(prefix="copterlab-prewarm-", suffix=".pickle")
    with os.fdopen(fd, "wb") as f:
        pickle.dump(airframe, f)
    try:
        proc = subprocess.Popen([sys.executable, "-m", "copterlab.sim.loop.prewarm", path],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:
        Path(path).unlink(missing_ok=True)
        return None

    def _stop() -> None:
        if proc.poll() is None:
            proc.terminate()  # numba writes its cache files whole (rename), never half
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
        Path(path).unlink(missing_ok=True)

    atexit.register(_stop)
    return proc


def compile_loop_first(airframe: Airframe, *, sensing: bool, controller: str,
                       W: np.ndarray) -> None:
    """Compile (or load) the closed loop for a flight of ``airframe`` flying
    ``controller`` in the packed wind ``W`` before its trim, with a helper process
    compiling the derivative meanwhile (module doc). Does nothing with a flight board
    (its loop signature is not predicted), on one core, or when ``COPTERLAB_NO_PREWARM``
    is set."""
    sig = loop_signature(sensing=sensing, controller=controller, W=W)
    if sig is None or _cores() < 2 or os.environ.get("COPTERLAB_NO_PREWARM"):
        return
    from numba.core import event

    from copterlab.sim.loop.stages import run_steps

    if not hasattr(run_steps, "compile"):  # NUMBA_DISABLE_JIT: nothing is compiled
        return
    started: list = []

    class _OnCompile(event.Listener):
        def on_start(self, ev) -> None:
            if not started:
                started.append(_spawn_helper(airframe))

        def on_end(self, ev) -> None:
            pass

    with event.install_listener("numba:compile", _OnCompile()):
        run_steps.compile(sig)


def _helper(path: str) -> None:
    """The helper process: a hover trim of the pickled airframe (the derivative), then
    the kernels of the figures and the report."""
    with open(path, "rb") as f:
        airframe = pickle.load(f)
    from copterlab.dynamics import electrical_log, pack_params
    from copterlab.frames import quats_to_euler
    from copterlab.trim import hover_trim

    trim = hover_trim(airframe)
    x = np.ascontiguousarray(trim.state(altitude_m=1.0)[None, :])
    u = np.ascontiguousarray(np.asarray(trim.inputs, dtype=float)[None, :])
    quats_to_euler(np.ascontiguousarray(x[:, 6:10]))
    electrical_log(x, u, pack_params(airframe))


if __name__ == "__main__":
    _helper(sys.argv[1])
