"""``copterlab sitl``: serve ArduPilot's JSON SITL interface with copterlab's model
(:mod:`copterlab.sitl`; docs/sitl.md)."""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def prepare(*, airframe: str, sensors: str = "ideal", map_file: Path | None = None,
            dt: float = 1e-3, seed: int = 0, rpm: bool = True):
    """The vehicle a session flies (every input checked): SitlVehicle."""
    from copterlab.airframe import load_airframe
    from copterlab.sitl import SitlVehicle, default_map, load_map

    a = load_airframe(airframe)
    omap = load_map(map_file, a) if map_file is not None else default_map(a)
    return SitlVehicle(a, profile=sensors, output_map=omap, dt_max=dt, seed=seed, rpm=rpm)


def show_map(*, airframe: str, map_file: Path | None = None) -> list[dict]:
    """The output table of ``airframe`` (default, or ``map_file``) as rows."""
    from copterlab.airframe import load_airframe
    from copterlab.sitl import default_map, load_map

    a = load_airframe(airframe)
    return (load_map(map_file, a) if map_file is not None else default_map(a)).rows()


def write_params(*, airframe: str, sensors: str = "pixhawk", map_file: Path | None = None,
                 out: Path, force: bool = False) -> Path:
    """The ArduPilot SITL parameter file of ``airframe`` with ``sensors``' noise."""
    from copterlab.airframe import load_airframe
    from copterlab.io import check_writable_parent, prepare_out, write_text
    from copterlab.sensors import load_profile
    from copterlab.sitl import default_map, load_map
    from copterlab.sitl.params import render_sitl_parameters

    prepare_out(out, force, option="--params")
    check_writable_parent(out, option="--params", kind="file")
    a = load_airframe(airframe)
    omap = load_map(map_file, a) if map_file is not None else default_map(a)
    write_text(out, render_sitl_parameters(a, load_profile(sensors), omap))
    return out


