"""Fuzzing the ULog reader: a real log cut anywhere or with bytes overwritten is either
read (a summary, with warnings) or refused with a copterlab error — never another
exception — and ``flight_data`` on it gives finite samples where it marks them used."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("pyulog")

from copterlab.errors import CopterlabError  # noqa: E402
from copterlab.io.ulog_read import flight_data, log_info  # noqa: E402

pytestmark = [pytest.mark.fuzz, pytest.mark.filterwarnings("ignore::RuntimeWarning")]

N_ULOG_BYTES = 40
LOG = Path(__file__).resolve().parents[1] / "data" / "ulog" / "sample_log_small.ulg"
DATA = LOG.read_bytes()


@settings(max_examples=max(1, int(N_ULOG_BYTES * float(os.environ.get(
    "COPTERLAB_FUZZ_SCALE", "1")))), deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, len(DATA)),
       flips=st.lists(st.tuples(st.integers(0, len(DATA) - 1), st.integers(0, 255)),
                      max_size=8))
def test_cut_or_damaged_logs_read_or_raise_one_error(tmp_path_factory, cut, flips):
    b = bytearray(DATA[:cut])
    for pos, val in flips:
        if pos < len(b):
            b[pos] = val
    path = tmp_path_factory.mktemp("ulog") / "damaged.ulg"
    path.write_bytes(bytes(b))
    try:
        info = log_info(path)
    except CopterlabError as exc:
        assert "\n" not in str(exc)
        return
    assert {"vehicle_type", "duration_s", "topics", "phases"} <= set(info)
    try:
        fl = flight_data(path, n_motors=4)
    except CopterlabError as exc:
        assert "\n" not in str(exc)
        return
    used = np.hstack([fl.accel_b, fl.alpha_b, fl.quat_wb, fl.omega_b, fl.vel_w])[fl.use]
    assert np.all(np.isfinite(used))
