"""``copterlab bench``: the compiled closed loop timed, and optionally the CLI itself."""

from __future__ import annotations

import sys
from pathlib import Path


def time_cli_fly(runs: int) -> dict:
    """Wall time of ``copterlab fly hover --no-plots --json`` as a new process, after one
    warm-up run (which may compile): median and best of ``runs``."""
    import statistics
    import subprocess
    import tempfile
    import time

    cmd = [sys.executable, "-m", "copterlab", "fly", "hover", "--no-plots", "--json",
           "--force", "--out"]
    times = []
    with tempfile.TemporaryDirectory(prefix="copterlab-bench-") as tmp:
        for k in range(runs + 1):
            t0 = time.perf_counter()
            p = subprocess.run([*cmd, str(Path(tmp) / "run")], capture_output=True, text=True)
            dt = time.perf_counter() - t0
            if p.returncode != 0:
                return {"cli_fly_hover_error": (p.stderr.strip().splitlines() or ["?"])[-1]}
            if k > 0:
                times.append(dt)
    return {"cli_fly_hover_s": statistics.median(times), "cli_fly_hover_min_s": min(times),
            "cli_fly_hover_runs": runs}


def time_cold_fly() -> dict:
    """A cold first ``copterlab fly path --no-plots --json`` as a new process with a fresh,
    temporary numba cache folder (so every kernel compiles): its ``compile_s``
    (``cold_compile_s``) and the process's wall time (``cold_fly_s``)."""
    import json
    import os
    import subprocess
    import tempfile
    import time

    with tempfile.TemporaryDirectory(prefix="copterlab-cold-") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        cmd = [sys.executable, "-m", "copterlab", "fly", "path", "--no-plots", "--json",
               "--out", str(Path(tmp) / "run")]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
    try:
        summary = json.loads(p.stdout)
    except ValueError:
        summary = None
    if p.returncode not in (0, 1) or not isinstance(summary, dict):
        return {"cold_fly_error": (p.stderr.strip().splitlines() or ["?"])[-1]}
    return {"cold_compile_s": summary["compile_s"], "cold_fly_s": wall}


def bench(*, airframe: str = "tricopter", n_batch: int = 10_000,
          batch_duration_s: float = 0.5, repeat: int = 2, threads: int | None = None,
          cli: bool = True, studies: bool = True, study_samples: int = 200,
          sensors: str | None = None, estimator: str | None = None,
          cold: bool = True) -> dict:
    """One vehicle flies the hover mission, then a batch of ``n_batch`` varied vehicles
    its first ``batch_duration_s``; with ``cli``, a warm ``copterlab fly hover`` is timed
    as a new process too (``cli_fly_hover_error`` says why when it failed); with
    ``studies``, a ``study_samples``-sample Monte Carlo study of ``path`` three ways
    (:func:`copterlab.sim.bench.study_benchmark`). ``sensors``/``estimator``: the
    single vehicle and the batch fly that board (the CLI and study timings stay
    ideal); with ``cold``, a cold first ``fly`` in a fresh cache folder
    (:func:`time_cold_fly`: ``cold_compile_s``, ``cold_fly_s``; ``cold_fly_error`` when
    it failed)."""
    from copterlab.errors import InputError
    from copterlab.sim.bench import run_benchmark, study_benchmark
    from copterlab.sim.studies.sweep import check_study_size

    if studies and (isinstance(study_samples, bool) or study_samples < 2):
        raise InputError(f"--study-samples: must be >= 2, got {study_samples}")
    if studies:
        check_study_size(study_samples, "--study-samples")
    r = run_benchmark(airframe=airframe, n_batch=n_batch, batch_duration_s=batch_duration_s,
                      repeat=repeat, threads=threads, sensors=sensors, estimator=estimator)
    if cli:
        r.update(time_cli_fly(max(repeat, 3)))
    if studies and "cli_fly_hover_error" not in r:
        r.update(study_benchmark(n=study_samples, threads=threads))
    if cold:
        r.update(time_cold_fly())
    return r
