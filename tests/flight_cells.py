"""One cell of the flight matrix (:mod:`copterlab.sim.flights.matrix`) flown through the real
CLI entry, ``copterlab fly … --no-plots --json --out DIR``, and checked: its exit
status against :func:`~copterlab.sim.flights.matrix.expected_exit`, a traceback, a refusal's
one line, and the run folder it leaves. Used by tests/validation/test_flight_matrix.py
and benchmarks/flight_matrix.py (which puts tests/ on its path)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import traceback
from pathlib import Path

from copterlab.sim.flights.matrix import Cell, expected_exit

LOG_CSV, SUMMARY_JSON = "log.csv", "summary.json"


def run_folder_problem(folder: Path) -> str | None:
    """None when ``folder`` holds a non-empty log.csv and a summary.json that parses as
    a JSON object; else what is wrong with it."""
    if not folder.is_dir():
        return "no run folder"
    missing = [n for n in (LOG_CSV, SUMMARY_JSON) if not (folder / n).is_file()]
    if missing:
        return f"missing {', '.join(missing)}"
    if (folder / LOG_CSV).stat().st_size == 0:
        return f"empty {LOG_CSV}"
    try:
        summary = json.loads((folder / SUMMARY_JSON).read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        return f"{SUMMARY_JSON} does not parse ({exc})"
    if not isinstance(summary, dict):
        return f"{SUMMARY_JSON} is not an object"
    return None


def _invoke(args: list[str], use_subprocess: bool, timeout_s: float):
    """(exit status, stdout, stderr, the traceback's last frame and line or None)."""
    if use_subprocess:
        p = subprocess.run([sys.executable, "-m", "copterlab", *args], capture_output=True,
                           text=True, timeout=timeout_s)
        tb = None
        if "Traceback" in p.stderr:
            lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
            frames = [ln.strip() for ln in lines if ln.strip().startswith("File ")]
            tb = f"{frames[-1] if frames else '?'}: {lines[-1].strip()}"
        return p.returncode, p.stdout, p.stderr, tb
    from typer.testing import CliRunner

    from copterlab.cli import app

    r = CliRunner().invoke(app, args)
    tb = None
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        last = traceback.extract_tb(r.exc_info[2])[-1]
        tb = (f"{last.filename}:{last.lineno} in {last.name}: "
              f"{type(r.exception).__name__}: {r.exception}")
    elif "Traceback" in r.stderr:
        tb = r.stderr.strip().splitlines()[-1]
    return r.exit_code, r.stdout, r.stderr, tb


def fly_cell(cell: Cell, out: Path, *, use_subprocess: bool = False,
             timeout_s: float = 3600.0) -> dict:
    """Fly ``cell`` into the run folder ``out`` (which must not exist) and return its
    record: the cell, exit status and the expected ones, pass/fail and the failed
    requirements, wall time, traceback (None: none), the refusal's line, and the
    folder's state ("complete", "absent" — right for a refusal, nothing half-written —
    or what is wrong with it), with ``ok`` when all of it is as it should be."""
    exp = expected_exit(cell.mission, cell.airframe, cell.board, cell.controller, cell.wind)
    args = [*cell.cli_args(), "--no-plots", "--json", "--out", str(out)]
    t0 = time.perf_counter()
    code, stdout, stderr, tb = _invoke(args, use_subprocess, timeout_s)
    wall = time.perf_counter() - t0
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    rec = dict(mission=cell.mission, airframe=cell.airframe, board=cell.board,
               controller=cell.controller, wind=cell.wind, exit=code,
               expected=sorted(exp.codes), reason=exp.reason, wall_s=wall, traceback=tb,
               stderr=lines[-3:], passed=None, exit_status=None, failed=None,
               sim_time_s=None, flight_time_s=None)
    if code == 2:
        rec["refusal"] = lines[0] if lines else ""
        rec["one_line"] = len(lines) == 1 and lines[0].startswith("copterlab: ")
        rec["folder"] = "absent" if not out.exists() else "left behind by a refusal"
    else:
        problem = run_folder_problem(out)
        rec["folder"] = problem or "complete"
        if problem is None:
            s = json.loads((out / SUMMARY_JSON).read_text(encoding="utf-8"))
            rec.update(passed=s.get("passed"), exit_status=s.get("exit_status"),
                       sim_time_s=s.get("sim_time_s"), flight_time_s=s.get("flight_time_s"),
                       failed=[r["name"] for r in s.get("requirements", [])
                               if not r.get("passed")])
        try:
            json.loads(stdout)
            rec["json_stdout"] = True
        except ValueError:
            rec["json_stdout"] = False
    rec["folder_ok"] = rec["folder"] in ("complete", "absent")
    rec["ok"] = (tb is None and code in exp.codes and rec["folder_ok"]
                 and (code != 2 or (rec["one_line"] and exp.needle is not None
                                    and exp.needle in rec["refusal"])))
    return rec
