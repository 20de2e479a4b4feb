"""Stability margins of the cascade's loops at hover (layer 8).

Each loop is opened at its own output with every other loop closed, and the
discrete loop transfer function of the sampled closed loop (motors, servo,
sample-and-hold and delays included) goes to python-control's margins
(:func:`copterlab.control.linear.discrete_margins`).
"""

from __future__ import annotations

import numpy as np

from copterlab.airframe.model import Airframe
from copterlab.control.cascade import REF_POS, REF_SIZE
from copterlab.control.registry import build_controller
from copterlab.dynamics import pack_params
from copterlab.errors import InputError
from copterlab.integrate import DEFAULT_DT
from copterlab.sim.analyses.analysis import (
    START_ALTITUDE_M,
    _period_jacobian,
    _run_chunk,
    at_hover,
    check_axis,
    replace_controller,
)
from copterlab.trim import hover_trim


def loop_margins(airframe: Airframe, *, loops: tuple[str, ...] | None = None,
                 dt: float = DEFAULT_DT, gains=None, sensing=None) -> list[dict]:
    """Gain, phase and delay margins of each loop of the cascade at hover.

    Each loop is opened at its own output (the command it passes inwards)
    with every other loop closed; the discrete loop transfer function
    L(z) = −∂(loop output)/∂(injected signal) of the sampled closed loop,
    motors, servo, sample-and-hold and delays included, goes to
    python-control's ``stability_margins``. With ``sensing``
    (:func:`copterlab.sim.loop.sensing.resolve_sensing`) the board's linear element — the
    IMU's low-pass filter and sample hold (:func:`copterlab.sim.loop.sensing.sensor_chain`) —
    is in series with each loop; each row then says its delay (``sensor_delay_s``).
    """
    from copterlab.control.cascade import LOOP_NAMES
    from copterlab.control.linear import discrete_margins

    names = LOOP_NAMES if loops is None else loops
    for n in names:
        if n not in LOOP_NAMES:
            raise InputError(f"--loops: unknown loop {n!r} (one of {', '.join(LOOP_NAMES)})")
    trim = hover_trim(airframe, altitude_m=START_ALTITUDE_M)  # in ground effect, as flown
    ctrl = at_hover(airframe, build_controller(airframe, "pid", dt=dt, mode="position",
                                               gains=gains), trim, "position")
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -START_ALTITUDE_M
    x0 = trim.state(altitude_m=START_ALTITUDE_M)
    chain = None
    extra = {}
    if sensing is not None:
        from copterlab.sim.loop.sensing import chain_delay_s, sensor_chain

        SP, _ = sensing.pack(airframe, dt=dt)
        chain = sensor_chain(SP)
        extra = {"sensors": sensing.name, "sensor_delay_s": chain_delay_s(SP)}
    out = []
    for name in names:
        Phi, Gamma, c, d, ts = _opened_system(airframe, ctrl, trim, ref, x0, name, dt)
        m = discrete_margins(Phi, Gamma, c, d, ts, chain=chain)
        out.append({"loop": name, **m, **extra})
    return out


def _opened_system(airframe: Airframe, ctrl, trim, ref: np.ndarray, x0: np.ndarray,
                   name: str, dt: float) -> tuple:
    """(Φ, Γ, c, d, T) of the cascade ``ctrl`` opened at loop ``name``'s output, every
    other loop closed: z⁺ = Φz + Γv, y = cz + dv, v the injected signal and y the loop's
    own output, at the controller period T (the realization :func:`loop_margins` reads)."""
    from copterlab.control.cascade import C_BREAK, C_BREAK_VAL, CS_BREAK_OUT, LOOP_NAMES

    idx = LOOP_NAMES.index(name)
    # the loop's natural output at the operating point is its injection bias
    probe = ctrl.params.copy()
    probe[C_BREAK] = idx
    Pp = pack_params(airframe)
    cs = ctrl.state0.copy()
    _run_chunk(x0, trim.inputs, Pp, probe, cs, ref, dt, ctrl.ctrl_every * 25,
               ctrl.ctrl_every)
    bias = float(cs[CS_BREAK_OUT])

    def perturb(C, r, v, idx=idx, bias=bias):
        C[C_BREAK] = idx
        C[C_BREAK_VAL] = bias + v
        return C, r

    opened = replace_controller(ctrl, idx, bias)
    Phi, Gamma, z0, keep, _ = _period_jacobian(airframe, opened, ref, x0, trim.inputs,
                                               perturb, dt=dt)
    row = x0.size + CS_BREAK_OUT
    return (Phi[np.ix_(keep, keep)], Gamma[keep], Phi[row, keep], float(Gamma[row]),
            ctrl.ctrl_every * dt)


def hover_loop(airframe: Airframe, name: str, *, gains=None, dt: float = DEFAULT_DT) -> tuple:
    """(Φ, Γ, c, d, T) of loop ``name`` of the PID cascade (``gains``) opened at hover, in
    position mode, as :func:`loop_margins` takes it."""
    trim = hover_trim(airframe, altitude_m=START_ALTITUDE_M)
    ctrl = at_hover(airframe, build_controller(airframe, "pid", dt=dt, mode="position",
                                               gains=gains), trim, "position")
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -START_ALTITUDE_M
    return _opened_system(airframe, ctrl, trim, ref, trim.state(altitude_m=START_ALTITUDE_M),
                          name, dt)


def loops_of_axis(axis: str) -> tuple[str, ...]:
    """The cascade loops a step of ``axis`` goes through, outermost first."""
    check_axis(axis)
    if axis in ("roll", "pitch", "yaw"):
        return (f"attitude_{axis}", f"rate_{axis}")
    k = {"north": "n", "east": "e", "altitude": "d"}[axis]
    return (f"position_{k}", f"velocity_{k}")
