"""Studies at batch speed: every sample of a study flown on the batch kernel gives the
row the per-sample path (one fly_mission a sample) gives, value for value."""

from __future__ import annotations

import math

import pytest

from copterlab.sim.studies.run import evaluate_samples
from copterlab.sim.studies.study_batch import evaluate_samples_batched
from copterlab.sim.studies.sweep import Study

CASES = [
    # calm, PID, tricopter: plant, propulsion and gain paths, a short mission
    Study(airframe="tricopter", mission="hover", controller="pid", seed=3, n=4,
          vary=(("mass_kg", "±10%"), ("rotors.3.thrust_coeff", "±5%"),
                ("control.rate.roll.kp", "±20%"), ("propulsion.battery.capacity_mah", "±10%"))),
    # turbulent, LQR, quad: the wind seed differs per sample
    Study(airframe="quad-x-f450", mission="hover", controller="lqr", seed=5, n=3,
          wind="light", vary=(("mass_kg", "±10%"), ("inertia_scale", "±20%"))),
    # re-tuned per sample, a servo path, the path mission in turbulence
    Study(airframe="tricopter", mission="path", controller="pid", seed=7, n=2, retune=True,
          wind="light", vary=(("mass_kg", "±10%"), ("servos.tail.rate_max_rad_s", "±20%"))),
]


def _same(a: dict, b: dict) -> bool:
    return all((isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k]))
               or a[k] == b[k] for k in a)


@pytest.mark.parametrize("study", CASES, ids=["calm-pid-tri", "light-lqr-quad",
                                              "retune-path-tri"])
def test_batched_rows_equal_the_per_sample_rows(study):
    idx = list(range(study.n))
    batched = evaluate_samples_batched(study, idx, threads=2)
    single = evaluate_samples(study.to_json(), idx, backend="per-sample")
    assert [r["backend"] for r in batched] == ["batch"] * study.n
    for b, s in zip(batched, single, strict=True):
        b = {k: v for k, v in b.items() if k != "backend"}
        s = {k: v for k, v in s.items() if k != "backend"}
        assert set(b) == set(s)
        assert _same(b, s), {k: (b[k], s[k]) for k in b if b[k] != s[k]}
        assert any(k.startswith("metric.") for k in b)  # requirements were judged
    # the samples differ: the variations act
    metrics = [tuple(v for k, v in r.items() if k.startswith("metric.")) for r in batched]
    assert len(set(metrics)) == study.n


def test_invalid_samples_and_small_groups_are_reported_per_row():
    study = Study(airframe="tricopter", mission="hover", seed=1, n=6,
                  vary=(("mass_kg", "normal(0,1)"),))  # some sample masses go negative
    idx = list(range(6))
    rows = evaluate_samples_batched(study, idx, threads=1)
    invalid = [r for r in rows if r["exit_status"].startswith("invalid sample")]
    assert invalid and len(invalid) < 6
    assert all(r["backend"] == "none" and r["passed"] is False for r in invalid)
    assert all(r["backend"] == "batch" for r in rows if r not in invalid)
    # a group below min_batch flies one fly_mission a sample, with the same rows
    alone = evaluate_samples_batched(study, idx, threads=1, min_batch=10)
    for a, b in zip(alone, rows, strict=True):
        assert a["backend"] == ("none" if b in invalid else "fly_mission")
        assert {k: v for k, v in a.items() if k != "backend"} == \
            {k: v for k, v in b.items() if k != "backend"}
