"""An estimator kind registered from outside copterlab, as a user's module would be
(tests/unit/test_new_estimator.py flies it): one module plus one registry entry, nothing
else edited (docs/contributing.md, "An estimator").

``mirror-cf`` is packed by ``pack_estimator`` under its own kind code and its kernels run
the complementary filter's, so a flight on it must equal the ``complementary`` flight
step for step.
"""

from __future__ import annotations

from copterlab.estimation.complementary import cf_init, cf_step
from copterlab.estimation.registry import EstimatorKind, register_estimator
from copterlab.jit import kernel

EST_MIRROR_CF = 90  # the packed kind, EP[EP_KIND]


@kernel
def mirror_init(EP, es, x0, t0) -> None:
    """The complementary filter's start."""
    cf_init(EP, es, x0, t0)


@kernel
def mirror_step(t, x, y, EP, es, xe, eo) -> None:
    """The complementary filter's step."""
    cf_step(t, x, y, EP, es, xe, eo)


ENTRY = EstimatorKind("mirror-cf", "the complementary filter under its own kind (a test)",
                      code=f"{__name__}:EST_MIRROR_CF", step=f"{__name__}:mirror_step",
                      init=f"{__name__}:mirror_init")


def register() -> None:
    register_estimator(ENTRY)
