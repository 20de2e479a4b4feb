"""Closed-loop speed benchmarks and the machine they ran on (layer 8; ``copterlab bench``)."""

from __future__ import annotations

import math
import os
import time

import numpy as np

from copterlab.errors import InputError
from copterlab.sim.loop.batch import batch_kernel, run_plan
from copterlab.sim.loop.batch_plan import plan_batch, vehicle_arrays
from copterlab.sim.loop.closed_loop import closed_loop_run, new_bundle
from copterlab.sim.loop.layout import Q_SUMMARY, STATUS_NAMES
from copterlab.sim.loop.stages import run_steps


def machine_info() -> dict:
    """What the numbers were measured on."""
    import platform

    import numba

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        usable = os.cpu_count()
    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover
        load = None
    return {"cpu": cpu, "logical_cpus": os.cpu_count(), "usable_cpus": usable,
            "numba_threads": numba.get_num_threads(), "load_average": load,
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "platform": platform.platform()}


def run_benchmark(*, airframe: str = "tricopter", mission: str = "hover", n_batch: int = 10_000,
                  batch_duration_s: float = 0.5, repeat: int = 2,
                  threads: int | None = None, sensors: str | None = None,
                  estimator: str | None = None) -> dict:
    """Time the full closed loop (propulsion, servo, dynamics, RK4, controller) of the
    built-in cascade: one vehicle flying ``mission`` to its end, then ``n_batch``
    vehicles (mass ±5 %, thrust coefficients ±2 %) flying its first
    ``batch_duration_s`` in parallel, in this process.

    Rates are steps (one vehicle) or vehicle-steps (batch) per wall-clock second, the
    best of ``repeat`` runs; ``compile_s`` is the time of the first call of each kernel
    (a compile, or a load from numba's cache: ``compiled`` says which). ``sensors``/
    ``estimator``: every vehicle flies that board
    (:func:`copterlab.sim.loop.sensing.resolve_sensing`; the batch's sensor seeds 0 … n−1).
    """
    from copterlab.airframe import load_airframe

    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise InputError(f"--repeat: must be >= 1, got {repeat!r}")
    from copterlab.sim.loop.sensing import resolve_sensing

    sensing = resolve_sensing(sensors, estimator)
    a = load_airframe(airframe)
    rng = np.random.default_rng(20251213)
    if isinstance(n_batch, int) and not isinstance(n_batch, bool) and n_batch > 0:
        from copterlab.sim.loop.batch_plan import _fmt_bytes, available_memory_bytes

        # the two drawn parameters alone, before plan_batch checks the batch's whole need
        need, avail = 16 * n_batch, available_memory_bytes()
        if need > avail:
            raise InputError(f"--n-batch: {n_batch} vehicles need at least "
                             f"{_fmt_bytes(need)}, more than the {_fmt_bytes(avail)} available")
        ov = {"mass_kg": a.mass_kg * rng.uniform(0.95, 1.05, n_batch),
              "thrust_coeff_scale": rng.uniform(0.98, 1.02, n_batch)}
    else:
        ov = {}
    # everything is validated (and the memory checked) before any kernel runs
    t0 = time.perf_counter()
    bplan = plan_batch(a, mission, n=n_batch, overrides=ov, duration_s=batch_duration_s,
                       sensing=sensing)
    splan = plan_batch(a, mission, n=1, sensing=sensing)
    setup_s = time.perf_counter() - t0
    import numba

    if threads is not None:
        if not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
            raise InputError(f"--threads: must be 1 … {numba.config.NUMBA_NUM_THREADS}")

    ssetup = vehicle_arrays(splan, 0)
    ssetup.Q[Q_SUMMARY] = 0.0  # one vehicle flies as fly_mission flies it: no summary fold

    def single(n_steps: int):
        return closed_loop_run(ssetup, new_bundle(ssetup), 0, n_steps, 100)

    misses0 = sum(run_steps.stats.cache_misses.values()) + sum(
        batch_kernel.stats.cache_misses.values())
    t0 = time.perf_counter()
    single(2)
    compile_single = time.perf_counter() - t0
    # (with a board: long enough for its GPS latency, which a run must outlast)
    tiny = plan_batch(a, mission, n=2, overrides={k: v[:2] for k, v in ov.items()},
                      duration_s=2 * bplan.dt if sensing is None else 0.2, sensing=sensing)
    t0 = time.perf_counter()
    run_plan(tiny, threads=threads)
    compile_batch = time.perf_counter() - t0
    compiled = (sum(run_steps.stats.cache_misses.values())
                + sum(batch_kernel.stats.cache_misses.values())) > misses0

    best = math.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = single(splan.n_steps)
        best = min(best, time.perf_counter() - t0)
    single_steps = splan.n_steps
    single_rate = single_steps / best
    bbest = math.inf
    bres = None
    for _ in range(repeat):
        r = run_plan(bplan, threads=threads)
        if r.info["wall_s"] < bbest:
            bbest, bres = r.info["wall_s"], r
    batch_rate = bres.info["vehicle_steps"] / bbest
    return {
        "single_steps_per_s": single_rate,
        "single_realtime_factor": single_steps * splan.dt / best,
        "batched_vehicle_steps_per_s": batch_rate,
        "batch_over_single": batch_rate / single_rate,
        "n_batch": n_batch,
        "compile_s": compile_single + compile_batch,
        "compile_single_s": compile_single,
        "compile_batch_s": compile_batch,
        "compiled": compiled,
        "setup_s": setup_s,
        "single_steps": single_steps,
        "single_wall_s": best,
        "single_status": STATUS_NAMES.get(out.status, "?"),
        "batch_vehicle_steps": bres.info["vehicle_steps"],
        "batch_duration_s": batch_duration_s,
        "batch_wall_s": bbest,
        "batch_threads": bres.info["threads"],
        "batch_status": {s: int(c) for s, c in zip(*np.unique(bres.status, return_counts=True),
                                                  strict=True)},
        "airframe": a.name,
        "mission": mission,
        **({} if sensing is None else {"sensing": sensing.describe()}),
        "dt_s": splan.dt,
        "repeat": repeat,
        "machine": machine_info(),
    }


