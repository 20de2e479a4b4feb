"""What every command module shares: the exit-status mapping, stderr lines, JSON on
stdout, the rich console and the options several groups use.

A command's body is a function run by :func:`run_command`, which maps copterlab's
errors to one line on stderr and the exit status; it parses its arguments, calls one
function of :mod:`copterlab.tasks` and prints what it returns (:func:`emit_json`
with ``--json``, a rich table or lines otherwise).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Annotated, Any

import typer

JsonOpt = Annotated[bool, typer.Option("--json", help="Print only JSON on stdout.")]
AirframeOpt = Annotated[str, typer.Option("--airframe", help="Preset name or TOML file.")]
AirframeArg = Annotated[str, typer.Argument(help="Preset name or path to a TOML file.")]
ForceOpt = Annotated[bool, typer.Option(help="Replace an existing --out folder.")]
SensorsOpt = Annotated[str | None, typer.Option(
    "--sensors", help="Flight board: a shipped sensor profile's name (default ideal; "
                      "an unknown name lists them) or a sensor profile TOML file "
                      "(docs/sensors.md).")]
EstimatorOpt = Annotated[str | None, typer.Option(
    "--estimator", help="A registered estimator kind, e.g. ekf (an unknown one lists them; "
                        "default: the board's own, its profile's `estimator` key).")]


def group(help_text: str | None = None) -> typer.Typer:
    """The Typer app of one command module. Without ``help_text`` its commands join
    the top level (``app.add_typer(module.app)``); with it, it is a named group."""
    return typer.Typer(help=help_text, no_args_is_help=help_text is not None)


def err(msg: str) -> None:
    """One ``copterlab: ...`` line on stderr."""
    typer.echo(f"copterlab: {msg}", err=True)


def run_command(fn: Callable[[], int | None]) -> None:
    """Run a command body, mapping copterlab errors to one line and an exit status:
    0 success (or the body's own status), 2 bad input (an error's ``exit_code``),
    3 stopped by a runtime guard, 130 interrupted."""
    from copterlab.errors import CopterlabError, GuardStop

    try:
        code = fn() or 0
    except GuardStop as exc:
        err(f"stopped: {exc}")
        code = 3
    except CopterlabError as exc:
        err(str(exc))
        code = getattr(exc, "exit_code", 2)
    except KeyboardInterrupt:
        err("interrupted")
        code = 130
    raise typer.Exit(code)


def emit_json(obj: Any) -> None:
    """``obj`` as indented JSON on stdout (numpy values converted)."""
    from copterlab.io import dumps_json

    sys.stdout.write(dumps_json(obj))


def console(stderr: bool = False):
    """A rich console on stdout (or stderr, for progress bars)."""
    from rich.console import Console

    return Console(stderr=stderr)


def fmt(v, spec: str, missing: str = "—") -> str:
    """``v`` formatted with ``spec``, or ``missing`` for None."""
    return missing if v is None else format(v, spec)


@contextmanager
def progress_bar(*columns, enabled: bool = True) -> Iterator[Callable | None]:
    """A transient rich progress bar on stderr made of ``columns``; yields
    ``update(completed, total, description=None)``, or None when not ``enabled``.

    The bar starts at the first update, so a command that fails its argument checks
    before any work prints its one error line and nothing else."""
    if not enabled:
        yield None
        return
    state: dict[str, Any] = {}

    def update(completed: float, total: float, description: str | None = None) -> None:
        if "bar" not in state:
            from rich.progress import Progress

            state["bar"] = Progress(*columns, console=console(stderr=True), transient=True)
            state["bar"].start()
            state["task"] = state["bar"].add_task(description or "", total=total)
        kw = {} if description is None else {"description": description}
        changed = description is not None and description != state.get("description")
        if changed:
            state["description"] = description
        # a new description is drawn at once: numba compiling holds the GIL for long
        # stretches, the bar's refresh thread could show it seconds late
        state["bar"].update(state["task"], completed=completed, total=total,
                            refresh=changed, **kw)

    try:
        yield update
    finally:
        if "bar" in state:
            state["bar"].stop()
