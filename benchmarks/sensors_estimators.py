"""Per-step cost of the sensor and estimator kernels (the loop's sensors and estimator
stages), each timed in a compiled loop over a recorded `path`-like truth.

    python benchmarks/sensors_estimators.py [--steps N]

Prints ns per physics step (1 kHz) for: the sensors stage with each shipped profile,
and each estimator on the pixhawk measurements. Timings are the best of 5 repeats.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from copterlab.estimation import estimator_init, new_estimator_state, pack_estimator  # noqa: E402
from copterlab.estimation.layout import EO_SIZE  # noqa: E402
from copterlab.estimation.registry import estimator_names  # noqa: E402
from copterlab.estimation.step import estimator_step  # noqa: E402
from copterlab.jit import njit  # noqa: E402  (copterlab first: numba's cache folder)
from copterlab.sensors import (  # noqa: E402
    load_profile,
    new_measurements,
    new_sensor_state,
    pack_sensors,
    sensors_replay,
)
from copterlab.sensors.kernels import sensors_step  # noqa: E402
from sensor_helpers import path_truth  # noqa: E402

DT = 1e-3


@njit(cache=True)
def _sensors_loop(X, XD, SP, ss, y):
    for k in range(X.shape[0]):
        sensors_step(k, k * 1e-3, X[k], XD[k], SP, ss, y)
    return y[0]


@njit(cache=True)
def _estimator_loop(X, Y, EP, es, xe, eo):
    for k in range(Y.shape[0]):
        estimator_step(k * 1e-3, X[k], Y[k], EP, es, xe, eo)
    return xe[0]


def _best(fn, reps=5):
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200_000)
    n = ap.parse_args().steps
    _, X, XD = path_truth(n * DT, DT)
    for name in ("ideal", "kk", "kk2", "pixhawk", "pixhawk-lidar"):
        SP = pack_sensors(load_profile(name), dt=DT, seed=1)

        def run(SP=SP):
            _sensors_loop(X, XD, SP, new_sensor_state(SP), new_measurements(SP))

        run()
        print(f"sensors {name:14s} {_best(run) / n * 1e9:8.1f} ns/step")
    p = load_profile("pixhawk")
    SP = pack_sensors(p, dt=DT, seed=1)
    Y, _ = sensors_replay(X, XD, SP, new_sensor_state(SP), new_measurements(SP), 0)
    for kind in estimator_names():
        EP = pack_estimator(kind, SP, p)

        def run(EP=EP):
            es = new_estimator_state()
            estimator_init(EP, es, X[0], 0.0)
            _estimator_loop(X, Y, EP, es, np.zeros(13), np.zeros(EO_SIZE))

        run()
        print(f"estimator {kind:13s} {_best(run) / n * 1e9:8.1f} ns/step (pixhawk)")


if __name__ == "__main__":
    main()
