"""The flight matrix's covering subset flown through the CLI (issue 28, "the matrix flown").

Every built-in mission, preset, board, controller and wind is flown at least once
(``copterlab.sim.flights.matrix.covering_cells``: a greedy cover, `endurance` once, on the
preset of shortest endurance) with ``--no-plots``, in this process through the CLI's
own entry, and each cell must end with its expected exit status
(``copterlab.sim.flights.matrix.expected_exit``), print no traceback, and leave a complete run
folder (log.csv, a summary.json that parses), or, refused, one line and no folder. The
whole matrix: ``python benchmarks/flight_matrix.py`` (docs/missions.md "The flight
matrix", where this subset's cost is stated).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from copterlab.airframe import load_airframe
from copterlab.budget import compute_budget
from copterlab.sim.flights import matrix
from flight_cells import fly_cell

COVER = matrix.covering_cells()
FACTORS = ("mission", "airframe", "board", "controller", "wind")
ALL = {"mission": matrix.missions(), "airframe": matrix.airframes(),
       "board": matrix.boards(), "controller": matrix.controllers(), "wind": matrix.WINDS}
KK_BOARDS = ("kk", "kk2")  # a pilot's boards: a gyro (kk2: and an accelerometer) only


def _expected(c: matrix.Cell) -> matrix.Expected:
    return matrix.expected_exit(c.mission, c.airframe, c.board, c.controller, c.wind)


def _slow(c: matrix.Cell):
    """The endurance flight is minutes of simulated hover: the quick tier leaves it."""
    return pytest.param(c, id=c.label, marks=[pytest.mark.slow] if c.mission == "endurance"
                        and not _expected(c).refused else [])


def test_the_factors_are_the_cli_s() -> None:
    assert set(ALL["mission"]) == {"hover", "path", "circle", "endurance"}
    assert ALL["board"] == ("ideal", "kk", "kk2", "pixhawk", "pixhawk-lidar", "pixhawk-rtk")
    assert set(ALL["controller"]) == {"pid", "lqr"}
    assert len(ALL["airframe"]) >= 6 and "tricopter-yang2014" in ALL["airframe"]
    assert len(matrix.cells()) == 4 * len(ALL["airframe"]) * 6 * 2 * 2


def test_the_refusals_are_the_documented_ones() -> None:
    """Refused (exit 2) exactly where docs/missions.md says: the KK boards on every
    mission (no GPS nor height sensor: a position mission needs a pilot), and
    `endurance` on an airframe without propulsion data; everything else flies, and
    in calm air on the true state passes."""
    for c in matrix.cells():
        e = _expected(c)
        no_battery = c.mission == "endurance" and not load_airframe(c.airframe).has_propulsion
        assert e.refused == (c.board in KK_BOARDS or no_battery), c.label
        if e.refused:
            assert e.needle == ("--sensors" if c.board in KK_BOARDS else "propulsion")
        else:
            assert 2 not in e.codes and e.reason
        if c.board == "ideal" and c.wind == "calm" and not e.refused:
            assert e.codes == {0}, c.label


def test_the_subset_covers_every_value_cheaply() -> None:
    assert 6 <= len(COVER) <= 12 and len(set(COVER)) == len(COVER)
    flown = [c for c in COVER if not _expected(c).refused]
    for f in FACTORS:
        assert {getattr(c, f) for c in COVER} == set(ALL[f]), f
    flyable = {f: {getattr(c, f) for c in matrix.cells() if not _expected(c).refused}
               for f in FACTORS}
    for f in FACTORS:
        assert {getattr(c, f) for c in flown} == flyable[f], f
    assert {_expected(c).needle for c in COVER if _expected(c).refused} == {
        "--sensors", "propulsion"}
    # endurance flown once, on the preset whose battery lasts least
    endurance = [c for c in flown if c.mission == "endurance"]
    shortest = min((a for a in ALL["airframe"] if load_airframe(a).has_propulsion),
                   key=lambda a: compute_budget(load_airframe(a)).flight_time_min)
    assert [c.airframe for c in endurance] == [shortest]


@pytest.mark.parametrize("cell", [_slow(c) for c in COVER])
def test_a_covering_cell_flies_as_expected(cell: matrix.Cell, tmp_path: Path) -> None:
    out = tmp_path / "run"
    rec = fly_cell(cell, out)
    assert rec["traceback"] is None, rec["traceback"]
    assert rec["exit"] in rec["expected"], (rec["exit"], rec["stderr"])
    assert rec["folder_ok"], rec["folder"]
    if rec["exit"] == 2:
        assert rec["one_line"] and _expected(cell).needle in rec["refusal"], rec["stderr"]
        assert not out.exists() and list(tmp_path.iterdir()) == []
    else:
        assert rec["json_stdout"] and rec["sim_time_s"] > 0
        assert rec["passed"] == (rec["exit"] == 0)
        if rec["exit"] in (0, 1):
            assert bool(rec["failed"]) == (rec["exit"] == 1), rec["failed"]
    assert rec["ok"]


@pytest.mark.parametrize("board", KK_BOARDS)
@pytest.mark.parametrize("mission", matrix.missions())
def test_a_kk_board_is_refused_on_every_mission(mission: str, board: str,
                                                tmp_path: Path) -> None:
    """Hover too: every built-in mission holds a position. Refused in one line naming
    --sensors, before the run folder is made."""
    rec = fly_cell(matrix.Cell(mission, "tricopter", board, "pid", "calm"), tmp_path / "run")
    assert rec["exit"] == 2 and rec["traceback"] is None
    assert rec["one_line"] and rec["refusal"].startswith(f"copterlab: --sensors {board}:")
    assert "GPS" in rec["refusal"] and rec["folder"] == "absent"
