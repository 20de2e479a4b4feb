"""The HTML report of a run folder (layer 10).

``write_report(run_dir)`` writes ``report.html``: one self-contained file (no network
needed to open it) with the verdict, the requirements table, the airframe and the
controller, interactive plotly figures (plotly is a main dependency; the vendored partial
plotly.js bundle inlined once, every trace decimated to what a screen shows) and the
PNG figures of :func:`copterlab.plots.plot_run` embedded as data URIs (those the
interactive figures show again are linked, not embedded).

``plots`` and ``report`` are both layer 10, so this module does not call ``plot_run``:
the command that flies or replays a run (:func:`copterlab.tasks.flights.rebuild_run`)
draws the PNGs first and passes them in (or leaves them in the run folder, where they
are found by name). The run folder is read through :mod:`copterlab.io`, its columns
found with :func:`copterlab.logschema.layout`.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from copterlab import logschema as ls
from copterlab.errors import InputError
from copterlab.htmlpage import BASE_CSS, figure_html, write_document
from copterlab.htmlpage import escape as _e
from copterlab.io import LOG_CSV, read_log, read_summary, segment_edges, summary_segments
from copterlab.missions.metrics import tracking_errors, unwrapped_yaw

REPORT_NAME = "report.html"
# the plotly.js bundle inlined in the page: npm's plotly.js-basic-dist-min, this version
PLOTLY_BUNDLE = "plotly-basic.min.js"
PLOTLY_JS_VERSION = "4.1.1"
# points a time-series trace: the min and max of each of 600 time buckets, about 1.7 px
# each of the report's time axis (about 1 000 px wide in the 1 200 px page)
MAX_TRACE_POINTS = 1200
MAX_PATH_POINTS = 1000  # points a trajectory view's trace (a half-width panel)
_REF_POS = ls.REFERENCE[0:3]  # the reference position's columns, north, east, down
# static figures whose content the interactive ones show (position, attitude, rotor
# speeds and servo angles, battery voltage, tracking errors): linked, not embedded again
SHOWN_INTERACTIVELY = ("position.png", "attitude.png", "actuators.png", "battery.png",
                       "tracking.png")

# figures of plot_run, in report order, with their captions
FIGURES: tuple[tuple[str, str], ...] = (
    ("trajectory_3d.png", "3D trajectory (east, north, altitude; equal scale) with the "
                          "reference"),
    ("position.png", "North, east and altitude against time, each with its reference"),
    ("attitude.png", "Roll, pitch and yaw (ZYX Euler, degrees) with the reference attitude"),
    ("actuators.png", "Rotor speeds (commands dotted) and servo angles"),
    ("battery.png", "Battery voltage, currents and charge used"),
    ("tracking.png", "Tracking errors: position, horizontal and cross-track, altitude, yaw"),
)

_CSS = BASE_CSS + """
.verdict-banner { font-size: 1.3em; font-weight: bold; padding: 0.4em 0.8em;
                  display: inline-block; border-radius: 4px; }
