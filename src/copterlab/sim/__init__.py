"""Simulation (layer 8): open and closed loop runs, results, closed-loop analyses."""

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
