"""The robustness study's reduction and its input checks (sim/studies/robustness.py,
`copterlab robustness`): the kept range around the nominal from a pass map, the first
failing scale beyond each end, the box of both ranges; bad scales and controllers
refused with one line, exit 2, before any flight."""

from __future__ import annotations

import subprocess
import sys

import pytest

from copterlab.errors import InputError
from copterlab.sim.studies.robustness import check_scales, kept_ranges


def _rows(grid):
    """Result rows of a pass map (mass outer, inertia inner, as the sweep orders them)."""
    flat = [p for row in grid for p in row]
    return [{"sample": i, "passed": p} for i, p in enumerate(flat)]


def test_kept_ranges_read_the_run_around_the_nominal():
    ms = (0.7, 0.85, 1.0, 1.15, 1.3)
    js = (0.5, 1.0, 2.0)
    grid = [[False, False, False],   # 0.7
            [False, True, True],     # 0.85
            [True, True, True],      # 1.0
            [True, True, False],     # 1.15
            [False, True, False]]    # 1.3: passes again, but not joined to the nominal
    r = kept_ranges(_rows(grid), ms, js)
    assert r["mass"] == {"kept": True, "low": 0.85, "high": 1.3, "fails_below": 0.7,
                         "fails_above": None}
    assert r["inertia"] == {"kept": True, "low": 0.5, "high": 2.0, "fails_below": None,
                            "fails_above": None}
    assert r["box_passes"] is False  # (0.85, 0.5) and (1.15, 2.0) fail
    assert r["pass_map"] == grid


def test_a_gap_ends_the_range_and_a_failing_nominal_keeps_none():
    ms = (0.8, 0.9, 1.0, 1.1, 1.2)
    r = kept_ranges(_rows([[True], [False], [True], [True], [False]]), ms, (1.0,))
    assert (r["mass"]["low"], r["mass"]["fails_below"]) == (1.0, 0.9)
    assert (r["mass"]["high"], r["mass"]["fails_above"]) == (1.1, 1.2)
    assert r["box_passes"] is True
    r = kept_ranges(_rows([[True], [False], [True]]), (0.9, 1.0, 1.1), (1.0,))
    assert r["mass"]["kept"] is False and r["box_passes"] is None


def test_scales_are_checked():
    assert check_scales([1.2, 1.0, 0.8, 1.0], "--mass-scale") == (0.8, 1.0, 1.2)
    with pytest.raises(InputError, match="--mass-scale: the scales must include 1"):
        check_scales([0.9, 1.1], "--mass-scale")
    with pytest.raises(InputError, match="--inertia-scale: -1.0: a scale factor must be"):
        check_scales([1.0, -1.0], "--inertia-scale")


@pytest.mark.parametrize("args, line", [
    (["--mass-scale", "0.9"], "copterlab: --mass-scale: the scales must include 1"),
    (["--inertia-scale", "0", "--inertia-scale", "1"],
     "copterlab: --inertia-scale: 0.0: a scale factor must be a finite number > 0"),
    (["--controller", "mpc"], "copterlab: --controller: unknown controller 'mpc'"),
])
def test_cli_refuses_bad_input_in_one_line(args, line, tmp_path):
    r = subprocess.run([sys.executable, "-m", "copterlab", "robustness", "hover", "--out",
                        str(tmp_path / "r"), *args], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(line), r.stderr
    assert not (tmp_path / "r").exists()
