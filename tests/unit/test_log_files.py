"""log.csv and log.parquet: the pyarrow writer and the numpy fallback write the same log."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.sim import simulate_open_loop
from copterlab.sim.core import read_log
from copterlab.trim import hover_trim


@pytest.fixture(scope="module")
def result():
    a = load_airframe("tricopter")
    tr = hover_trim(a)
    x0 = tr.state(altitude_m=1.0)
    u = np.asarray(tr.inputs, dtype=float).copy()
    u[0] *= 1.02  # off trim: every column moves
    return simulate_open_loop(a, x0, u, 0.5)


def test_pyarrow_and_numpy_csv_writers_agree(result, tmp_path, monkeypatch):
    pytest.importorskip("pyarrow")
    fast = read_log(result.save(tmp_path / "arrow", parquet=True) / "log.csv")
    assert (tmp_path / "arrow" / "log.parquet").exists()
    monkeypatch.setitem(sys.modules, "pyarrow.csv", None)  # as if pyarrow were missing
    slow = read_log(result.save(tmp_path / "numpy", parquet=True) / "log.csv")
    assert not (tmp_path / "numpy" / "log.parquet").exists()
    assert list(fast) == list(slow) == list(result.columns())
    for name, col in result.columns().items():
        np.testing.assert_array_equal(fast[name], col, err_msg=name)  # round-trip decimals
        np.testing.assert_allclose(slow[name], col, rtol=1e-11, atol=1e-300, err_msg=name)


def test_parquet_log_holds_the_columns_exactly(result, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    result.save(tmp_path, parquet=True)
    table = pq.read_table(tmp_path / "log.parquet")
    assert table.column_names == list(result.columns())
    for name, col in result.columns().items():
        np.testing.assert_array_equal(table.column(name).to_numpy(), col, err_msg=name)


def test_a_flight_with_its_logs_imports_no_plotting_or_pandas(tmp_path):
    """The CLI's `fly --no-plots` path stays lazy: matplotlib, plotly and pandas are
    not imported by flying a mission and writing log.csv, log.parquet and the summary."""
    code = (
        "import sys\n"
        "from copterlab.airframe import load_airframe\n"
        "from copterlab.missions import load_mission\n"
        "from copterlab.sim.flight import fly_mission\n"
        "f = fly_mission(load_airframe('tricopter'), load_mission('hover'))\n"
        f"f.result.save({str(tmp_path)!r}, parquet=True)\n"
        "print(sorted(m for m in ('pandas', 'matplotlib', 'plotly', 'scipy.optimize')\n"
        "             if m in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
