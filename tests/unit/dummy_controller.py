"""A controller kind registered from outside copterlab, as a user's module would be
(tests/unit/test_new_kind.py flies it): one module plus one registry entry, nothing
else edited (docs/contributing.md, "A controller").

``mirror`` packs the cascade's parameters under its own kind code and its step runs the
cascade's law, so a hover flown on it must equal the ``pid`` hover step for step.
"""

from __future__ import annotations

import numpy as np

from copterlab.control.cascade import CS_SIZE, cascade_wrench
from copterlab.control.registry import ControllerKind, register_controller
from copterlab.jit import kernel

CTRL_MIRROR = 90  # the packed kind, C[0]


def _build(airframe, gains, dt, dt_c, mode, options):
    from copterlab.control.config import pack_cascade

    C = pack_cascade(airframe, gains, physics_dt=dt, mode=mode)
    C[0] = CTRL_MIRROR
    return C, np.zeros(CS_SIZE), {"gains_source": gains.source}


@kernel
def mirror_step(x, ref, C, cs, v_bus, wrench, u_out) -> int:
    """The cascade's law: writes the wrench; no flags at this stage."""
    cascade_wrench(x, ref, C, cs, wrench)
    return 0


ENTRY = ControllerKind("mirror", "the cascade's law under its own kind (a test kind)",
                       _build, lambda airframe: CS_SIZE, "control/gains/<airframe>.toml",
                       code=f"{__name__}:CTRL_MIRROR", step=f"{__name__}:mirror_step",
                       wrench_out=True)


def register() -> None:
    register_controller(ENTRY)
