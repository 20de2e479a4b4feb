"""Bad input to simulate_batch and ``copterlab bench``: one clear InputError (exit 2 from
the CLI) before anything is set up, compiled or allocated."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.errors import InputError
from copterlab.missions.reference import hold_reference


@pytest.fixture(scope="module")
def tri():
    return load_airframe("tricopter")


@pytest.fixture
def no_setup(monkeypatch):
    """Fail the test if the batch gets as far as building its arrays (trim, packing)."""
    import copterlab.sim.loop.batch as batch
    import copterlab.sim.loop.batch_plan as batch_plan

    def boom(*a, **k):
        raise AssertionError("validation let bad input through to the setup")

    monkeypatch.setattr(batch_plan, "_setup", boom)
    monkeypatch.setattr(batch, "run_plan", boom)
    return batch


@pytest.mark.parametrize("n", [0, -3, 2.5, True, "10"])
def test_bad_n(tri, no_setup, n):
    with pytest.raises(InputError, match="^n: "):
        no_setup.simulate_batch(tri, "hover", n=n)


def test_unknown_override_name_suggests(tri, no_setup):
    with pytest.raises(InputError, match=r"unknown name 'mass_kgs'.*did you mean mass_kg"):
        no_setup.simulate_batch(tri, "hover", n=3, overrides={"mass_kgs": np.ones(3)})


def test_control_overrides_need_pid(tri, no_setup):
    with pytest.raises(InputError, match="need the pid controller"):
        no_setup.simulate_batch(tri, "hover", n=2, controller="lqr",
                                overrides={"control.rate.roll.kp": np.ones(2)})


@pytest.mark.parametrize("value", [np.ones(4), np.ones((3, 1)), 1.0, np.ones(2)])
def test_mismatched_lengths(tri, no_setup, value):
    with pytest.raises(InputError, match=r"overrides\['thrust_coeff_scale'\]: needs one value "
                       r"per vehicle \(length 3\)"):
        no_setup.simulate_batch(tri, "hover", n=3, overrides={"mass_kg": np.ones(3),
                                                               "thrust_coeff_scale": value})


@pytest.mark.parametrize(("name", "values", "rule"), [
    ("mass_kg", [1.0, -1.0], "> 0"),
    ("thrust_coeff_scale", [1.0, 0.0], "> 0"),
    ("control.att_kp.0", [-1.0, 1.0], ">= 0"),
    ("x0_offset.pos_n_m", [np.nan, 0.0], "finite"),
    ("wind.seed", [1.5, 2.0], "whole numbers"),
])
def test_bad_values(tri, no_setup, name, values, rule):
    with pytest.raises(InputError, match=rule):
        no_setup.simulate_batch(tri, "hover", n=2, overrides={name: np.array(values)})


def test_inertia_must_stay_positive_definite(tri, no_setup):
    with pytest.raises(InputError, match="vehicle 1 is not positive definite"):
        no_setup.simulate_batch(tri, "hover", n=2, overrides={
            "inertia_kg_m2.0.0": np.array([0.02, 1e-9])})


def test_request_that_does_not_fit(tri, no_setup):
    with pytest.raises(InputError, match=r"n = 100000 vehicles need about .* more than"):
        no_setup.simulate_batch(tri, "hover", n=100_000, max_memory_bytes=10_000_000)
    # logs of a hold reference are sized before anything is built too
    rp = hold_reference(np.zeros(13))
    with pytest.raises(InputError, match="with logs every 1 steps"):
        no_setup.simulate_batch(tri, rp, n=1000, duration_s=100.0, log_every=1,
                                max_memory_bytes=10**9)


def test_other_arguments(tri, no_setup):
    rp = hold_reference(np.zeros(13))
    with pytest.raises(InputError, match="duration_s: needed"):
        no_setup.simulate_batch(tri, rp, n=2)
    with pytest.raises(InputError, match="not a whole number of dt"):
        no_setup.simulate_batch(tri, rp, n=2, duration_s=0.0015)
    with pytest.raises(InputError, match="log_every"):
        no_setup.simulate_batch(tri, "hover", n=2, log_every=0)
    with pytest.raises(InputError, match="threads"):
        no_setup.simulate_batch(tri, "hover", n=2, threads=0)
    with pytest.raises(InputError, match="controller"):
        no_setup.simulate_batch(tri, "hover", n=2, controller="mpc")


def test_override_names_documented(tri):
    from copterlab.sim.loop import batch
    from copterlab.sim.loop.batch_patch import override_names

    names = override_names(tri)
    for must in ("mass_kg", "inertia_kg_m2.0.0", "inertia_kg_m2.2.2", "thrust_coeff_scale",
                 "control.rate.roll.kp", "control.att_kp.2", "control.vel.down.kp",
                 "x0_offset.pos_n_m", "x0_offset.vel_d_m_s", "wind.seed"):
        assert must in names
    for name in names:  # the module docstring documents every family of names
        stem = name.split(".")[0]
        assert stem in batch.__doc__, name


def test_bench_cli_bad_input_is_one_line_exit_2():
    r = subprocess.run([sys.executable, "-m", "copterlab", "bench", "--n-batch", "0", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("copterlab: n: "), r.stderr


def test_bench_reports_every_key_from_one_run():
    """The keys docs/performance.md quotes, from a small run (values are timings: only
    their consistency is checked, never their size)."""
    r = subprocess.run([sys.executable, "-m", "copterlab", "bench", "--n-batch", "8",
                        "--batch-duration", "0.05", "--repeat", "1", "--study-samples", "3",
                        "--json"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in ("single_steps_per_s", "single_realtime_factor", "batched_vehicle_steps_per_s",
                "n_batch", "compile_s", "machine", "cli_fly_hover_s", "cli_fly_hover_min_s"):
        assert key in d, key
    assert d["n_batch"] == 8 and d["batch_status"] == {"ok": 8}
    assert d["single_realtime_factor"] == pytest.approx(d["single_steps_per_s"] * d["dt_s"])
    assert d["single_steps_per_s"] == pytest.approx(d["single_steps"] / d["single_wall_s"])
    assert 0 < d["cli_fly_hover_min_s"] <= d["cli_fly_hover_s"]
    assert d["cli_fly_hover_runs"] == 3
    # the study's three timings of the same 3 samples
    assert d["montecarlo_n"] == 3 and d["montecarlo_backends"] == ["batch"]
    assert d["montecarlo_speedup_vs_fly_mission"] == pytest.approx(
        d["montecarlo_samples_per_s"] / d["montecarlo_fly_mission_samples_per_s"])
    assert d["montecarlo_vs_batch_kernel"] == pytest.approx(
        d["montecarlo_samples_per_s"] / d["montecarlo_kernel_samples_per_s"])
    # the cold first fly, in a fresh cache folder: it compiled, and compiling is part of
    # its process's wall time
    assert 0 < d["cold_compile_s"] < d["cold_fly_s"]
