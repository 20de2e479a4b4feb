"""Simulation (layer 8), split by purpose into sub-layers: ``loop`` (the compiled loop and
its runners) < ``analyses`` < ``flights`` < ``studies`` < ``bench`` (docs/architecture.md,
"Inside sim"). This package re-exports a few names of ``loop`` for the layers above;
modules inside ``sim`` import from the module that defines a name, never from here."""

from copterlab.control.registry import Controller, build_controller
from copterlab.sim.loop.closed_loop import (
    LoopOutput,
    LoopSetup,
    closed_loop_run,
    loop_setup,
    new_bundle,
    simulate_closed_loop,
)
from copterlab.sim.loop.core import (
    SimResult,
    check_run_args,
    electrical_columns,
    simulate_open_loop,
)

__all__ = ["Controller", "LoopOutput", "LoopSetup", "SimResult", "build_controller",
           "check_run_args", "closed_loop_run", "electrical_columns", "loop_setup",
           "new_bundle", "simulate_closed_loop", "simulate_open_loop"]
