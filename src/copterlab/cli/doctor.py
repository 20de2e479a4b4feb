"""``copterlab doctor``: is the installation complete?"""

from __future__ import annotations

from copterlab.cli.common import JsonOpt, console, emit_json, group, run_command

app = group()


@app.command("doctor")
def doctor_cmd(as_json: JsonOpt = False) -> None:
    """Check the installation and what is missing.

    Packages, numba compiles and caches, optional extras, chromium.
    Exit 1 if something required is missing."""

    def body() -> int:
        from copterlab.tasks.doctor import doctor_checks

        checks = doctor_checks()
        failed = [c for c in checks if c["status"] == "fail"]
        if as_json:
            emit_json({"ok": not failed, "checks": checks})
        else:
            from rich.table import Table

            t = Table(title="copterlab doctor")
            for col in ("check", "status", "detail", "how to get it"):
                t.add_column(col)
            mark = {"ok": "ok", "warn": "warn", "fail": "MISSING"}
            for c in checks:
                t.add_row(c["name"], mark[c["status"]], c["detail"], c["fix"])
            c = console()
            c.print(t)
            warned = sum(1 for x in checks if x["status"] == "warn")
            c.print("everything required is in place" + (f" ({warned} optional item(s) "
                    "missing)" if warned else "") if not failed else
                    f"{len(failed)} required item(s) missing: "
                    + ", ".join(x["name"] for x in failed))
        return 1 if failed else 0

    run_command(body)


@app.command("warmup")
def warmup_cmd(as_json: JsonOpt = False) -> None:
    """Compile every kernel once into the cache (for images and CI).

    Flies the default mission, an open-loop run and a tiny batch so that numba compiles
    their kernels into the cache folder; later processes load them. Prints what was
    compiled and how long it took (nothing when the cache is already warm)."""

    def body() -> int:
        from copterlab.tasks.doctor import warmup

        r = warmup()
        if as_json:
            emit_json(r)
            return 0
        c = console()
        for p in r["parts"]:
            names = ", ".join(k.removeprefix("copterlab.") for k in p["kernels"])
            c.print(f"{p['what']}: " + (f"compiled {len(p['kernels'])} kernels in "
                    f"{p['compile_s']:.1f} s ({names})" if p["kernels"] else
                    f"nothing to compile (cached; {p['wall_s']:.2f} s)"))
        c.print(f"warmup: {r['compile_s']:.1f} s compiling, {r['wall_s']:.1f} s in all; "
                f"cache {r['cache_dir']}; {r['fly_cache']}")
        return 0

    run_command(body)
