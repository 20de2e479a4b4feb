"""Monte Carlo and sweeps: reproducibility across chunking and backends, resume after
interruption (client and worker), bad input (issue: Monte Carlo and Dask)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pq = pytest.importorskip("pyarrow.parquet")

from copterlab.errors import InputError  # noqa: E402
from copterlab.missions import load_mission  # noqa: E402
from copterlab.sim.studies.run import run_study  # noqa: E402
from copterlab.sim.studies.sweep import (  # noqa: E402
    Study,
    parse_grid,
    parse_spec,
    parse_vary,
    sample_values,
)

STUDY = Study(airframe="quad-x-f450", mission="circle", seed=7, n=4, wind="light",
              vary=parse_vary(["mass_kg=±10%", "control.rate.roll.kp=normal(0,2)",
                               "propulsion.propeller.thrust_coeff_ct=uniform(-0.005,0.005)"]))


def _rows(out: Path) -> list[dict]:
    return sorted(pq.read_table(out / "results.parquet").to_pylist(), key=lambda r: r["sample"])


def test_spec_forms() -> None:
    assert parse_spec("±10%", "k") == ("pct", 0.1, 0.0)
    assert parse_spec("+-2.5%", "k") == ("pct", 0.025, 0.0)
    assert parse_spec("normal(0,0.1)", "k") == ("normal", 0.0, 0.1)
    assert parse_spec("uniform(-1,2)", "k") == ("uniform", -1.0, 2.0)
    for bad in ("10%", "normal(1)", "uniform(2,1)", "±150%", "gauss(0,1)"):
        with pytest.raises(InputError):
            parse_spec(bad, "k")
    assert parse_grid(["mass_kg=1:2:3"]) == (("mass_kg", (1.0, 1.5, 2.0)),)


def test_samples_depend_only_on_seed_and_index() -> None:
    nominal = {"mass_kg": 1.0, "control.rate.roll.kp": 30.0,
               "propulsion.propeller.thrust_coeff_ct": 0.11}
    a = [sample_values(STUDY, i, nominal) for i in range(4)]
    assert a[2] == sample_values(STUDY, 2, nominal)  # no hidden generator state
    assert len({v[0]["mass_kg"] for v in a}) == 4
    assert all(0.9 <= v[0]["mass_kg"] <= 1.1 for v in a)
    assert all(0.105 <= v[0]["propulsion.propeller.thrust_coeff_ct"] <= 0.115 for v in a)


def test_unknown_path_suggests_the_closest() -> None:
    with pytest.raises(InputError, match="did you mean mass_kg"):
        run_study(Study(airframe="tricopter", mission="path", n=2,
                        vary=(("mas_kg", "±10%"),)), Path("/nonexistent/never"))


def test_rows_identical_across_chunking_and_dask(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    a = run_study(STUDY, tmp_path / "a", chunk_size=1)
    run_study(STUDY, tmp_path / "b", chunk_size=3)
    c = run_study(STUDY, tmp_path / "c", chunk_size=2, scheduler="local")
    ra, rb, rc = _rows(tmp_path / "a"), _rows(tmp_path / "b"), _rows(tmp_path / "c")
    assert len(ra) == 4 and ra == rb == rc
    assert a.summary()["success_rate"] == c.summary()["success_rate"]
    assert {r["sample"] for r in ra} == {0, 1, 2, 3}
    # the varied parameters really changed the flights
    assert len({r["metric.circle_radius_error"] for r in ra}) == 4


def _cli(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "copterlab", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_client_killed_then_resumed_gives_the_same_table(tmp_path: Path) -> None:
    args = ["montecarlo", "circle", "--airframe", "quad-x-f450", "--n", "6", "--chunk", "1",
            "--vary", "mass_kg=±10%", "--seed", "3", "--json"]
    ref = _cli(*args, "--out", str(tmp_path / "ref"))
    assert ref.wait(timeout=600) == 0, ref.stderr.read()
    out = tmp_path / "cut"
    p = _cli(*args, "--out", str(out))
    deadline = time.time() + 600
    while time.time() < deadline:
        if len(list((out / "results.parquet").glob("chunk-*.parquet"))) >= 2:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=60)
    done = len(list((out / "results.parquet").glob("chunk-*.parquet")))
    assert 2 <= done < 6, done
    r = _cli(*args, "--out", str(out), "--resume")
    assert r.wait(timeout=600) == 0, r.stderr.read()
    s = json.loads(r.stdout.read())
    assert s["reused"] == done and s["computed"] == 6 - done
    assert _rows(out) == _rows(tmp_path / "ref")


def test_worker_killed_mid_run_loses_no_sample(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    from copterlab.sim.studies import run

    study = Study(airframe="quad-x-f450", mission="circle", seed=5, n=6,
                  vary=parse_vary(["mass_kg=±5%"]))
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    killed = []

    real = run._dask_client

    def client_of_this_cluster(scheduler):
        return distributed.Client(cluster), None  # the test owns (and closes) the cluster

    run._dask_client = client_of_this_cluster
    try:
        def progress(done: int, total: int) -> None:
            if done >= 1 and not killed:
                pid = list(client_pids(cluster))[0]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        res = run_study(study, tmp_path / "w", chunk_size=1, scheduler="x", progress=progress)
    finally:
        run._dask_client = real
        cluster.close()
    assert killed
    rows = _rows(tmp_path / "w")
    assert [r["sample"] for r in rows] == list(range(6)) and res.n_computed == 6
    ref = run_study(study, tmp_path / "ref", chunk_size=2)
    assert rows == sorted(ref.rows, key=lambda r: r["sample"])


def client_pids(cluster) -> list[int]:
    pids = []
    for w in cluster.workers.values():
        proc = getattr(w, "process", None)
        pid = getattr(proc, "pid", None) if proc is not None else None
        if pid:
            pids.append(pid)
    return pids


@pytest.mark.parametrize("args, needle", [
    (["montecarlo", "path", "--n", "0"], "--n"),
    (["montecarlo", "path", "--vary", "nosuch=±1%"], "unknown parameter"),
    (["montecarlo", "path", "--vary", "mass_kg=lots"], "--vary"),
    (["montecarlo", "path", "--n", "2", "--scheduler", "tcp://127.0.0.1:9"], "--scheduler"),
    (["sweep", "path", "--grid", "mass_kg=1:2"], "--grid"),
])
def test_bad_input_exit_2(tmp_path: Path, args, needle: str) -> None:
    p = _cli(*args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert p.wait(timeout=600) == 2
    err = p.stderr.read()
    assert needle in err and "Traceback" not in err
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1


def test_sweep_grid_is_full_factorial(tmp_path: Path) -> None:
    study = Study(airframe="quad-x-f450", mission="circle",
                  grid=parse_grid(["mass_kg=1.3:1.5:2", "control.rate.roll.kp=25:35:2"]))
    res = run_study(study, tmp_path / "s", chunk_size=3)
    rows = _rows(tmp_path / "s")
    combos = {(r["param.mass_kg"], r["param.control.rate.roll.kp"]) for r in rows}
    assert combos == {(a, b) for a in (1.3, 1.5) for b in (25.0, 35.0)}
    assert res.summary()["n_samples"] == 4
    assert np.isfinite([r["metric.circle_radius_error"] for r in rows]).all()


# --- the controller of a sample (issue 13 item 1) ---------------------------------------
NOMINAL_STUDY = Study(airframe="quad-x-f450", mission="circle", seed=11, n=2,
                      vary=parse_vary(["mass_kg=±10%", "inertia_scale=±20%",
                                       "control.rate.roll.kp=normal(0,2)"]))


def test_a_varied_sample_flies_the_nominal_controller() -> None:
    from copterlab.airframe import load_airframe
    from copterlab.sim.flights.flight import fly_mission
    from copterlab.sim.loop.paths import parameter_paths
    from copterlab.sim.studies.run import evaluate_samples
    from copterlab.sim.studies.sweep import sample_flight

    base = load_airframe(NOMINAL_STUDY.airframe)
    vals, wseed = sample_values(NOMINAL_STUDY, 0, parameter_paths(base))
    assert abs(vals["mass_kg"] / base.mass_kg - 1.0) > 1e-3  # the sample's mass differs
    kw = sample_flight(NOMINAL_STUDY, vals, wseed)
    assert kw["airframe"].mass_kg == vals["mass_kg"]
    assert kw["design_airframe"].mass_kg == base.mass_kg
    assert kw["design_airframe"].mass.inertia_kg_m2 == base.mass.inertia_kg_m2
    # the varied control.* gain is the sample's, on the nominal airframe
    assert kw["gains"].rate[0].kp == vals["control.rate.roll.kp"]
    f = fly_mission(kw.pop("airframe"), load_mission("circle"), **kw)
    assert f.info["controller_info"]["design_mass_kg"] == base.mass_kg
    assert f.info["airframe_info"]["mass_kg"] == vals["mass_kg"]
    # the study's row is that flight
    row = evaluate_samples(NOMINAL_STUDY.to_json(), [0])[0]
    for r in f.requirements:
        assert row[f"metric.{r.name}"] == r.value


def test_retune_redesigns_the_controller_on_the_sample() -> None:
    import dataclasses

    from copterlab.airframe import load_airframe
    from copterlab.sim.flights.flight import fly_mission
    from copterlab.sim.loop.paths import parameter_paths
    from copterlab.sim.studies.run import evaluate_samples
    from copterlab.sim.studies.sweep import sample_flight

    study = dataclasses.replace(NOMINAL_STUDY, retune=True)
    base = load_airframe(study.airframe)
    vals, wseed = sample_values(study, 0, parameter_paths(base))
    kw = sample_flight(study, vals, wseed)
    assert kw["design_airframe"] is kw["airframe"]
    f = fly_mission(kw.pop("airframe"), load_mission("circle"), **kw)
    assert f.info["controller_info"]["design_mass_kg"] == vals["mass_kg"]
    nominal = evaluate_samples(NOMINAL_STUDY.to_json(), [0])[0]
    retuned = evaluate_samples(study.to_json(), [0])[0]
    metrics = [k for k in nominal if k.startswith("metric.")]
    assert metrics and any(nominal[k] != retuned[k] for k in metrics)


@pytest.mark.parametrize("retune", [False, True])
def test_replay_reproduces_the_row(tmp_path: Path, retune: bool) -> None:
    args = ["montecarlo", "circle", "--airframe", "quad-x-f450", "--n", "2", "--seed", "4",
            "--vary", "mass_kg=±10%", "--vary", "inertia_scale=±20%", "--wind", "light",
            "--json", "--out", str(tmp_path / "mc")] + (["--retune"] if retune else [])
    p = _cli(*args)
    assert p.wait(timeout=600) == 0, p.stderr.read()
    assert json.loads((tmp_path / "mc" / "study.json").read_text())["retune"] is retune
    row = _rows(tmp_path / "mc")[1]
    r = _cli("fly", "--replay", f"{tmp_path / 'mc'}:1", "--json", "--no-plots",
             "--out", str(tmp_path / "replay"))
    # exit 0 when the row passed, 1 when it failed its requirements (with rotor
    # aerodynamics the light-turbulence circle's 1 cm/s touchdown can fail)
    assert r.wait(timeout=600) == (0 if row["passed"] else 1), r.stderr.read()
    s = json.loads(r.stdout.read())
    assert s["airframe_info"]["mass_kg"] == row["param.mass_kg"]
    from copterlab.airframe import load_airframe

    nominal_mass = load_airframe("quad-x-f450").mass_kg
    assert s["controller_info"]["design_mass_kg"] == (row["param.mass_kg"] if retune
                                                      else nominal_mass)
    for req in s["requirements"]:
        assert req["value"] == row[f"metric.{req['name']}"], req["name"]
    assert s["passed"] == row["passed"]


def test_a_study_folder_from_before_the_retune_flag_replays_re_tuned(tmp_path: Path) -> None:
    """study.json files written before --retune existed were flown with the controller
    redesigned on each sample; their replay must fly them that way."""
    from copterlab.sim.studies.sweep import replay_values

    d = json.loads(NOMINAL_STUDY.to_json())
    del d["retune"]
    (tmp_path / "study.json").write_text(json.dumps({**d, "chunk_size": 25}))
    study, _, _ = replay_values(tmp_path, 1)
    assert study.retune is True
    (tmp_path / "study.json").write_text(json.dumps({**d, "retune": False}))
    assert replay_values(tmp_path, 1)[0].retune is False