def run(*, airframe: str, port: int = 9002, host: str = "127.0.0.1", sensors: str = "ideal",
        map_file: Path | None = None, dt: float = 1e-3, seed: int = 0, out: Path | None = None,
        force: bool = False, log: Callable[[str], None] | None = None,
        max_frames: int | None = None, idle_s: float | None = None,
        stop: Callable[[], bool] | None = None, ready: Callable[[], None] | None = None,
        ardupilot: Path | None = None, speedup: float = 1.0, mission: str | None = None):
    """Serve until the session ends, then write its run folder (default
    runs/sitl-<airframe>-<timestamp>). With ``ardupilot`` (an arducopter SITL binary),
    start the firmware too, with the preset's parameter file for the ``sensors`` board
    and the bench settings (:mod:`copterlab.sitl.ardupilot`); the session also ends when
    it exits, and its folder goes into the run folder as ``ardupilot/``. With
    ``mission`` (a mission name or file; needs ``ardupilot`` and pymavlink) the firmware
    flies it in AUTO (:mod:`copterlab.sitl.automission`), the session ends once it has
    landed and disarmed, and the run folder gets the requirements judged on copterlab's
    truth and the firmware's EKF3 beside the truth (``ekf_vs_truth.csv``). Returns
    (Session, run folder, the derived artefacts that failed: path -> reason; the flights
    are kept, the mission's summary or None)."""
    import math
    import shutil

    from copterlab.errors import InputError
    from copterlab.io import check_writable_parent, prepare_out
    from copterlab.sitl.protocol import encode_packet
    from copterlab.sitl.server import bind, serve, write_run

    binary = instance = None
    the_mission = None
    if mission is not None:
        if ardupilot is None:
            raise InputError(f"--mission {mission}: needs --ardupilot (the firmware flies it "
                             "in AUTO)")
        try:
            import pymavlink  # noqa: F401
        except ImportError:
            raise InputError(f"--mission {mission}: needs pymavlink to talk to the firmware "
                             "(pip install pymavlink)") from None
        from copterlab.sitl.automission import check_mission

        the_mission = check_mission(mission)
    if ardupilot is not None:
        from copterlab.sitl.ardupilot import check_firmware, instance_for_port

        binary = check_firmware(ardupilot)
        instance = instance_for_port(port)
        if not (math.isfinite(speedup) and speedup > 0):
            raise InputError(f"--speedup: must be a positive number, got {speedup}")
    vehicle = prepare(airframe=airframe, sensors=sensors, map_file=map_file, dt=dt, seed=seed)
    run_dir = out if out is not None else Path("runs") / (
        f"sitl-{vehicle.airframe.name}-{_time.strftime('%Y%m%d-%H%M%S')}")
    prepare_out(run_dir, force)
    check_writable_parent(run_dir, kind="folder")
    sock = bind(port, host)
    fw = auto = None
    died = False
    say = log or (lambda _m: None)
    try:
        # compile (or load) the frame kernel before the autopilot's first frame waits on it
        warm = prepare(airframe=airframe, sensors=sensors, map_file=map_file, dt=dt, seed=seed)
        warm.feed(encode_packet(400, 0, [0] * 16))
        say(f"listening on {host}:{sock.getsockname()[1]} for ArduPilot "
            f"(sim_vehicle.py -v ArduCopter -f JSON, docs/sitl.md); Ctrl-C ends the session")
        if binary is not None:
            from copterlab.sitl.ardupilot import Firmware, mavlink_address
            from copterlab.sitl.params import render_sitl_parameters

            fw_dir = Path(run_dir).resolve().parent / f".{Path(run_dir).name}.ardupilot"
            shutil.rmtree(fw_dir, ignore_errors=True)
            text = render_sitl_parameters(vehicle.airframe, vehicle.profile, vehicle.output_map)
            the_plan = None
            if the_mission is not None:
                from copterlab.airframe.model import IDX_POS
                from copterlab.sitl.automission import plan

                the_plan = plan(the_mission, start_altitude_m=-float(vehicle.x0[IDX_POS + 2]))
            fw = Firmware(binary, fw_dir, text, instance=instance, speedup=speedup,
                          host=host, parm_name=vehicle.airframe.name,
                          extra=the_plan.params if the_plan is not None else None)
            say(f"ArduPilot started ({binary}, -I {instance}, --speedup {speedup:g}, "
                f"parameters for the {vehicle.profile.name} board); MAVLink for a ground "
                f"station: {mavlink_address(instance)} (it boots once one connects); "
                "waiting for its first frame")
            if the_plan is not None:
                from copterlab.sitl.automission import AutoFlight

                auto = AutoFlight(mavlink_address(instance), the_plan,
                                  lambda: vehicle.time_s, log=say)
                auto.start()
                say(f"flying mission {the_mission.name} in AUTO (copterlab's MAVLink "
                    f"client on {mavlink_address(instance)})")
        if ready is not None:
            ready()

        def ended() -> bool:
            return (stop is not None and stop()) or (fw is not None and fw.exited()) or (
                auto is not None and auto.done.is_set())

        session = serve(vehicle, sock, log=log, stop=ended, max_frames=max_frames,
                        idle_s=idle_s)
    finally:
        sock.close()
        if auto is not None:
            auto.stopping.set()
            auto.join(10.0)
        if fw is not None:
            died = fw.exited()
            fw.stop()
    info = {"port": port, "run_dir": str(run_dir)}
    if fw is not None:
        info["ardupilot"] = {"binary": str(binary), "instance": instance,
                             "speedup": speedup, "exit_code": fw.proc.returncode,
                             "exited_by_itself": died, "folder": "ardupilot"}
    result = extra = None
    if auto is not None:
        result, extra = _mission_result(auto, vehicle, fw, session, died)
        info |= result
        info["ardupilot"]["parameters_read"] = len(auto.params)
    _, failed = write_run(vehicle, session, run_dir, info=info, extra=extra)
    if fw is not None:
        said = fw.last_words()
        try:
            fw.folder.rename(Path(run_dir) / "ardupilot")
        except OSError as exc:
            failed[str(Path(run_dir) / "ardupilot")] = f"not moved from {fw.folder}: {exc}"
        if died and session.counters["frames"] == 0:
            raise InputError(f"--ardupilot {ardupilot}: ArduPilot exited (status "
                             f"{fw.proc.returncode}) before its first frame: "
                             f"\"{said}\"; run folder {run_dir} kept")
        if died and auto is not None and not auto.events.get("disarmed_by_firmware"):
            raise InputError(f"--ardupilot {ardupilot}: ArduPilot exited (status "
                             f"{fw.proc.returncode}) during the mission: \"{said}\"; run "
                             f"folder {run_dir} kept")
    if result is not None and result.get("mission_error"):
        raise InputError(f"--mission {mission}: {result['mission_error']}; both processes "
                         f"ended, run folder {run_dir} kept")
    return session, run_dir, failed, result


