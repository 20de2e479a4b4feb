"""``copterlab bench``: time the compiled closed loop."""

from __future__ import annotations

from typing import Annotated

import typer

from copterlab.cli.common import (
    AirframeOpt,
    EstimatorOpt,
    JsonOpt,
    SensorsOpt,
    console,
    emit_json,
    err,
    group,
    run_command,
)

app = group()


@app.command("bench")
def bench_cmd(
    airframe: AirframeOpt = "tricopter",
    n_batch: Annotated[int, typer.Option("--n-batch", help="Vehicles in the batch.")] = 10_000,
    batch_duration: Annotated[float, typer.Option(
        "--batch-duration", help="Seconds of the mission each batched vehicle flies.")] = 0.5,
    repeat: Annotated[int, typer.Option(help="Runs of each part; the best is reported.")] = 2,
    threads: Annotated[int | None, typer.Option(help="Worker threads of the batch.")] = None,
    cli: Annotated[bool, typer.Option(
        "--cli/--no-cli", help="Also time a warm `copterlab fly hover --no-plots --json`.")
    ] = True,
    studies: Annotated[bool, typer.Option(
        "--studies/--no-studies", help="Also time a Monte Carlo study three ways.")
    ] = True,
    study_samples: Annotated[int, typer.Option(
        "--study-samples", help="Samples of the timed Monte Carlo study (path, mass ±10 %, "
        "light turbulence).")] = 200,
    sensors: SensorsOpt = None,
    estimator: EstimatorOpt = None,
    cold: Annotated[bool, typer.Option(
        "--cold/--no-cold", help="Also time a cold first `copterlab fly path --no-plots` in "
        "a fresh temporary numba cache folder (cold_compile_s).")] = True,
    as_json: JsonOpt = False,
) -> None:
    """Time the compiled closed loop, one vehicle and a batch.

    One vehicle flies the hover mission to its end, then a batch of vehicles (mass
    ±5 %, thrust coefficients ±2 %) flies its first seconds in parallel; compile or
    cache-load time is reported apart. With --cli, a warm `copterlab fly hover
    --no-plots --json` is timed as a new process (start included; the run folder is
    a temporary one).
    """

    def body() -> int | None:
        from copterlab.tasks.bench import bench

        r = bench(airframe=airframe, n_batch=n_batch, batch_duration_s=batch_duration,
                  repeat=repeat, threads=threads, cli=cli, studies=studies,
                  study_samples=study_samples, sensors=sensors, estimator=estimator,
                  cold=cold)
        if cli:
            if "cli_fly_hover_error" in r:
                err(f"bench: `copterlab fly hover` failed: {r['cli_fly_hover_error']}")
                return 1
        if "cold_fly_error" in r:
            err(f"bench: the cold `copterlab fly path` failed: {r['cold_fly_error']}")
            return 1
        if as_json:
            emit_json(r)
            return
        c = console()
        m = r["machine"]
        c.print(f"[bold]copterlab bench[/bold] — {r['airframe']}, mission {r['mission']}, "
                f"dt {r['dt_s'] * 1e3:g} ms, on {m['cpu']} ({m['usable_cpus']} CPUs, load "
                f"{m['load_average']})")
        c.print(f"compile: {r['compile_s']:.2f} s ({'compiled' if r['compiled'] else 'cached'}"
                f"; single {r['compile_single_s']:.2f} s, batch {r['compile_batch_s']:.2f} s)")
        c.print(f"one vehicle:  {r['single_steps_per_s']:,.0f} steps/s "
                f"({r['single_realtime_factor']:,.0f}× real time; {r['single_steps']} steps in "
                f"{r['single_wall_s']:.3f} s)")
        c.print(f"batch of {r['n_batch']}: {r['batched_vehicle_steps_per_s']:,.0f} "
                f"vehicle-steps/s on {r['batch_threads']} threads "
                f"({r['batch_over_single']:.2f}× one vehicle; "
                f"{r['batch_vehicle_steps']:,.0f} steps in {r['batch_wall_s']:.2f} s)")
        if cli:
            c.print(f"`copterlab fly hover --no-plots --json`, warm: median "
                    f"{r['cli_fly_hover_s']:.2f} s, best {r['cli_fly_hover_min_s']:.2f} s "
                    f"wall ({r['cli_fly_hover_runs']} runs)")
        if cold:
            c.print(f"cold first `copterlab fly path --no-plots` (fresh cache folder): "
                    f"{r['cold_compile_s']:.1f} s compiling, {r['cold_fly_s']:.1f} s wall")
        if studies:
            c.print(f"Monte Carlo, {r['montecarlo_n']} `{r['montecarlo_mission']}` samples "
                    f"({r['montecarlo_wind']} turbulence): {r['montecarlo_samples_per_s']:.1f} "
                    f"samples/s, {r['montecarlo_speedup_vs_fly_mission']:.2f}× one fly_mission "
                    f"a sample, {100 * r['montecarlo_vs_batch_kernel']:.0f} % of the batch "
                    "kernel alone")

    run_command(body)
