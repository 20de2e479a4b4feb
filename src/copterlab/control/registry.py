"""The controller registry (layer 6): name → kind, packer, state size, gains file.

The CLI, the batch, the studies and the analyses read this table; a new controller
is a module with its packer and compiled step, one entry here, and one branch in the
kind dispatch of :mod:`copterlab.control.step` (docs/contributing.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.errors import InputError
from copterlab.integrate import DEFAULT_DT


@dataclass(frozen=True)
class Controller:
    """A packed controller ready for the compiled loop."""

    kind: str  # its registry name ("pid", "lqr")
    params: np.ndarray  # packed parameters; params[0] is the compiled kind
    state0: np.ndarray  # initial controller state
    ctrl_every: int  # physics steps per controller sample
    delay_samples: int  # 0 or 1 controller sample of transport delay
    rate_hz: float
    info: dict = field(default_factory=dict)
    dynamic_mask: np.ndarray | None = None  # which state slots are dynamic (not flags)

    @property
    def dynamic_state_mask(self) -> np.ndarray:
        """Which controller-state slots are dynamic (not flags)."""
        if self.dynamic_mask is None:
            return np.ones(self.state0.size, dtype=bool)
        return self.dynamic_mask


@dataclass(frozen=True)
class ControllerKind:
    """A registry entry. ``build(airframe, gains, dt_physics, dt_ctrl, mode, options)``
    returns (packed parameters, initial state, info)."""

    name: str
    description: str
    build: Callable[..., tuple[np.ndarray, np.ndarray, dict]]
    state_size: Callable[[Airframe], int]
    gains_file: str  # the shipped gains file it reads (rates, delay; the cascade's gains)
    dynamic_mask: Callable[[], np.ndarray] | None = None


def _build_pid(airframe, gains, dt, dt_c, mode, options):
    from copterlab.control.cascade import CS_SIZE
    from copterlab.control.config import pack_cascade

    C = pack_cascade(airframe, gains, physics_dt=dt, mode=mode)
    return C, np.zeros(CS_SIZE), {"gains_source": gains.source}


def _build_lqr(airframe, gains, dt, dt_c, mode, options):
    from copterlab.control.lqr import LS_SIZE, design_lqr

    C, info = design_lqr(airframe, dt_ctrl=dt_c, weights=options.get("lqr_weights"),
                         mode=mode, hover_thrust=gains.hover_thrust)
    return C, np.zeros(LS_SIZE), info


def _pid_size(airframe) -> int:
    from copterlab.control.cascade import CS_SIZE

    return CS_SIZE


def _lqr_size(airframe) -> int:
    from copterlab.control.lqr import LS_SIZE

    return LS_SIZE


def _pid_mask() -> np.ndarray:
    from copterlab.control.cascade import cascade_dynamic_mask

    return cascade_dynamic_mask()


def _lqr_mask() -> np.ndarray:
    from copterlab.control.lqr import lqr_dynamic_mask

    return lqr_dynamic_mask()


CONTROLLERS: dict[str, ControllerKind] = {
    "pid": ControllerKind("pid", "cascaded PID: position → velocity → attitude → rate",
                          _build_pid, _pid_size, "control/gains/<airframe>.toml or default.toml",
                          _pid_mask),
    "lqr": ControllerKind("lqr", "LQR with integral action on the hover linearization",
                          _build_lqr, _lqr_size, "control/gains/<airframe>.toml (rate, delay)",
                          _lqr_mask),
}


def controller_names() -> tuple[str, ...]:
    """The registered controller names, in registry order."""
    return tuple(CONTROLLERS)


def check_controller(name: str, option: str = "--controller") -> ControllerKind:
    """The registry entry of ``name``; an unknown name raises one clear line."""
    if name not in CONTROLLERS:
        raise InputError(f"{option}: unknown controller {name!r} (one of "
                         f"{', '.join(CONTROLLERS)})")
    return CONTROLLERS[name]


def build_controller(airframe: Airframe, controller: str = "pid", *, dt: float = DEFAULT_DT,
                     mode: str = "position", gains=None, lqr_weights=None) -> Controller:
    """Pack the registered ``controller`` for ``airframe`` at physics step ``dt``.

    ``gains`` is a :class:`copterlab.control.config.CascadeGains` (default: the
    shipped file for the preset); it sets the controller rate and delay of every kind.
    """
    from copterlab.control.config import controller_dt, load_gains

    entry = check_controller(controller)
    g = load_gains(airframe) if gains is None else gains
    dt_c, every = controller_dt(g, dt)
    C, cs0, info = entry.build(airframe, g, dt, dt_c, mode, {"lqr_weights": lqr_weights})
    return Controller(entry.name, C, cs0, every, g.delay_samples, g.rate_hz, info,
                      None if entry.dynamic_mask is None else entry.dynamic_mask())