.verdict-banner.pass { background: #e3f5e3; color: #126b12; }
.verdict-banner.fail { background: #fde4e4; color: #b00020; }
.plot { width: 100%; min-height: 500px; }
.columns { display: flex; flex-wrap: wrap; gap: 2em; }
"""


def _fmt(v) -> str:
    """A value for a table cell (plain text, escaped by the caller)."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else str(v)
    if isinstance(v, list | tuple):
        return ", ".join(_fmt(x) for x in v)
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True, default=str)
    return str(v)


def _num_class(v) -> str:
    return ' class="num"' if isinstance(v, int | float) and not isinstance(v, bool) else ""


def _kv_table(info: dict, table_id: str) -> str:
    if not info:
        return '<p class="meta">not recorded</p>'
    rows = "".join(f"<tr><th>{_e(k)}</th><td{_num_class(v)}>{_e(_fmt(v))}</td></tr>"
                   for k, v in info.items())
    return f'<table id="{table_id}">{rows}</table>'


_SENSE_SIGN = {"<=": "≤", ">=": "≥"}


def _requirements_table(reqs: list) -> str:
    """The requirements with their sense: a value passes when it is ≤ (an error, a speed)
    or ≥ (a clearance, a charge) its limit; a summary.json from before the ``sense``
    field gets each check's own (:func:`copterlab.missions.requirements.sense_of`)."""
    from copterlab.missions.requirements import sense_of

    head = ("<tr><th>requirement</th><th>result</th><th>value</th><th>sense</th>"
            "<th>limit</th><th>unit</th><th>detail</th></tr>")
    rows = []
    for r in reqs:
        if not isinstance(r, dict):
            continue
        ok = bool(r.get("passed"))
        cls = "pass" if ok else "fail"
        value, limit = r.get("value"), r.get("limit")
        sense = r.get("sense") or sense_of(str(r.get("name", "")))
        rows.append(
            f'<tr class="{cls}"><td class="name">{_e(r.get("name", ""))}</td>'
            f'<td class="verdict">{"PASS" if ok else "FAIL"}</td>'
            f'<td class="value{" num" if _num_class(value) else ""}">{_e(_fmt(value))}</td>'
            f'<td class="sense" title="passed when the value is {_e(sense)} the limit">'
            f'{_e(_SENSE_SIGN.get(sense, sense))}</td>'
            f'<td class="limit{" num" if _num_class(limit) else ""}">{_e(_fmt(limit))}</td>'
            f'<td class="unit">{_e(r.get("unit") or "–")}</td>'
            f'<td class="detail">{_e(r.get("detail") or "")}</td></tr>')
    if not rows:
        rows.append('<tr><td colspan="7">no requirements recorded</td></tr>')
    return f'<table id="requirements"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'


def _run_table(s: dict) -> str:
    keys = ("mission", "airframe", "controller", "exit_status", "sim_time_s",
            "flight_time_s", "flight_wall_s", "compile_s", "wall_time_s", "run_dir")
    return _kv_table({k: s[k] for k in keys if k in s}, "run")


def _num(v) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _times_line(s: dict) -> str:
    """'40.4 s simulated in 1.21 s, after 38.0 s compiling the flight kernels (first run
    only)' from a summary's times (the parts it has); '' without any."""
    sim, wall = _num(s.get("sim_time_s")), _num(s.get("wall_time_s"))
    comp, own = _num(s.get("compile_s")), _num(s.get("flight_wall_s"))
    if own is None and wall is not None:
        own = wall - (comp or 0.0)
    if sim is None or own is None:
        return ""
    line = f"{sim:.1f} s simulated in {own:.2f} s of wall time"
    if comp:
        line += f", after {comp:.1f} s compiling the flight kernels (first run only)"
    return f'<p class="meta" id="times">{_e(line)}</p>'


def _finite(cols: dict, name: str) -> bool:
    return name in cols and bool(np.any(np.isfinite(cols[name])))


def _time_buckets(t: np.ndarray, n_buckets: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(start row, row count) of each of ``n_buckets`` equal spans of time covering ``t``
    (a sorted time axis), or None when ``t`` cannot be split so (not increasing)."""
    span = float(t[-1] - t[0]) if t.size else 0.0
    if not (math.isfinite(span) and span > 0.0) or np.any(np.diff(t) < 0.0):
        return None
    b = np.minimum(((t - t[0]) * (n_buckets / span)).astype(np.int64), n_buckets - 1)
    counts = np.bincount(b, minlength=n_buckets)
    return np.concatenate(([0], np.cumsum(counts)[:-1])), counts


def _bucket_extremes(y: np.ndarray, starts: np.ndarray,
                     counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row of the minimum and row of the maximum of ``y`` in each non-empty bucket (the
    first such row; non-finite values count as neither)."""
    full = counts > 0
    s, c = starts[full], counts[full]
    rows = np.arange(y.size)
    out = []
    for vals, reduce in ((np.where(np.isfinite(y), y, np.inf), np.minimum),
                         (np.where(np.isfinite(y), y, -np.inf), np.maximum)):
        ext = np.repeat(reduce.reduceat(vals, s), c)
        out.append(np.minimum.reduceat(np.where(vals == ext, rows, y.size), s))
    return out[0], out[1]


def _stride(n: int, max_points: int) -> np.ndarray:
    """Every k-th of ``n`` rows and the last, at most ``max_points`` (a time axis that
    is not increasing cannot be bucketed by time)."""
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.r_[np.arange(0, n, -(-n // (max_points - 1))), n - 1])


def _f32(y: np.ndarray) -> np.ndarray:
    """float32 for the page (half the bytes of float64), non-finite values as gaps."""
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.asarray(y, dtype=np.float32)
    return np.where(np.isfinite(out), out, np.float32(np.nan))


def minmax_decimate(t: np.ndarray, ys: dict[str, np.ndarray], max_points: int
                    ) -> tuple[dict, dict[str, np.ndarray]]:
    """Each series of ``ys`` (on the time axis ``t``) cut to at most ``max_points``
    points for drawing, keeping its peaks.

    The flight time is split into ``max_points // 2`` equal buckets; each series keeps
    its minimum and its maximum in each bucket, in the order they happened, drawn at
    the bucket's quarter and three-quarter times. So every series shares one uniform
    time grid (returned as plotly's ``{"x0", "dx"}``, no time array to store) and every
    peak keeps its exact value, drawn inside the bucket it happened in (less than three
    quarters of a bucket from its time; a bucket is a pixel or two of the report's time
    axis). Logs of ``max_points`` rows or fewer are returned whole (``{"x": t}``).
    Values are float32, non-finite ones NaN (drawn as gaps).
    """
    n_buckets = max(1, max_points // 2)
    buckets = _time_buckets(t, n_buckets) if t.size > max_points else None
    if buckets is None:
        idx = _stride(t.size, max_points)
        return {"x": t[idx]}, {k: _f32(y[idx]) for k, y in ys.items()}
    starts, counts = buckets
    width = float(t[-1] - t[0]) / n_buckets
    full = np.repeat(counts > 0, 2)
    out = {}
    for k, y in ys.items():
        lo, hi = _bucket_extremes(y, starts, counts)
        pair = np.empty(2 * lo.size, dtype=np.int64)
        pair[0::2], pair[1::2] = np.minimum(lo, hi), np.maximum(lo, hi)
        series = np.full(2 * n_buckets, np.nan, dtype=np.float32)
        series[full] = _f32(y[pair])
        out[k] = series
    return {"x0": float(t[0]) + 0.25 * width, "dx": 0.5 * width}, out


def path_indices(t: np.ndarray, coords: Sequence[np.ndarray], max_points: int) -> np.ndarray:
    """Rows of a trajectory kept for drawing, at most ``max_points``: the first and last
    row, and in each of equal buckets of time the rows of the minimum and maximum of
    every coordinate (so no excursion of the path is cut off)."""
    n = t.size
    if n <= max_points:
        return np.arange(n)
    n_buckets = max(1, (max_points - 2) // (2 * len(coords)))
    buckets = _time_buckets(t, n_buckets)
    if buckets is None:
        return _stride(n, max_points)
    keep = [np.array([0, n - 1])]
    for y in coords:
        keep += list(_bucket_extremes(y, *buckets))
    return np.unique(np.concatenate(keep))


def _template():
    """plotly's default look, layout only (its per-trace-type defaults are 4 kB of
    colour scales this page does not use)."""
    import plotly.graph_objects as go
    import plotly.io as pio

    return go.layout.Template(layout=pio.templates["plotly"].layout)


def _trajectory_figure(c: dict[str, np.ndarray]):
    """The flown path and its reference in two 2-D views: the plan (east–north, equal
    metres, a map seen from above) and the side view (north–altitude)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=1, cols=2, horizontal_spacing=0.08,
                        subplot_titles=("plan: east–north (equal metres)",
                                        "side: north–altitude"))
    t = c[ls.TIME]
    paths = [("vehicle", ls.POS_NED, {"width": 2, "color": "#636efa"})]
    if all(_finite(c, k) for k in _REF_POS):
        paths.append(("reference", _REF_POS,
                      {"width": 1.5, "dash": "dash", "color": "black"}))
    for name, (kn, ke, kd), line in paths:
        idx = path_indices(t, [c[kn], c[ke], c[kd]], MAX_PATH_POINTS)
        n, e, alt = _f32(c[kn][idx]), _f32(c[ke][idx]), _f32(-c[kd][idx])
        for col, (x, y) in enumerate(((e, n), (n, alt)), start=1):
            fig.add_trace(go.Scatter(x=x, y=y, mode="lines", name=name, line=line,
                                     legendgroup=name, showlegend=col == 1),
                          row=1, col=col)
    n, e, alt = c[ls.POS_NED[0]], c[ls.POS_NED[1]], -c[ls.POS_NED[2]]
    for name, i, colour in (("start", 0, "green"), ("end", -1, "red")):
        for col, (x, y) in enumerate(((e, n), (n, alt)), start=1):
            fig.add_trace(go.Scatter(x=_f32(x[[i]]), y=_f32(y[[i]]), mode="markers",
                                     name=name, legendgroup=name, showlegend=col == 1,
                                     marker={"color": colour, "size": 8}), row=1, col=col)
    fig.update_xaxes(title_text="east (m)", row=1, col=1)
    fig.update_yaxes(title_text="north (m)", scaleanchor="x", scaleratio=1, row=1, col=1)
    fig.update_xaxes(title_text="north (m)", row=1, col=2)
    fig.update_yaxes(title_text="altitude (m)", row=1, col=2)
    fig.update_layout(height=520, margin={"l": 60, "r": 20, "t": 50, "b": 50},
                      title="trajectory", template=_template())
    return fig


Panel = tuple[str, list[tuple[str, np.ndarray, dict | None]]]  # title, (name, y, line)


def ring_spans(c: dict[str, np.ndarray]) -> list[tuple[float, float]]:
    """The time spans (first, last sample) where some rotor's vortex-ring model weight
    (``rotor{n}_vrs``) is > 0; none for a log without those columns."""
    t = c[ls.TIME]
    names = [k for k in c if (d := ls.describe(k)) is not None
             and d.spec.template == ls.VORTEX_RING]
    if not names or t.size == 0:
        return []
    on = np.zeros(t.size, dtype=bool)
    for k in names:
        on |= np.nan_to_num(c[k]) > 0.0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(np.int8), [0]))))
    return [(float(t[a]), float(t[b - 1])) for a, b in zip(edges[::2], edges[1::2],
                                                            strict=True)]


def _time_figure(t: np.ndarray, panels: list[Panel], segments: list,
                 spans: list[tuple[float, float]] = ()):
    """Panels on one shared time axis, every trace min/max-decimated onto one time grid
    (:func:`minmax_decimate`), the segment boundaries as faint lines across them all,
    and ``spans`` (the vortex-ring state, :func:`ring_spans`) shaded."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    series = {(r, name): y for r, (_, traces) in enumerate(panels) for name, y, _ in traces}
    grid, ys = minmax_decimate(t, series, MAX_TRACE_POINTS)
    fig = make_subplots(rows=len(panels), cols=1, shared_xaxes=True, vertical_spacing=0.04,
                        subplot_titles=[title for title, _ in panels])
    for r, (_, traces) in enumerate(panels):
        for name, _, line in traces:
            fig.add_trace(go.Scatter(**grid, y=ys[(r, name)], name=name, mode="lines",
                                     line=line), row=r + 1, col=1)
    fig.update_layout(shapes=[
        {"type": "line", "xref": "x", "yref": "paper", "x0": x, "x1": x, "y0": 0, "y1": 1,
         "line": {"color": "rgba(120,120,120,0.35)", "width": 1}, "layer": "below"}
        for x in segment_edges(segments)] + [
        {"type": "rect", "xref": "x", "yref": "paper", "x0": a, "x1": b, "y0": 0, "y1": 1,
         "fillcolor": "rgba(214,39,40,0.12)", "line": {"width": 0}, "layer": "below",
         "name": "vortex-ring state"} for a, b in spans])
    fig.update_xaxes(title_text="time (s)", row=len(panels), col=1)
    fig.update_layout(height=60 + 230 * len(panels),
                      margin={"l": 60, "r": 20, "t": 40, "b": 40},
                      hovermode="x unified", template=_template())
    return fig


_REF_LINE = {"dash": "dash", "width": 1}


def _state_panels(c: dict[str, np.ndarray]) -> list[Panel]:
    """Position, attitude, rotor speeds, servo angles and battery voltage."""
    lay = ls.layout(c)
    pos = []
    for name, col, rcol, sign in zip(("north", "east", "altitude"), ls.POS_NED, _REF_POS,
                                     (1.0, 1.0, -1.0), strict=True):
        pos.append((name, sign * c[col], None))
        if _finite(c, rcol):
            pos.append((f"{name} ref", sign * c[rcol], _REF_LINE))
    yaw, ref_yaw = unwrapped_yaw(c)
    att = [(name, np.degrees(y), None)
           for name, y in (("roll", c[ls.EULER[0]]), ("pitch", c[ls.EULER[1]]), ("yaw", yaw))]
    if ref_yaw is not None:
        att.append(("yaw ref", np.degrees(ref_yaw), _REF_LINE))
    panels = [("position (m)", pos), ("attitude (deg)", att),
              ("rotor speed (rad/s)", [(f"rotor {i}", c[ls.name(ls.ROTOR_SPEED, n=i)], None)
                                       for i in range(1, lay.n_rotors + 1)])]
    if lay.servos:
        panels.append(("servo angle (deg)", [
            (f"{sv} servo", np.degrees(c[ls.name(ls.SERVO_ANGLE, servo=sv)]), None)
            for sv in lay.servos]))
    if _finite(c, ls.BATTERY_V):
        panels.append(("battery voltage (V)", [("battery", c[ls.BATTERY_V], None)]))
    return panels


def _tracking_panels(c: dict[str, np.ndarray]) -> list[Panel]:
    """The tracking errors of :func:`copterlab.missions.metrics.tracking_errors`."""
    err = tracking_errors(c)
    horiz = [("horizontal |error|", err["horizontal_m"], None)]
    if "cross_track_m" in err:
        horiz.append(("cross-track (right +)", err["cross_track_m"], None))
    panels = [("|position error| (m)", [("|position error|", err["position_m"], None)]),
              ("horizontal error (m)", horiz),
              ("altitude error (m)", [("altitude error", err["altitude_m"], None)])]
    if "yaw_rad" in err:
        panels.append(("yaw error (deg)", [("yaw error", np.degrees(err["yaw_rad"]), None)]))
    return panels


_BOUND_LINE = {"dash": "dot", "width": 1, "color": "rgba(90,90,90,0.7)"}


def _estimation_panels(c: dict[str, np.ndarray]) -> list[Panel]:
    """A run with sensors (docs/sensors.md): each position axis true against estimated
    with the estimate's ±3σ, the attitude true against estimated, the innovations of the
    GPS position and the barometer, and the test ratios (above 1: rejected)."""
    panels: list[Panel] = []
    for k, (name, sign) in enumerate((("north", 1.0), ("east", 1.0), ("altitude", -1.0))):
        est = sign * c[ls.EST_POS_NED[k]]
        sd = c[ls.EST_SD[k]]
        panels.append((f"{name}: true, estimated ±3σ (m)", [
            ("true", sign * c[ls.POS_NED[k]], None), ("estimated", est, None),
            ("+3σ", est + 3.0 * sd, _BOUND_LINE), ("−3σ", est - 3.0 * sd, _BOUND_LINE)]))
    att = []
    for k, name in enumerate(("roll", "pitch")):
        att += [(f"{name}", np.degrees(c[ls.EULER[k]]), None),
                (f"{name} estimated", np.degrees(c[ls.EST_EULER[k]]), _REF_LINE)]
    panels.append(("attitude: true, estimated (deg)", att))
    panels.append(("innovations (m)", [
        (n.removeprefix("innov_").removesuffix("_m").replace("_", " "), c[n], None)
        for n in (*ls.INNOVATION[0:3], ls.INNOVATION[6], ls.INNOVATION[8]) if _finite(c, n)]))
    panels.append(("test ratios (> 1: rejected)", [
        (n.removeprefix("test_").replace("_", " "), c[n], None) for n in ls.TEST_RATIO
        if _finite(c, n)]))
    return panels


def plotly_bundle() -> str:
    """The vendored plotly.js distribution bundle (``plotly.js-basic-dist-min``: the
    scatter, bar and pie traces; see ``vendor/plotly/README.md``)."""
    from importlib import resources

    return (resources.files("copterlab") / "vendor" / "plotly" / PLOTLY_BUNDLE).read_text(
        encoding="utf-8")


def _plotly_figures(cols: dict[str, np.ndarray], segments: list) -> list[str]:
    """The HTML of the interactive figures, the plotly.js bundle inlined before the
    first. Only fixed labels go into the figures (no text from the summary)."""
    config = {"displaylogo": False, "responsive": True}
    out = [f'<script type="text/javascript">{plotly_bundle()}</script>']
    t = cols[ls.TIME]
    figs = [("plot-trajectory", _trajectory_figure(cols)),
            ("plot-timeseries", _time_figure(t, _state_panels(cols), segments,
                                             ring_spans(cols)))]
    if all(_finite(cols, k) for k in _REF_POS):
        figs.append(("plot-tracking", _time_figure(t, _tracking_panels(cols), segments)))
    if all(_finite(cols, k) for k in (*ls.EST_POS_NED, *ls.EST_SD[0:3])):
        figs.append(("plot-estimation", _time_figure(t, _estimation_panels(cols), segments)))
    for div_id, fig in figs:
        if div_id == "plot-estimation":
            out.append('<h2 id="estimation">Estimation</h2><p class="meta">The controller '
                       "flew on the estimate; the requirements are judged on the true "
                       "state.</p>")
        html = fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id,
                           config=config)
        out.append(f'<div class="plot-wrap" id="wrap-{div_id}">{html}</div>')
    return out


def _unique(figs: list[tuple[Path, str]]) -> list[tuple[Path, str]]:
    """The figures less any whose file, or whose bytes, came earlier in the list (an
    image is embedded once)."""
    seen: set = set()
    out = []
    for p, cap in figs:
        key = hashlib.sha256(p.read_bytes()).digest() if p.exists() else p.resolve()
        if key not in seen:
            seen.add(key)
            out.append((p, cap))
    return out


def write_report(run_dir: str | Path, *, figures: Sequence[str | Path] | None = None,
                 interactive: bool = True, final_dir: str | Path | None = None,
                 out: str | Path | None = None) -> Path:
    """Write ``run_dir/report.html`` from the run folder and return its path.

    ``figures``: the PNGs to embed, in order (what ``plot_run`` returned); by default
    the known figure files found in the run folder. ``interactive=False`` leaves out the
    plotly figures (a small file; plotly is a main dependency). ``final_dir``: the
    folder the run will be read in, named in the header, when ``run_dir`` is a staging
    folder that is renamed to it once complete; by default ``run_dir`` itself. ``out``:
    where the page is written (default ``run_dir/report.html``; ``copterlab fly`` writes
    it in a temporary folder and moves it into place,
    :func:`copterlab.io.write_artifacts`).
    """
    run_dir = Path(run_dir)
    shown_dir = Path(final_dir) if final_dir is not None else run_dir
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: not a run folder")
    summary = read_summary(run_dir)
    log_path = run_dir / LOG_CSV

    if figures is None:
        figs = [(run_dir / name, cap) for name, cap in FIGURES if (run_dir / name).exists()]
    else:
        caps = dict(FIGURES)
        figs = [(Path(p), caps.get(Path(p).name, Path(p).stem)) for p in figures]

    parts = [p for p in (summary.get(k) for k in ("mission", "airframe", "controller")) if p]
    title = "copterlab run" + (": " + " · ".join(str(p) for p in parts) if parts else "")
    passed = summary.get("passed")
    status = summary.get("exit_status", "")
    if passed is None:
        verdict = '<p class="verdict-banner">verdict not recorded</p>'
    else:
        cls = "pass" if passed else "fail"
        reqs = [r for r in summary.get("requirements") or [] if isinstance(r, dict)]
        n_ok = sum(bool(r.get("passed")) for r in reqs)
        verdict = (f'<p id="verdict" class="verdict-banner {cls}">'
                   f'{"PASSED" if passed else "FAILED"}'
                   f'{" — " + _e(status) if status else ""}'
                   f' ({n_ok} of {len(reqs)} requirements met)</p>')

    body = [f"<h1>{_e(title)}</h1>",
            f'<p class="meta" id="run-dir">{_e(shown_dir.resolve())} · report written '
            f'{datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")}</p>',
            _times_line(summary), verdict,
            "<h2>Requirements</h2>", _requirements_table(summary.get("requirements") or []),
            "<h2>Run</h2>", _run_table(summary),
            '<div class="columns"><div><h2>Airframe</h2>',
            _kv_table(summary.get("airframe_info") or {}, "airframe"),
            "</div><div><h2>Controller</h2>",
            _kv_table(summary.get("controller_info") or {}, "controller"), "</div></div>"]
    ekf = summary.get("ekf_vs_truth")
    if isinstance(ekf, dict) and ekf:  # a sitl --mission run: ArduPilot's EKF3 (docs/sitl.md)
        body += ["<h2>The autopilot's estimate beside the truth</h2>",
                 '<p class="meta">ArduPilot\'s EKF3 (XKF1 core 0) and ATT from its DataFlash '
                 "log against copterlab's state, arming to disarm; every sample in "
                 "ekf_vs_truth.csv</p>", _kv_table(ekf, "ekf-vs-truth")]
    segs = summary_segments(summary)
    if segs:
        rows = "".join(f'<tr><td>{_e(k)}</td><td class="num">{t0:.3f}</td>'
                       f'<td class="num">{"still flying at the end" if t1 is None else f"{t1:.3f}"}'
                       '</td></tr>' for k, t0, t1 in segs)
        body += ["<h2>Mission segments</h2>",
                 f'<table id="segments"><tr><th>segment</th><th>start (s)</th>'
                 f"<th>end (s)</th></tr>{rows}</table>"]

    body.append("<h2>Interactive figures</h2>")
    shown = False
    if not interactive:
        body.append('<p class="note">interactive figures left out of this report</p>')
    elif not log_path.exists():
        body.append('<p class="note">no log.csv in the run folder</p>')
    else:
        cols = read_log(log_path)
        if cols.get(ls.TIME) is None or not len(cols[ls.TIME]):
            body.append('<p class="note">the log is empty</p>')
        else:
            with np.errstate(invalid="ignore", over="ignore"):  # nan/inf of a divergence
                body += _plotly_figures(cols, segs)
            shown = True

    body.append("<h2>Figures</h2>")
    embed = [(p, cap) for p, cap in _unique(figs) if p.exists()]
    if shown:
        linked = [p for p, _ in embed if p.name in SHOWN_INTERACTIVELY]
        embed = [(p, cap) for p, cap in embed if p.name not in SHOWN_INTERACTIVELY]
        if linked:
            links = ", ".join(f'<a href="{_e(p.name)}">{_e(p.name)}</a>' for p in linked)
            body.append(f'<p class="meta" id="linked-figures">Shown interactively above, '
                        f"and as images in the run folder: {links}</p>")
    if embed:
        body += [figure_html(p, cap) for p, cap in embed]
    elif not figs:
        body.append('<p class="note">no figures in the run folder: '
                    "draw them with <code>copterlab replay RUN_DIR</code></p>")

    return write_document(Path(out) if out is not None else run_dir / REPORT_NAME, title,
                          body, _CSS)


def write_log_page(path: str | Path, *, title: str, info: dict, stats: dict,
                   figure: str | Path | None, stats_after: dict | None = None,
                   estimates: list[dict] | None = None, notes: Sequence[str] = ()) -> Path:
    """A self-contained page of a log comparison or identification (``copterlab log
    compare``, ``copterlab identify``): the log's summary, the residual statistics per
    axis (before and after a fit), the estimates, and the overlay figure."""
    def row(name: str, s: dict, s2: dict | None) -> str:
        cells = [name, s.get("unit", ""), _fmt(s.get("n")), _fmt(s.get("mean")),
                 _fmt(s.get("std")), _fmt(s.get("rms")), _fmt(s.get("measured_rms"))]
        if s2 is not None:
            cells += [_fmt(s2.get("rms"))]
        return "<tr>" + "".join(f"<td>{_e(c)}</td>" for c in cells) + "</tr>"

    head = ["axis", "unit", "samples", "mean", "std", "rms", "logged rms"]
    if stats_after is not None:
        head.append("rms after fit")
    body = [f"<h1>{_e(title)}</h1>", _kv_table(info, "log-info"),
            "<h2>Equation error (model − log)</h2>",
            '<table id="residuals"><tr>' + "".join(f"<th>{_e(h)}</th>" for h in head)
            + "</tr>" + "".join(row(k, v, (stats_after or {}).get(k) if stats_after
                                    is not None else None) for k, v in stats.items())
            + "</table>"]
    if estimates:
        cols = list(estimates[0])
        body += ["<h2>Estimates</h2>", '<table id="estimates"><tr>'
                 + "".join(f"<th>{_e(c)}</th>" for c in cols) + "</tr>"
                 + "".join("<tr>" + "".join(f"<td>{_e(_fmt(e[c]))}</td>" for c in cols)
                           + "</tr>" for e in estimates) + "</table>"]
    if notes:
        body += ['<div class="note">'] + [f"<p>{_e(n)}</p>" for n in notes] + ["</div>"]
    if figure is not None:
        body.append(figure_html(Path(figure), "logged IMU (grey) and the model (blue; "
                                "orange: the identified model) at the compared samples"))
    return write_document(Path(path), title, body, _CSS)
