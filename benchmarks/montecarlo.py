"""Monte Carlo at batch speed: one 200-sample ``path`` study (mass ±10 %, light
turbulence) run three ways in one sitting — the batch backend in this process, the
per-sample backend (one ``fly_mission`` a sample) in this process, and the per-sample
backend on ``--scheduler local`` (a Dask LocalCluster, two worker processes) — with the
rows of all three compared for equality.

    python benchmarks/montecarlo.py [--n 200]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from collections import Counter
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200)
    args = ap.parse_args()
    from copterlab.sim.studies.run import run_study
    from copterlab.sim.studies.study_batch import evaluate_samples_batched
    from copterlab.sim.studies.sweep import Study

    study = Study(airframe="tricopter", mission="path", wind="light", seed=2026, n=args.n,
                  vary=(("mass_kg", "±10%"),))
    evaluate_samples_batched(study, [0, 1])  # compile or load the cache
    out = {}
    rows = {}
    tmp = Path(tempfile.mkdtemp())
    try:
        for name, kw in (("batch", {"backend": "batch"}),
                         ("per-sample", {"backend": "per-sample"}),
                         ("per-sample, --scheduler local",
                          {"backend": "per-sample", "scheduler": "local"})):
            t0 = time.perf_counter()
            r = run_study(study, tmp / name.replace(" ", "_").replace(",", ""),
                          chunk_size=25, **kw)
            wall = time.perf_counter() - t0
            out[name] = {"wall_s": wall, "samples_per_s": args.n / wall,
                         "success_rate": r.summary()["success_rate"],
                         "exit_status": dict(Counter(row["exit_status"][:80]
                                                     for row in r.rows))}
            rows[name] = sorted(({k: v for k, v in row.items() if k != "backend"}
                                 for row in r.rows), key=lambda x: x["sample"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    base = out["batch"]["samples_per_s"]
    for name in out:
        out[name]["batch_over_this"] = base / out[name]["samples_per_s"]
    out["rows_equal"] = rows["batch"] == rows["per-sample"] == rows["per-sample, --scheduler local"]
    out["load_average"] = os.getloadavg()
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
