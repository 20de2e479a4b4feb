"""State estimators (layer 4): truth pass-through, complementary filters, error-state EKF.

``pack_estimator(kind, SP, profile)`` → ``EP``; ``estimator_init`` then
``estimator_step`` once per physics step after the sensors stage (the dispatch generated
from the registry, :mod:`copterlab.estimation.registry`). See docs/sensors.md.
"""

from copterlab.estimation import registry as _registry
from copterlab.estimation.layout import KINDS, pack_estimator
from copterlab.estimation.step import estimator_replay, new_estimator_state

__all__ = ["KINDS", "estimator_init", "estimator_replay", "estimator_step",
           "new_estimator_state", "pack_estimator"]


def __getattr__(name: str):
    if name in ("estimator_init", "estimator_step"):
        return getattr(_registry, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
