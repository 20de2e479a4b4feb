"""``copterlab sitl``: ArduPilot's JSON SITL physics backend (the work:
:mod:`copterlab.tasks.sitl`; docs/sitl.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from copterlab.cli.common import (
    AirframeOpt,
    ForceOpt,
    JsonOpt,
    console,
    emit_json,
    err,
    group,
    run_command,
)

app = group()


@app.command("sitl")
def sitl_cmd(
    airframe: AirframeOpt = "tricopter",
    port: Annotated[int, typer.Option(help="UDP port ArduPilot sends its frames to.")] = 9002,
    bind: Annotated[str, typer.Option(help="Address to listen on.")] = "127.0.0.1",
    sensors: Annotated[str, typer.Option(help="Sensor profile of the IMU and rangefinder "
                                              "(name or file).")] = "ideal",
    map_file: Annotated[Path | None, typer.Option("--map", help="Output table TOML "
                                                  "(default: ArduPilot's standard wiring).")
                        ] = None,
    dt: Annotated[float, typer.Option(help="Longest physics sub-step (s).")] = 1e-3,
    seed: Annotated[int, typer.Option(help="Sensor noise seed.")] = 0,
    out: Annotated[Path | None, typer.Option(help="Run folder (default "
                                                  "runs/sitl-<airframe>-<timestamp>).")] = None,
    force: ForceOpt = False,
    show_map: Annotated[bool, typer.Option("--show-map", help="Print the output table and "
                                                              "exit.")] = False,
    params: Annotated[Path | None, typer.Option("--params", help="Write the ArduPilot SITL "
                                                "parameter file (noise of --sensors, default "
                                                "pixhawk) and exit.")] = None,
    ardupilot: Annotated[Path | None, typer.Option(
        "--ardupilot", help="Start this ArduPilot SITL firmware (arducopter) too, with the "
        "preset's parameter file for --sensors and the bench settings; --port must be "
        "9002 + 10 N (its -I N).")] = None,
    speedup: Annotated[float, typer.Option(help="With --ardupilot: the firmware's "
                                                "--speedup.")] = 1.0,
    mission: Annotated[str | None, typer.Option(
        "--mission", help="With --ardupilot: fly this mission (hover, path, circle or a "
        "file) in AUTO, land, and judge it on copterlab's truth (exit status as fly).")
                       ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Serve ArduPilot's JSON SITL interface: real ArduPilot firmware flies copterlab's model."""

    def body() -> int:
        from copterlab.tasks import sitl as task

        if show_map:
            rows = task.show_map(airframe=airframe, map_file=map_file)
            if as_json:
                emit_json(rows)
                return 0
            for r in rows:
                extra = "" if r["pwm_trim"] is None else \
                    f", trim {r['pwm_trim']}{', reversed' if r['reversed'] else ''}"
                console().print(f"output {r['channel']:2d} -> {r['actuator']}: "
                                f"{r['pwm_min']}..{r['pwm_max']} us{extra}")
            return 0
        if params is not None:
            prof = "pixhawk" if sensors == "ideal" else sensors
            p = task.write_params(airframe=airframe, sensors=prof, map_file=map_file,
                                  out=params, force=force)
            err(f"SITL parameters for {airframe} (sensor noise of {prof}) written to {p}")
            return 0
        session, run_dir, failed, result = task.run(
            airframe=airframe, port=port, host=bind, sensors=sensors, map_file=map_file,
            dt=dt, seed=seed, out=out, force=force, log=err, ardupilot=ardupilot,
            speedup=speedup, mission=mission)
        d = session.to_dict() | {"run_dir": str(run_dir)}
        if result is not None:
            d["mission"] = {k: result.get(k) for k in ("mission", "passed", "exit_status",
                                                        "requirements", "ekf_vs_truth")}
        if as_json:
            emit_json(d)
        else:
            c = session.counters
            err(f"{c['frames']} frames flown ({session.frames_per_s:.0f} frames/s), "
                f"{c['resets']} resets, {c['duplicates']} duplicates, {c['out_of_order']} "
                f"out of order, {c['bad_size'] + c['bad_magic'] + c['bad_frame_rate']} bad "
                f"datagrams; run folder {run_dir}")
        if result is not None and not as_json:
            for r in result.get("requirements", []):
                v = "-" if r["value"] is None else f"{r['value']:.5g}"
                err(f"{'pass' if r['passed'] else 'FAIL'}  {r['name']}: {v} "
                    f"{r['sense']} {r['limit']:g} {r['unit']}")
            note = result.get("ardupilot_mission", {}).get("touchdown_note")
            if note:
                err(f"note: {note}")
            e = result.get("ekf_vs_truth")
            if e:
                err(f"EKF3 vs truth: position {e['pos_horizontal_rms_m']:.3f} m horizontal, "
                    f"{e['pos_d_rms_m']:.3f} m down RMS; attitude {e['roll_rms_deg']:.2f}, "
                    f"{e['pitch_rms_deg']:.2f}, {e['yaw_rms_deg']:.2f} deg RMS (roll, pitch, "
                    f"yaw); {run_dir}/ekf_vs_truth.csv")
            err(f"mission {result['mission']}: {result['exit_status']}")
        for path, why in failed.items():
            err(f"{path} not written ({why}); the flights are kept in {run_dir}, remake it "
                f"with `copterlab export ulog {Path(path).parent}`")
        # a model that left the finite numbers stopped the session: as a runtime guard
        from copterlab.errors import EXIT_ARTIFACT, EXIT_OK, EXIT_STOPPED

        if session.ended_by == "nonfinite":
            return EXIT_STOPPED
        if result is not None:
            from copterlab.errors import EXIT_INTERRUPTED, EXIT_REQUIREMENTS

            if result["exit_status"] == "interrupted":
                return EXIT_INTERRUPTED
            if not result["passed"]:
                return EXIT_REQUIREMENTS
        return EXIT_ARTIFACT if failed else EXIT_OK

    run_command(body)
