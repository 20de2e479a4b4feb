"""log.csv and log.parquet: the pyarrow writer and the numpy fallback write the same log,
value for value, and the run folder's summary.json has one writer."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.errors import InputError
from copterlab.io import read_log, read_summary, save_result, stage, write_log
from copterlab.sim import simulate_open_loop
from copterlab.trim import hover_trim


@pytest.fixture(scope="module")
def result():
    a = load_airframe("tricopter")
    tr = hover_trim(a)
    x0 = tr.state(altitude_m=1.0)
    u = np.asarray(tr.inputs, dtype=float).copy()
    u[0] *= 1.02  # off trim: every column moves
    return simulate_open_loop(a, x0, u, 0.5)


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def test_pyarrow_and_numpy_csv_writers_agree_bit_for_bit(result, tmp_path, monkeypatch):
    pytest.importorskip("pyarrow")
    fast = read_log(save_result(result, tmp_path / "arrow", parquet=True) / "log.csv")
    assert (tmp_path / "arrow" / "log.parquet").exists()
    monkeypatch.setitem(sys.modules, "pyarrow.csv", None)  # as if pyarrow were missing
    slow = read_log(save_result(result, tmp_path / "numpy", parquet=True) / "log.csv")
    assert not (tmp_path / "numpy" / "log.parquet").exists()
    assert list(fast) == list(slow) == list(result.columns())
    for name, col in result.columns().items():
        # both writers write round-trip decimals: the same doubles come back
        np.testing.assert_array_equal(_bits(fast[name]), _bits(col), err_msg=name)
        np.testing.assert_array_equal(_bits(slow[name]), _bits(col), err_msg=name)


def test_the_fallback_round_trips_hard_values(tmp_path, monkeypatch):
    """Values that 12 significant digits would change (and nan, inf, subnormals)."""
    monkeypatch.setitem(sys.modules, "pyarrow.csv", None)
    rng = np.random.default_rng(7)
    v = np.concatenate([rng.standard_normal(200) * 10.0 ** rng.integers(-30, 30, 200),
                        [0.1, 1 / 3, 2 / 3, np.pi, 1e-310, -0.0, np.inf, -np.inf, np.nan,
                         np.nextafter(1.0, 2.0), 1.0 - 2**-53, 123456789.123456789]])
    cols = {"time_s": np.arange(v.size, dtype=float), "pos_n_m": v}
    back = read_log(write_log(cols, tmp_path))
    np.testing.assert_array_equal(_bits(back["pos_n_m"]), _bits(v))


def test_parquet_log_holds_the_columns_exactly(result, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    save_result(result, tmp_path, parquet=True)
    table = pq.read_table(tmp_path / "log.parquet")
    assert table.column_names == list(result.columns())
    for name, col in result.columns().items():
        np.testing.assert_array_equal(table.column(name).to_numpy(), col, err_msg=name)
    assert not list(tmp_path.glob("*.part"))  # written under .part names, then renamed


def test_save_result_writes_the_summary_once(result, tmp_path):
    save_result(result, tmp_path / "a")
    assert read_summary(tmp_path / "a") == json.loads(json.dumps(result.summary()))
    save_result(result, tmp_path / "b", summary={"mine": np.float64(1.5)})
    assert read_summary(tmp_path / "b") == {"mine": 1.5}
    assert read_summary(tmp_path / "nothing-here") == {}


def test_stage_leaves_nothing_half_written(tmp_path):
    out = tmp_path / "run"
    stage(lambda d: (d / "old.txt").write_text("old"), out)

    def broken(d):
        (d / "new.txt").write_text("half")
        raise OSError("disk full")

    with pytest.raises(InputError, match="cannot write the folder .disk full."):
        stage(broken, out)  # one line naming the folder, not a traceback
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]  # the old folder is kept
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no temporary folder left
    stage(lambda d: (d / "new.txt").write_text("new"), out)
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]  # replaced whole


def test_a_flight_with_its_logs_imports_no_plotting_or_pandas(tmp_path):
    """The CLI's `fly --no-plots` path stays lazy: matplotlib, plotly and pandas are
    not imported by flying a mission and writing log.csv, log.parquet and the summary."""
    code = (
        "import sys\n"
        "from copterlab.airframe import load_airframe\n"
        "from copterlab.io import save_result\n"
        "from copterlab.missions import load_mission\n"
        "from copterlab.sim.flights.flight import fly_mission\n"
        "f = fly_mission(load_airframe('tricopter'), load_mission('hover'))\n"
        f"save_result(f.result, {str(tmp_path)!r}, summary=f.summary(), parquet=True)\n"
        "print(sorted(m for m in ('pandas', 'matplotlib', 'plotly', 'scipy.optimize')\n"
        "             if m in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_the_cli_fly_no_plots_imports_no_plotting_or_pandas(tmp_path):
    """`copterlab fly --no-plots` itself (the command, its progress bar and its printed
    summary, not only the library calls above) imports no plotting library nor pandas."""
    code = (
        "import sys\n"
        "from copterlab.cli import main\n"
        "sys.argv = ['copterlab', 'fly', 'hover', '--no-plots', '--out', "
        f"{str(tmp_path / 'r')!r}]\n"
        "try:\n"
        "    main()\n"
        "except SystemExit as e:\n"
        "    code = e.code\n"
        "print(code, sorted(m for m in ('pandas', 'matplotlib', 'plotly')"
        " if m in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "0 []"
    assert (tmp_path / "r" / "summary.json").is_file()
    assert not (tmp_path / "r" / "report.html").exists()
