"""The flight matrix: every built-in mission × preset × board × controller × wind flown
through ``copterlab fly … --no-plots --json --out DIR``, each cell's exit status checked
against copterlab.sim.flights.matrix.expected_exit, its stderr for a traceback and its run
folder for log.csv and a summary.json that parses (docs/missions.md "The flight
matrix").

    python benchmarks/flight_matrix.py [--missions hover,path] [--airframes a,b]
        [--boards ideal,pixhawk] [--controllers pid] [--winds calm] [--covering]
        [--subprocess] [--jobs N] [--out results.json] [--markdown]
    python benchmarks/flight_matrix.py --from-json a.json [b.json ...] --markdown

By default each cell is flown in this process through the CLI's own entry (typer's
CliRunner on ``copterlab.cli.app``: the compiled kernels stay loaded, a warm cell takes
well under a second); ``--subprocess`` runs ``python -m copterlab`` for each cell
instead, the truer test of "no traceback" at a few seconds of start-up a cell.
``--jobs N`` flies N cells at a time (worker processes). ``--covering``: only the CI
subset (copterlab.sim.flights.matrix.covering_cells). ``--out`` writes the records as JSON
after every cell (``--resume`` skips the cells it already holds). Exit status 1 when
any cell is not as expected (a traceback, an incomplete folder, an unexpected status).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from copterlab.sim.flights import matrix  # noqa: E402
from copterlab.sim.flights.matrix import Cell  # noqa: E402
from flight_cells import fly_cell  # noqa: E402

# the requirements' short names in the table
SHORT = {"hover_altitude_error_max": "alt", "hover_altitude_error_rms": "alt-rms",
         "cross_track_error": "track", "yaw_error": "yaw", "touchdown_speed": "td",
         "landing_drift": "drift", "circle_radius_error": "radius",
         "circle_speed_error": "speed", "ground_contact_before_landing": "contact",
         "max_tilt": "tilt", "battery_reserve": "battery", "mission_completed": "done"}
KEY = ("mission", "airframe", "board", "controller", "wind")


def _fly_one(cell: Cell, root: str, use_subprocess: bool) -> dict:
    out = Path(root) / cell.label.replace("/", "_")
    return fly_cell(cell, out, use_subprocess=use_subprocess)


def fly_all(todo: list[Cell], *, jobs: int, use_subprocess: bool, root: Path,
            done: list[dict], out_json: Path | None) -> list[dict]:
    rows = list(done)

    def record(rec: dict) -> None:
        rows.append(rec)
        flag = "" if rec["ok"] else "   <-- " + (
            f"traceback {rec['traceback']}" if rec["traceback"] else
            f"folder: {rec['folder']}" if not rec["folder_ok"] else
            f"expected {rec['expected']}")
        print(f"[{len(rows)}/{len(todo) + len(done)}] {'/'.join(rec[k] for k in KEY)}: "
              f"exit {rec['exit']} {rec['wall_s']:.1f} s{flag}", flush=True)
        if out_json is not None:
            out_json.write_text(json.dumps(rows, indent=1))

    if jobs <= 1:
        for c in todo:
            record(_fly_one(c, str(root), use_subprocess))
        return rows
    pool = (ThreadPoolExecutor(jobs) if use_subprocess else
            ProcessPoolExecutor(jobs, mp_context=get_context("spawn")))
    with pool:
        futs = [pool.submit(_fly_one, c, str(root), use_subprocess) for c in todo]
        for f in as_completed(futs):
            record(f.result())
    return rows


def _status(r: dict) -> str:
    s = str(r["exit"])
    if r["exit"] == 1 and r.get("failed"):
        s += " " + ",".join(SHORT.get(n, n) for n in r["failed"])
    elif r["exit"] not in (0, 1, 2) and r.get("exit_status"):
        s += f" {r['exit_status']}"
    if r["traceback"]:
        s += " **traceback**"
    if not r["folder_ok"]:
        s += f" **folder: {r['folder']}**"
    if r["exit"] not in r["expected"]:
        s += f" **≠ {'/'.join(map(str, r['expected']))}**"
    return s


def markdown(rows: list[dict]) -> str:
    """The summary, then a row per (mission, airframe, board) with a column per
    controller and wind; rows alike on every preset are written once ("every preset")."""
    n = len(rows)
    codes = Counter(r["exit"] for r in rows)
    tbs = sum(1 for r in rows if r["traceback"])
    bad_folders = sum(1 for r in rows if not r["folder_ok"])
    unexpected = [r for r in rows if r["exit"] not in r["expected"]]
    flown = [r for r in rows if r["exit"] != 2]
    total = sum(r["wall_s"] for r in rows)
    sim = sum(r["sim_time_s"] or 0.0 for r in rows)
    out = [f"{n} cells: {len(flown)} flown, {codes.get(2, 0)} refused; exit status "
           + ", ".join(f"{k}: {v}" for k, v in sorted(codes.items()))
           + f". {total:.0f} s of wall time ({sim:.0f} s simulated); {tbs} tracebacks, "
           f"{bad_folders} incomplete run folders, {len(unexpected)} statuses other than "
           "expected.", ""]
    cols = [(c, w) for c in dict.fromkeys(r["controller"] for r in rows)
            for w in dict.fromkeys(r["wind"] for r in rows)]
    by = {tuple(r[k] for k in KEY): r for r in rows}
    presets = list(dict.fromkeys(r["airframe"] for r in rows))
    out.append("| mission | airframe | board | " + " | ".join(f"{c} {w}" for c, w in cols)
               + " |")
    out.append("|---|---|---|" + "---|" * len(cols))
    for m in dict.fromkeys(r["mission"] for r in rows):
        for b in dict.fromkeys(r["board"] for r in rows):
            line = {}
            for a in presets:
                line[a] = [_status(by[(m, a, b, c, w)]) if (m, a, b, c, w) in by else "—"
                           for c, w in cols]
            same = len(presets) > 1 and all(v == line[presets[0]] for v in line.values())
            for a in ([presets[0]] if same else presets):
                out.append(f"| {m} | {'every preset' if same else a} | {b} | "
                           + " | ".join(line[a]) + " |")
    out += ["", "Failed requirements: " + ", ".join(f"{v} = {k}" for k, v in SHORT.items())
            + "."]
    return "\n".join(out)


def _csv(s: str | None, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    if s is None:
        return allowed
    vals = tuple(v.strip() for v in s.split(",") if v.strip())
    bad = [v for v in vals if v not in allowed]
    if bad:
        raise SystemExit(f"flight_matrix: --{what}: unknown {', '.join(bad)} "
                         f"(one of {', '.join(allowed)})")
    return vals


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--missions")
    ap.add_argument("--airframes")
    ap.add_argument("--boards")
    ap.add_argument("--controllers")
    ap.add_argument("--winds")
    ap.add_argument("--covering", action="store_true", help="only the CI subset")
    ap.add_argument("--subprocess", action="store_true",
                    help="python -m copterlab for each cell")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", type=Path, help="records as JSON (rewritten after each cell)")
    ap.add_argument("--resume", action="store_true", help="skip the cells --out holds")
    ap.add_argument("--keep", type=Path, help="keep the run folders here")
    ap.add_argument("--markdown", action="store_true", help="print docs/missions.md's table")
    ap.add_argument("--from-json", type=Path, nargs="+", help="tables of earlier --out files")
    a = ap.parse_args(argv)
    if a.from_json:
        rows = [r for f in a.from_json for r in json.loads(f.read_text())]
    else:
        todo = matrix.cells(
            missions_=_csv(a.missions, matrix.missions(), "missions"),
            airframes_=_csv(a.airframes, matrix.airframes(), "airframes"),
            boards_=_csv(a.boards, matrix.boards(), "boards"),
            controllers_=_csv(a.controllers, matrix.controllers(), "controllers"),
            winds=_csv(a.winds, matrix.WINDS, "winds"))
        if a.covering:
            keep = set(todo)
            todo = [c for c in matrix.covering_cells() if c in keep]
        done: list[dict] = []
        if a.resume and a.out is not None and a.out.is_file():
            done = json.loads(a.out.read_text())
            have = {tuple(r[k] for k in KEY) for r in done}
            todo = [c for c in todo if (c.mission, c.airframe, c.board, c.controller,
                                        c.wind) not in have]
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="flight-matrix-") as tmp:
            root = a.keep if a.keep is not None else Path(tmp)
            root.mkdir(parents=True, exist_ok=True)
            rows = fly_all(todo, jobs=a.jobs, use_subprocess=a.subprocess, root=root,
                           done=done, out_json=a.out)
        print(f"{len(todo)} cells in {time.perf_counter() - t0:.0f} s of wall time "
              f"(jobs {a.jobs}, {'subprocess' if a.subprocess else 'in-process'})",
              flush=True)
    order = {c: i for i, c in enumerate(matrix.cells())}
    rows.sort(key=lambda r: order.get(Cell(*(r[k] for k in KEY)), len(order)))
    if a.markdown:
        print(markdown(rows))
    bad = [r for r in rows if not r["ok"]]
    for r in bad:
        print("not as expected:", "/".join(r[k] for k in KEY), f"exit {r['exit']}",
              r["traceback"] or r["folder"], file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