def _mission_result(auto, vehicle, fw, session, died) -> tuple[dict, list]:
    """What the AUTO flight did, judged (summary keys), and the run folder's extra files
    (name, writer(folder)): the EKF3-vs-truth errors."""
    from copterlab.airframe.model import IDX_POS, IDX_QUAT
    from copterlab.errors import InputError
    from copterlab.frames import quats_to_euler
    from copterlab.sitl import dataflash as dfl
    from copterlab.sitl.automission import flown_timeline, judge

    out: dict = {"mission": auto.plan.compiled.mission.name,
                 "ardupilot_mission": {"events": dict(auto.events),
                                       "items": [[it.command, *it.params, it.n_m, it.e_m,
                                                  it.alt_m] for it in auto.plan.items],
                                       "params": auto.plan.params,
                                       "statustext": auto.text[-40:]}}
    extra: list = []
    known = auto.params
    if known:  # the firmware's own list, beside its files
        (fw.folder / "parameters.csv").write_text(
            "name,value\n" + "".join(f"{k},{v:.9g}\n" for k, v in sorted(known.items())))
        names = []
        for f in sorted(fw.folder.glob("*.parm")):
            names += [ln.split(",")[0] for ln in f.read_text().splitlines()
                      if ln.strip() and not ln.startswith("#")]
        out["ardupilot_mission"]["unknown_parameters"] = sorted(
            {k for k in names if k not in known})
        loaded = {k: known[k] for k in sorted(set(names)) if k in known}
        out["ardupilot_mission"]["parameters_as_loaded"] = loaded
    if not auto.events.get("disarmed_by_firmware"):
        if auto.error is None and session.ended_by == "interrupt":
            out.update(exit_status="interrupted", passed=False)
        else:
            out.update(exit_status="error", passed=False, mission_error=auto.error or (
                "ArduPilot exited before the mission ended" if died else
                f"the session ended ({session.ended_by}) before the mission did"))
        return out, extra
    flights = vehicle.flights()
    f = flights[-1]
    try:
        bin_path = dfl.latest_bin(fw.folder)
        if bin_path is None:
            raise InputError(f"{fw.folder / 'logs'}: the firmware wrote no DataFlash log")
        df = dfl.read_bin(bin_path)
        pos = f.states[:, IDX_POS:IDX_POS + 3]
        eul = quats_to_euler(np.ascontiguousarray(f.states[:, IDX_QUAT:IDX_QUAT + 4]))
        offset = dfl.clock_offset(df["SIM2"], f.time_s, pos)
        t_arm, end = dfl.armed_span(df, offset)
        timeline = flown_timeline(auto.plan, df["MSG"], offset, t_arm, end)
        reqs, passed, segs, judged_to = judge(auto.plan, timeline, vehicle.airframe,
                                              f.time_s, f.states)
        cols, ekf = dfl.ekf_vs_truth(df, f.time_s, pos, eul, offset_s=offset,
                                     start_s=t_arm, end_s=end)
    except InputError as exc:
        out.update(exit_status="error", passed=False, mission_error=str(exc))
        return out, extra
    out.update(requirements=[r.to_dict() for r in reqs], passed=passed,
               exit_status="completed" if passed else "failed requirements",
               segments=[list(s) for s in segs], judged_until_s=judged_to,
               armed_s=t_arm, disarmed_s=end, clock_offset_s=offset,
               ekf_vs_truth=ekf | {"file": "ekf_vs_truth.csv", "bin": str(
                   bin_path.relative_to(fw.folder))})
    if vehicle.airframe.has_propulsion:  # the energy of the judged span, copterlab's pack
        from copterlab.dynamics import pack_params
        from copterlab.sim.loop.core import electrical_columns

        el = electrical_columns(vehicle.airframe, f.states, f.inputs,
                                pack_params(vehicle.airframe))
        m = (f.time_s >= segs[0][1]) & (f.time_s <= segs[-1][2])
        pw = el["battery_v"][m] * el["battery_a"][m]
        tm = f.time_s[m]
        out["energy_used_j"] = float(np.sum(0.5 * (pw[1:] + pw[:-1]) * np.diff(tm)))
        out["charge_used_mah"] = float(el["battery_used_mah"][m][-1]
                                       - el["battery_used_mah"][m][0])
    td = next((r for r in reqs if r.name == "touchdown_speed"), None)
    if td is not None and not td.passed:
        out["ardupilot_mission"]["touchdown_note"] = (
            f"ArduCopter's LAND_SPEED cannot go below {30} cm/s (its range 30..200), so a "
            f"touchdown limit of {td.limit:g} m/s fails by design")
    extra.append(("ekf_vs_truth.csv", lambda folder: dfl.write_csv(
        cols, folder / "ekf_vs_truth.csv")))
    return out, extra
