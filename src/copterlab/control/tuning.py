"""Ziegler–Nichols ultimate-cycle tuning rules (layer 6).

From a loop's ultimate gain Ku (the proportional gain at which it starts to
oscillate) and the period Tu of that oscillation, the classic rules give
kp = a·Ku, Ti = b·Tu, Td = c·Tu. Finding Ku and Tu needs the closed loop flown,
which is the simulator's job (:func:`copterlab.sim.analyses.tuning.tune_zn`, layer 8): this
layer holds only the rules.
"""

from __future__ import annotations

# rule: (kp / Ku, Ti / Tu, Td / Tu); None where the rule has no such term
ZN_RULES = {"P": (0.5, None, None), "PI": (0.45, 1 / 1.2, None), "PID": (0.6, 0.5, 0.125)}


def zn_gains(ku: float, tu: float) -> dict:
    """Classic Ziegler–Nichols ultimate-cycle rules: kp, ki = kp/Ti, kd = kp·Td."""
    out = {}
    for name, (fk, fti, ftd) in ZN_RULES.items():
        kp = fk * ku
        out[name] = {"kp": kp, "ki": 0.0 if fti is None else kp / (fti * tu),
                     "kd": 0.0 if ftd is None else kp * ftd * tu}
    return out