def study_benchmark(*, n: int = 200, airframe: str = "tricopter", mission: str = "path",
                    wind: str = "light", threads: int | None = None) -> dict:
    """Time a Monte Carlo study (``n`` samples of ``mission``, mass ±10 %, ``wind``
    turbulence) three ways in this process: on the batch kernel (the default backend),
    through the per-sample path (one ``fly_mission`` a sample), and the batch kernel
    alone on the same samples' stacked arrays (setup and requirement checks left out).
    Returns samples per second of each and their ratios."""
    from copterlab.sim.studies.run import evaluate_samples
    from copterlab.sim.studies.study_batch import _plan, evaluate_samples_batched
    from copterlab.sim.studies.sweep import Study

    study = Study(airframe=airframe, mission=mission, wind=wind, seed=2026, n=n,
                  vary=(("mass_kg", "±10%"),))
    idx = list(range(n))
    evaluate_samples_batched(study, idx[:2], threads=threads)  # compile or load the cache
    t0 = time.perf_counter()
    rows = evaluate_samples_batched(study, idx, threads=threads)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    evaluate_samples(study.to_json(), idx, backend="per-sample")
    t_single = time.perf_counter() - t0
    # the kernel alone: the same samples' setups, stacked, flown once more
    from copterlab.airframe import load_airframe
    from copterlab.missions import load_mission
    from copterlab.sim.flights.flight import mission_run
    from copterlab.sim.loop.paths import parameter_paths
    from copterlab.sim.studies.sweep import sample_flight, sample_values

    base = load_airframe(airframe)
    m = load_mission(mission)
    nominal = parameter_paths(base)
    runs = []
    for i in idx:
        vals, wseed = sample_values(study, i, nominal)
        kw = sample_flight(study, vals, wseed, base=base, mission=m)
        runs.append(mission_run(kw["airframe"], m, controller=study.controller,
                                wind=kw["wind"], gains=kw["gains"],
                                design_airframe=kw["design_airframe"]))
    plan = _plan(runs)
    t0 = time.perf_counter()
    run_plan(plan, threads=threads, log_reference=True)
    t_kernel = time.perf_counter() - t0
    return {"montecarlo_samples_per_s": n / t_batch,
            "montecarlo_speedup_vs_fly_mission": t_single / t_batch,
            "montecarlo_vs_batch_kernel": t_kernel / t_batch,
            "montecarlo_fly_mission_samples_per_s": n / t_single,
            "montecarlo_kernel_samples_per_s": n / t_kernel,
            "montecarlo_n": n, "montecarlo_mission": mission, "montecarlo_wind": wind,
            "montecarlo_backends": sorted({r["backend"] for r in rows})}
