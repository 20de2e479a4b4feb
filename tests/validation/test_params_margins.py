"""The exported-and-reimported cascade flies like the original: its loop margins
(crossover frequency, phase margin) agree with ``loop_margins`` of the shipped gains
within 5 % on every loop, through both autopilots' files. ArduPilot's PIDs
differentiate the error (copterlab's the measurement), which its file cannot change:
through ArduPilot the reference is the original with that structure, and the
difference it makes to the attitude loops is measured. ArduPilot's own default
tricopter parameters (tests/data/ardupilot) close a stable loop on ``tricopter``."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from copterlab.airframe import load_airframe
from copterlab.control.config import load_gains
from copterlab.control.params import ARDUPILOT, PX4, export_params, import_params, render_params
from copterlab.sim.analyses.margins import loop_margins

DATA = Path(__file__).resolve().parents[1] / "data" / "ardupilot"


def d_on_error(g):
    """The cascade with its rate PIDs differentiating the error, as ArduPilot's do."""
    return replace(g, rate=tuple(replace(p, setpoint_weight_d=1.0) for p in g.rate))


@pytest.fixture(scope="module")
def original():
    out = {}
    for name in ("tricopter", "quad-x-f450"):
        a = load_airframe(name)
        g = load_gains(a)
        out[name] = {"airframe": a, PX4: loop_margins(a, gains=g),
                     ARDUPILOT: loop_margins(a, gains=d_on_error(g))}
    return out


@pytest.mark.parametrize("name", ("tricopter", "quad-x-f450"))
@pytest.mark.parametrize("fmt", (ARDUPILOT, PX4))
def test_reimported_cascade_has_the_same_margins(tmp_path, original, name, fmt):
    a, before = original[name]["airframe"], original[name][fmt]
    res = export_params(a, load_gains(a), fmt=fmt)
    p = tmp_path / "p.param"
    p.write_text(render_params(res))
    r = import_params(a, p)
    after = loop_margins(a, gains=r.gains)
    for m0, m1 in zip(before, after, strict=True):
        assert m1["loop"] == m0["loop"] and m1["closed_loop_stable"]
        for key in ("gain_crossover_rad_s", "phase_margin_deg"):
            assert m1[key] == pytest.approx(m0[key], rel=0.05), (m0["loop"], key)


@pytest.mark.parametrize("name", ("tricopter", "quad-x-f450"))
def test_derivative_on_the_error_changes_the_attitude_loops(original, name):
    """The attitude loops see the derivative of their own command through the rate D:
    phase lead, more margin; the vertical loops, decoupled at hover, are unchanged
    (docs/params.md has the table)."""
    m_px4 = {m["loop"]: m for m in original[name][PX4]}
    m_ap = {m["loop"]: m for m in original[name][ARDUPILOT]}
    for loop in ("attitude_roll", "attitude_pitch"):
        assert m_ap[loop]["phase_margin_deg"] > m_px4[loop]["phase_margin_deg"] + 5.0
    for loop in ("position_d", "velocity_d"):
        assert m_ap[loop]["phase_margin_deg"] == pytest.approx(
            m_px4[loop]["phase_margin_deg"], rel=5e-3)


def test_ardupilot_default_tricopter_parameters_fly():
    """copter.parm + copter-tri.parm as SITL stacks them; the rest firmware defaults."""
    a = load_airframe("tricopter")
    r = import_params(a, [DATA / "copter.parm", DATA / "copter-tri.parm"])
    rep = r.report
    assert rep.frame == {"FRAME_CLASS": 7, "name": "Tri"}
    a_roll = rep.authority["rad_s2_per_unit"]["roll"]
    assert r.gains.rate[0].kp == pytest.approx(0.135 * a_roll)  # ATC_RAT_RLL_P default
    assert {d["param"]: d["source"] for d in rep.not_modelled}["ATC_RAT_YAW_FLTE"] == "file"
    assert "MOT_THST_EXPO" not in [d["param"] for d in rep.defaulted]  # copter.parm's 0.5
    ms = loop_margins(a, gains=r.gains)
    assert all(m["closed_loop_stable"] for m in ms)
    assert all(m["phase_margin_deg"] > 30 for m in ms)
