"""Linear-system helpers on python-control (layer 6)."""

from __future__ import annotations

import numpy as np


def discrete_step(Phi: np.ndarray, Gamma: np.ndarray, c: np.ndarray, ts: float,
                  duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit-step response of z⁺ = Φ z + Γ r, y = c z (python-control ``step_response``)."""
    import control

    sys = control.ss(Phi, Gamma.reshape(-1, 1), c.reshape(1, -1), np.zeros((1, 1)), ts)
    n = int(round(duration / ts))
    t = np.arange(n + 1) * ts
    resp = control.step_response(sys, T=t)
    return np.asarray(resp.time), np.asarray(resp.outputs).reshape(-1)


def discrete_margins(Phi: np.ndarray, Gamma: np.ndarray, c: np.ndarray, d: float,
                     ts: float, *, n_freq: int = 4000, chain=None) -> dict:
    """Margins of the negative-feedback loop whose open-loop map is v → y with
    z⁺ = Φz + Γv, y = cz + dv (loop gain L = −G, closed by v = y).

    The realization is first reduced to its minimal part (the uncontrollable
    and unobservable modes of the opened cascade would otherwise leave
    near-cancelling pole/zero pairs whose narrow
    spikes fake crossovers). Margins are read off L(e^{jωT}) on a dense
    logarithmic grid up to the Nyquist frequency: the phase margin at the
    lowest-margin gain crossover, the gain margin at the lowest-margin phase
    crossover (−180°) where |L| < 1 (and the gain-reduction margin where
    |L| > 1), the delay margin = phase margin / gain-crossover
    frequency. Infinite margins are None. ``closed_loop_stable`` is from the
    eigenvalues of the loop closed by v = y: Φ + Γc/(1 − d).

    ``chain(w)`` (rad/s → complex array), when given, is a linear element in series
    with the loop — the sensors' filter and delays — whose response multiplies
    L(e^{jωT}) before the margins are read (``closed_loop_stable`` stays the loop's
    without it).
    """
    import math

    import control

    from copterlab.linearize import minimal_realization

    Am, Bm, Cm = minimal_realization(Phi, Gamma.reshape(-1, 1), -c.reshape(1, -1), 1e-9)
    Lm = control.ss(Am, Bm, Cm, np.array([[-d]]), ts)
    w = np.logspace(-2, math.log10(math.pi / ts * 0.999), n_freq)
    H = np.asarray(Lm(np.exp(1j * w * ts))).reshape(-1)
    if chain is not None:
        H = H * np.asarray(chain(w)).reshape(-1)
    mag = np.abs(H)
    ph = np.unwrap(np.angle(H))
    pm = None
    wgc = None
    for k in np.flatnonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) <= 0.0):
        f = (1.0 - mag[k]) / (mag[k + 1] - mag[k]) if mag[k + 1] != mag[k] else 0.0
        phase = ph[k] + f * (ph[k + 1] - ph[k])
        # phase margin: distance of the phase from −180° (mod 360°), in (−180°, 180°]
        margin = math.degrees(((phase % (2 * math.pi)) + 2 * math.pi) % (2 * math.pi) - math.pi)
        if pm is None or abs(margin) < abs(pm):
            pm = margin
            wgc = float(w[k] + f * (w[k + 1] - w[k]))
    # phase crossovers (phase ≡ −180° mod 360°): where |L| < 1 the gain may grow by
    # the margin; where |L| > 1 (conditionally stable loops, e.g. an open-loop
    # unstable plant) it may only shrink by the "reduction" margin
    gm_db = None
    wpc = None
    gr_db = None
    cells = np.floor((ph + math.pi) / (2 * math.pi))
    for k in np.flatnonzero(cells[:-1] != cells[1:]):
        g = -20 * math.log10(max(0.5 * (mag[k] + mag[k + 1]), 1e-300))
        if g >= 0 and (gm_db is None or g < gm_db):
            gm_db = g
            wpc = float(0.5 * (w[k] + w[k + 1]))
        elif g < 0 and (gr_db is None or g > gr_db):
            gr_db = g
    # at the Nyquist frequency z = −1 and L is real: a negative L there is a phase
    # crossover the grid, which stops just short of it, cannot see (the phase reaches
    # −180° at π/T without passing it)
    w_nyq = math.pi / ts
    h_nyq = complex(np.asarray(Lm(-1.0)).reshape(-1)[0])
    if chain is not None:
        h_nyq *= complex(np.asarray(chain(np.array([w_nyq]))).reshape(-1)[0])
    if h_nyq.real < 0.0 and abs(h_nyq.imag) <= 1e-9 * max(abs(h_nyq), 1e-300):
        g = -20 * math.log10(max(abs(h_nyq), 1e-300))
        if g >= 0 and (gm_db is None or g < gm_db):
            gm_db, wpc = g, w_nyq
        elif g < 0 and (gr_db is None or g > gr_db):
            gr_db = g
    delay = math.radians(pm) / wgc if (pm is not None and wgc and pm > 0) else None
    closed = np.linalg.eigvals(Phi + np.outer(Gamma, c) / (1.0 - d))
    return {"gain_margin_db": gm_db, "gain_reduction_margin_db": gr_db,
            "phase_margin_deg": pm, "delay_margin_s": delay,
            "phase_crossover_rad_s": wpc, "gain_crossover_rad_s": wgc,
            "closed_loop_stable": bool(np.max(np.abs(closed)) < 1.0 + 1e-9),
            "open_loop_unstable_poles": int(np.sum(np.abs(np.linalg.eigvals(Phi)) > 1 + 1e-9))}


def discrete_response(Phi: np.ndarray, Gamma: np.ndarray, c: np.ndarray, d: float,
                      ts: float, w: np.ndarray) -> np.ndarray:
    """The loop gain L(e^{jωT}) = −G at the frequencies ``w`` (rad/s) of the loop
    :func:`discrete_margins` reads (the same minimal realization)."""
    import control

    from copterlab.linearize import minimal_realization

    Am, Bm, Cm = minimal_realization(Phi, Gamma.reshape(-1, 1), -c.reshape(1, -1), 1e-9)
    Lm = control.ss(Am, Bm, Cm, np.array([[-d]]), ts)
    return np.asarray(Lm(np.exp(1j * np.asarray(w, dtype=float) * ts))).reshape(-1)
