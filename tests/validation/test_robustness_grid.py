"""The robustness study flown (slow tier): `copterlab robustness path` on tricopter, PID,
a 2 × 1 grid. At 1.8 × the nominal mass (2.7 kg) the tricopter does not leave the ground
(measured: the hover altitude error stays 0.90 m, the thrust limit), so the kept mass
range is the nominal alone, with 1.8 named as the first failure; the summary is on disk."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def test_robustness_grid_on_tricopter(tmp_path):
    out = tmp_path / "rob"
    r = subprocess.run([sys.executable, "-m", "copterlab", "robustness", "path",
                        "--controller", "pid", "--mass-scale", "1", "--mass-scale", "1.8",
                        "--inertia-scale", "1", "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    pid = s["controllers"]["pid"]
    assert pid["pass_map"] == [[True], [False]]
    assert pid["mass"] == {"kept": True, "low": 1.0, "high": 1.0, "fails_below": None,
                           "fails_above": 1.8}
    assert pid["inertia"]["kept"] and pid["box_passes"] is True
    assert json.loads((out / "summary.json").read_text())["controllers"]["pid"]["mass"] \
        == pid["mass"]
    assert (out / "pid" / "results.parquet").is_dir()
