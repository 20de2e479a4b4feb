"""Paper 002: Yang, Xiang, Liu, Cui, "Mechanical Analysis and Modeling for Tricopter"
(seeds/002_eb3850674ed79812.txt), against copterlab.

Claims: its torque equilibrium equations (1)–(3) at copterlab's hover trim of
``tricopter-yang2014``; its state-space matrices and transfer matrix G(s) for
m = 5.4, l = 1, Ix = Iy = 0.92, Iz = 0.78; the P, PI and PID step responses of its
Figs. 4–7 at "gain k = 1" (read as kp = ki = kd = 1 on its own G(s)); then what
copterlab's cascaded PID and LQR achieve on the same vehicle.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy import signal

from copterlab.airframe import load_airframe
from copterlab.dynamics import net_wrench, pack_params
from copterlab.frames import axis_angle_rotmat, euler_to_rotmat
from copterlab.linearize import linearize
from copterlab.papers.claims import Claim, within
from copterlab.papers.figs import pyplot, save
from copterlab.papers.sources import PAPERS
from copterlab.sim.analyses.step import step_response
from copterlab.trim import hover_trim
from copterlab.units import G0

ID = "002"
TITLE, AUTHORS, SEED = PAPERS[ID].title, PAPERS[ID].authors, PAPERS[ID].seed
AIRFRAME = "tricopter-yang2014"

# printed parameters ("According to the design parameters of Reference [3]")
MASS_KG = 5.4
ARM_M = 1.0
IX = IY = 0.92
IZ = 0.78
GAIN_K = 1.0  # "at gain k = 1"
OSC_BAND = 0.10  # the "oscillation time" read as the settling time into ±10 % (ours)
OSC_PRINTED_S = (80.0, 100.0)
# (claim id, channel, inertia, controller, where the paper shows it)
PAPER_LOOPS = (("p_z", "Z", MASS_KG, "P", "Fig. 4(a)"),
               ("pid_z", "Z", MASS_KG, "PID", "Figs. 4(b) and 7"),
               ("p_phi", "φ/θ", IX, "P", "Fig. 5"),
               ("pi_phi", "φ/θ", IX, "PI", "Fig. 5"),
               ("pid_phi", "φ/θ", IX, "PID", "Figs. 5 and 6"))

SUMMARY = (
    "The paper balances the tricopter's torques at hover (eqs. 1–3), writes a decoupled "
    "linear model from total thrust and the three body moments to (z, φ, θ, ψ), and finds "
    "with Matlab that a PID 'at gain k = 1' oscillates for 80–100 s, concluding that PID "
    "control cannot achieve the desired states.",
    "copterlab reproduces its G(s) exactly (linearize with wrench inputs, no drag) and, "
    "reading 'gain k = 1' as kp = ki = kd = 1, the 80–100 s oscillation of its roll/pitch "
    "channel: the closed loop 0.92 s³ + s² + s + 1 has a pair at −0.022 ± 1.02j. With "
    "those gains the PI loops and the altitude PID are unstable and the P loops undamped. "
    "The fault is the gains and the missing rate loop, not PID: copterlab's cascaded PID "
    "settles a 10° roll step on the same vehicle in a third of a second. Its yaw balance "
    "(eq. 1) leaves out the tail tilt that copterlab's trim needs, and its printed B matrix "
    "disagrees with its own G(s).",
)

CAPTIONS = {
    "balance.png": "Hover trim of tricopter-yang2014: the terms of eqs. (1)–(3). Eq. (1)'s "
                   "reaction torques alone do not balance; the tail tilt's thrust lever "
                   "supplies the difference.",
    "paper_z.png": "The paper's Z channel 1/(5.4 s²) under P and PID with k = 1 (unity "
                   "feedback, ideal derivative), over the 2.5 s of its Figs. 4(b)/7 and over "
                   "18 s.",
    "paper_phi.png": "The paper's φ/θ channel 1/(0.92 s²) under P, PI and PID with k = 1: "
                     "over 18 s (its Fig. 5) and the PID over 200 s (its Fig. 6 shows 100 s), "
                     "with the ±10 % band.",
    "tuned.png": "The same vehicle on copterlab's full nonlinear model: 10° roll and 1 m "
                 "altitude steps with the cascaded PID and the LQR.",
}


# ---------------------------------------------------------------------------
@lru_cache(maxsize=1)
def airframe():
    """The paper's vehicle, tricopter-yang2014 (loaded once)."""
    return load_airframe(AIRFRAME)


@lru_cache(maxsize=1)
def trim():
    """Hover trim of the paper's vehicle."""
    return hover_trim(airframe())


def balance() -> dict:
    """The terms of eqs. (1)–(3) at copterlab's hover trim (N, N·m; body FRD).

    Eq. (1): the reaction ("torsional") torques b Ω² of rotors 1 and 2 against rotor 3.
    Eq. (2): the vertical thrusts' moments about the pitch axis (front lever 0.5 l, tail
    lever l; no counterweight, m0 = 0). Eq. (3): total vertical thrust against m g.
    """
    a, t = airframe(), trim()
    w = np.asarray(t.rotor_speeds_rad_s)
    alpha = float(t.servo_angles_rad[0])
    tail = a.servos[0].rotor - 1
    q = np.array([r.torque_coeff * wi**2 for r, wi in zip(a.rotors, w, strict=True)])
    thrust = np.array([r.thrust_coeff * wi**2 for r, wi in zip(a.rotors, w, strict=True)])
    n = [np.asarray(r.axis, float) for r in a.rotors]
    n[tail] = axis_angle_rotmat(np.asarray(a.servos[0].tilt_axis, float), alpha) @ n[tail]
    pos = [np.asarray(r.position_m, float) for r in a.rotors]
    f_up = np.array([thrust[i] * -n[i][2] for i in range(3)])  # along body −z
    yaw_lever = np.array([np.cross(pos[i], thrust[i] * n[i])[2] for i in range(3)])
    yaw_react = np.array([r.spin * q[i] * n[i][2] for i, r in enumerate(a.rotors)])
    pitch_react = float(sum(r.spin * q[i] * n[i][1] for i, r in enumerate(a.rotors)))
    f_body = sum(thrust[i] * n[i] for i in range(3))
    f_world = euler_to_rotmat(t.roll_rad, t.pitch_rad, 0.0) @ f_body
    P = pack_params(a, contact=False, drag=False)
    wrench = net_wrench(t.state(altitude_m=5.0), t.inputs, P)
    return {
        "speeds_rad_s": w, "tail_tilt_deg": math.degrees(alpha),
        "eq1_front_nm": float(q[0] + q[1]), "eq1_tail_nm": float(q[2]),
        "eq1_residual_nm": float(q[0] + q[1] - q[2]),
        "tail_lever_yaw_nm": float(yaw_lever[tail]),
        "reaction_yaw_nm": float(yaw_react.sum()),
        "eq2_residual_nm": float(f_up[0] * pos[0][0] + f_up[1] * pos[1][0]
                                 + f_up[2] * pos[2][0]),
        "eq2_front_nm": float(f_up[0] * pos[0][0] + f_up[1] * pos[1][0]),
        "eq2_tail_nm": float(-f_up[2] * pos[2][0]),
        "tail_reaction_pitch_nm": pitch_react,
        "eq3_lift_n": float(f_up.sum()), "weight_n": a.mass_kg * G0,
        "side_force_n": float(f_body[1]), "world_up_n": float(-f_world[2]),
        "net_torque_nm": float(np.max(np.abs(wrench[3:]))),
        "bank_deg": math.degrees(t.roll_rad),
    }


@lru_cache(maxsize=1)
def model():
    """Linear model at hover with the papers' wrench inputs (thrust T in N, body moments L,
    M, N in N·m), drag off."""
    return linearize(airframe(), inputs="wrench", drag=False)


def transfer_gains() -> dict:
    """Diagonal gains c of G_ii = c / s² (from the minimal realisation) and the largest
    off-diagonal numerator coefficient."""
    G = model().transfer_functions()
    gains, dens, off = [], [], 0.0
    for i in range(G.noutputs):
        for j in range(G.ninputs):
            num = np.trim_zeros(np.asarray(G.num_array[i, j], float), "f")
            den = np.asarray(G.den_array[i, j], float)
            if i == j:
                gains.append(float(num[-1] / den[0]))
                dens.append((den / den[0]).tolist())
            elif num.size:
                off = max(off, float(np.max(np.abs(num))))
    return {"gains": gains, "dens": dens, "off_diagonal_max": off}


def paper_loop(inertia: float, kind: str, k: float = GAIN_K) -> tuple[list, list]:
    """Closed-loop (num, den) of k·C(s) around 1/(I s²), unity feedback:
    P: k; PI: k (1 + 1/s); PID: k (1 + 1/s + s) (ideal derivative)."""
    c = {"P": [0.0, k, 0.0], "PI": [0.0, k, k], "PID": [k, k, k]}[kind]  # C·s as s², s, 1
    if kind == "P":
        return [k], [inertia, 0.0, k]
    num = np.trim_zeros(np.array(c), "f").tolist()
    den = np.polyadd([inertia, 0.0, 0.0, 0.0], c).tolist()
    return num, den


def _poly(c) -> str:
    n = len(c) - 1
    terms = [f"{v:g}" + ("" if n - i == 0 else " s" if n - i == 1 else f" s^{n - i}")
             for i, v in enumerate(c) if v]
    return " + ".join(terms)


def paper_poles(inertia: float, kind: str) -> np.ndarray:
    """Closed-loop poles of the paper's ``kind`` loop (P, PI or PID at k = 1) around
    1/(``inertia`` s²)."""
    return np.roots(paper_loop(inertia, kind)[1])


def paper_step(inertia: float, kind: str, t: np.ndarray) -> np.ndarray:
    """Unit-step response of the paper's ``kind`` loop around 1/(``inertia`` s²) at times
    ``t`` (s)."""
    num, den = paper_loop(inertia, kind)
    _, y = signal.step(signal.lti(num, den), T=t)
    return y


def settling_time(t: np.ndarray, y: np.ndarray, band: float) -> float | None:
    """Last time |y − 1| > band (None if it never settles within the window)."""
    out = np.flatnonzero(np.abs(y - 1.0) > band)
    if out.size == 0:
        return 0.0
    if out[-1] == len(t) - 1:
        return None
    return float(t[out[-1] + 1])


@lru_cache(maxsize=1)
def tuned_steps() -> dict:
    """copterlab's PID and LQR steps of roll and altitude on the nonlinear model (4 s),
    keyed by (axis, controller)."""
    a = airframe()
    return {(axis, c): step_response(a, axis, controller=c, duration=4.0, linear=False)
            for axis in ("roll", "altitude") for c in ("pid", "lqr")}


# ---------------------------------------------------------------------------
def claims() -> list[Claim]:
    """The paper's claims against copterlab: the hover balance of eqs. (1)–(3), its transfer
    matrix, and its P/PI/PID loops and their oscillation time."""
    out: list[Claim] = []
    b = balance()
    out.append(Claim(
        "eq1_yaw_balance", "Eq. (1): at hover the torsional torques balance, f1·l1' + f2·l2' "
        "= f3·l3' (rotors 1 and 2 against rotor 3).", 0.0, b["eq1_residual_nm"], "N·m",
        within(0.0, b["eq1_residual_nm"], abs_=1e-3 * b["eq1_tail_nm"]),
        f"At copterlab's hover trim (rotors {b['speeds_rad_s'][0]:.1f}, "
        f"{b['speeds_rad_s'][1]:.1f}, {b['speeds_rad_s'][2]:.1f} rad/s) rotors 1 + 2 react "
        f"{b['eq1_front_nm']:.3f} N·m and rotor 3 {b['eq1_tail_nm']:.3f} N·m: equal rotors "
        "make twice the reaction on the front pair. The balance needs the tail tilt, which "
        f"eq. (1) omits: {b['tail_tilt_deg']:+.2f}° tilts rotor 3's thrust to a yaw lever of "
        f"{b['tail_lever_yaw_nm']:+.3f} N·m against the net reaction "
        f"{b['reaction_yaw_nm']:+.3f} N·m (body z down); the trim's net torque is "
        f"{b['net_torque_nm']:.1e} N·m. Without tilt, eq. (1) with eqs. (2)–(3) would make "
        "rotor 3 carry twice a front rotor's thrust, which is why the paper needs a "
        "counterweight m0 in eq. (2)."))
    out.append(Claim(
        "eq2_pitch_balance", "Eq. (2): F1·l1 + F2·l2 + m0·g·l0 = F3·l3 (no pitch about the "
        "centre of gravity).", 0.0, b["eq2_residual_nm"], "N·m",
        within(0.0, b["eq2_residual_nm"], abs_=1e-3 * b["eq2_tail_nm"]),
        f"copterlab's vehicle has its CoM at the rotor centroid and no counterweight "
        f"(m0 = 0): at trim the front pair's moment {b['eq2_front_nm']:.4f} N·m (levers "
        f"0.5 l) balances the tail's {b['eq2_tail_nm']:.4f} N·m (lever l) to "
        f"{abs(b['eq2_residual_nm']) / b['eq2_tail_nm']:.2%}. The remainder is a term "
        f"eq. (2) omits: the tilted tail rotor's reaction torque has a pitch component "
        f"({b['tail_reaction_pitch_nm']:+.4f} N·m), which the trim balances too."))
    out.append(Claim(
        "eq3_lift_balance", "Eq. (3): F1 + F2 + F3 = m g + m0 g.", b["weight_n"],
        b["eq3_lift_n"], "N", within(b["weight_n"], b["eq3_lift_n"], rel=1e-3),
        f"Sum of the rotors' thrust components along body −z at trim against m g = "
        f"{b['weight_n']:.4f} N (m0 = 0). They fall {b['weight_n'] - b['eq3_lift_n']:.4f} N "
        f"short because the trim banks {b['bank_deg']:.2f}° to cancel the tilted tail's "
        f"side force ({b['side_force_n']:+.3f} N), which then carries part of the weight: the "
        f"total thrust's vertical component in the world is {b['world_up_n']:.4f} N."))

    lm = model()
    A, B, C = lm.A, lm.B, lm.C
    nz_a = int(np.count_nonzero(np.abs(A) > 1e-9))
    sv = lm.state_names.index
    out.append(Claim(
        "state_space_A", "Eq. (14): the printed A (10 × 10) has four nonzero entries (ones).",
        4, {"n_states": A.shape[0], "nonzero": nz_a,
            "dvn_dtheta": float(A[sv("vel_n_m_s"), sv("att_y_rad")]),
            "dve_dphi": float(A[sv("vel_e_m_s"), sv("att_x_rad")])}, "1/s, m/s²",
        False,
        "copterlab's hover model (linearize, wrench inputs, no drag) has 12 states (position, "
        "velocity, attitude error, body rates) and 8 nonzero entries: six integrator links "
        "and the two gravity couplings by which tilting moves the vehicle (∂v̇_n/∂θ = −g, "
        "∂v̇_e/∂φ = +g). Four links cannot integrate all six rates and accelerations; the "
        "output channels z, φ, θ, ψ, which are all G(s) uses, are unaffected."))
    bz = float(B[sv("vel_d_m_s"), 0])
    bth = float(B[sv("q_rad_s"), 2])
    out.append(Claim(
        "state_space_B", "Eq. (14): B puts 1/m of u(1) (total thrust) into the x, y and z "
        "accelerations, and L/Ix, 2L/Iy, l/Iz of u(2)–u(4) into φ̈, θ̈, ψ̈.",
        {"thrust_to_x_y_z": [1 / MASS_KG] * 3, "pitch": 2 * ARM_M / IY},
        {"thrust_to_n_e_d": [float(B[sv("vel_n_m_s"), 0]), float(B[sv("vel_e_m_s"), 0]), bz],
         "pitch": bth, "roll": float(B[sv("p_rad_s"), 1]),
         "yaw": float(B[sv("r_rad_s"), 3])}, "1/kg, 1/(kg·m²)", False,
        f"At hover the thrust acts along the vertical only: ∂v̇/∂T = (0, 0, {bz:.4f}) "
        "(NED, down positive; 1/m up). The paper's own G(s) has 1/(0.92 s²) for θ, which is "
        f"copterlab's 1/Iy = {bth:.4f}, not its printed 2L/Iy = {2 * ARM_M / IY:.4f} with "
        "l = 1: the B entry and the transfer matrix disagree."))
    crow = [int(np.count_nonzero(np.abs(r) > 1e-12)) for r in C]
    out.append(Claim(
        "state_space_C", "Eq. (14): the outputs Y = (z, φ, θ, ψ), C picking one state each.",
        "one state per output", {"states_per_output": crow,
                                 "output_names": list(lm.output_names)}, "", crow == [1] * 4,
        "copterlab's C for outputs z (altitude, up), roll, pitch, yaw at hover: each row "
        "selects a single state (−pos_d, att_x, att_y, att_z)."))
    tg = transfer_gains()
    expect = [1 / MASS_KG, 1 / IX, 1 / IY, 1 / IZ]
    ok = (all(within(e, g, rel=1e-6) for e, g in zip(expect, tg["gains"], strict=True))
          and all(np.allclose(d, [1.0, 0.0, 0.0], atol=1e-9) for d in tg["dens"])
          and tg["off_diagonal_max"] == 0.0)
    out.append(Claim(
        "transfer_matrix", "Eq. (15): G(s) = diag(1/(5.4 s²), 1/(0.92 s²), 1/(0.92 s²), "
        "1/(0.78 s²)) from (thrust, L, M, N) to (z, φ, θ, ψ).",
        [f"1/({m} s²)" for m in (MASS_KG, IX, IY, IZ)],
        {"diagonal_gain_over_s2": tg["gains"], "off_diagonal_max": tg["off_diagonal_max"]},
        "1/kg, 1/(kg·m²)", ok,
        "linearize(tricopter-yang2014, inputs='wrench', drag=False).transfer_functions(): "
        "every diagonal channel is c/s² with c = 1/m, 1/Ix, 1/Iy, 1/Iz, and every "
        "off-diagonal one is zero."))

    t18 = np.linspace(0.0, 18.0, 3601)
    for cid, ch, inertia, kind, fig in PAPER_LOOPS:
        poles = paper_poles(inertia, kind)
        re = float(np.max(poles.real))
        y = paper_step(inertia, kind, t18)
        verdict = ("unstable" if re > 1e-9 else "stable" if re < -1e-9
                   else "undamped (marginally stable)")
        why = {"P": "a double integrator under P oscillates undamped at every gain: bounded, "
                    "never settling, so the figure (not available as data) cannot be judged.",
               "PI": "no s² term, so by Routh's criterion it is unstable at every k.",
               "PID": "stable only if k > I (Routh: k·k > I·k); "
                      + (f"here 1 < {inertia}: unstable, its 2.5 s window hides growth that "
                         f"doubles every {math.log(2) / max(re, 1e-12):.1f} s."
                         if re > 0 else f"here 1 > {inertia}: stable, barely damped.")}[kind]
        out.append(Claim(
            cid, f"{fig}: {kind} control of channel {ch} at gain k = 1, plotted as a bounded "
            "step response.", "bounded step response",
            {"closed_loop_poles": [[float(p.real), float(p.imag)] for p in poles],
             "max_real_part": re, "y_at_2_5_s": float(np.interp(2.5, t18, y)),
             "verdict": verdict}, "1/s", None if kind == "P" else re < -1e-9,
            f"Our reading of k = 1: kp = ki = kd = 1, unity feedback, ideal derivative, on "
            f"the paper's own 1/({inertia} s²) (scipy); characteristic polynomial "
            f"{_poly(paper_loop(inertia, kind)[1])}: {why}"))

    t = np.linspace(0.0, 400.0, 40001)
    y = paper_step(IX, "PID", t)
    ts10 = settling_time(t, y, OSC_BAND)
    ts5 = settling_time(t, y, 0.05)
    ts2 = settling_time(t, y, 0.02)
    pole = max(paper_poles(IX, "PID"), key=lambda p: p.real)
    out.append(Claim(
        "oscillation_80_100s", "Conclusion, Fig. 6: 'oscillation time tends to about 80–100 "
        "seconds' for PID at gain k = 1 (channel φ/θ).", list(OSC_PRINTED_S),
        {"settle_10pct_s": ts10, "settle_5pct_s": ts5, "settle_2pct_s": ts2,
         "dominant_pole": [float(pole.real), float(pole.imag)],
         "peak": float(np.max(y))}, "s",
        ts10 is not None and OSC_PRINTED_S[0] <= ts10 <= OSC_PRINTED_S[1],
        f"The closed loop 0.92 s³ + s² + s + 1 has a pair at {pole.real:.4f} ± "
        f"{abs(pole.imag):.3f}j (decay time {-1 / pole.real:.0f} s, period "
        f"{2 * math.pi / abs(pole.imag):.1f} s): the step response peaks at "
        f"{np.max(y):.2f} and stays within ±10 % after {ts10:.1f} s (±5 %: {ts5:.0f} s, "
        f"±2 %: {ts2:.0f} s). 'Oscillation time' is read as the ±10 % settling time; the "
        "80–100 s follows from those gains."))

    st = tuned_steps()
    rp, ap = st[("roll", "pid")].metrics, st[("altitude", "pid")].metrics
    rl, al = st[("roll", "lqr")].metrics, st[("altitude", "lqr")].metrics
    out.append(Claim(
        "pid_cannot", "Abstract, conclusion: 'the PID method can not achieve the desired "
        "states' of the tricopter.", "cannot",
        {"roll_10deg_settling_s": rp["settling_time_s"],
         "roll_overshoot_pct": rp["overshoot_pct"],
         "altitude_1m_settling_s": ap["settling_time_s"],
         "altitude_overshoot_pct": ap["overshoot_pct"]}, "s, %",
        not (rp["settling_time_s"] is not None and ap["settling_time_s"] is not None),
        "copterlab's cascaded PID (position → velocity → attitude → rate loops, the shipped "
        "default gains, 500 Hz) on tricopter-yang2014 on the full nonlinear model: 2 % "
        "settling of a 10° roll step and a 1 m altitude step (copterlab step). The rate "
        "loop supplies the damping that a PID around the attitude double integrator lacks "
        "at k = 1."))
    out.append(Claim(
        "other_method", "Conclusion: PID 'need other method to improve'.", "another method",
        {"lqr_roll_10deg_settling_s": rl["settling_time_s"],
         "lqr_altitude_1m_settling_s": al["settling_time_s"]}, "s", None,
        "copterlab's LQR (Bryson's rule, integral action) on the same vehicle also settles "
        "both steps, but no better than the cascaded PID: another method is not needed, "
        "better gains and structure are. A recommendation, not a testable statement."))
    return out


# ---------------------------------------------------------------------------
def figures(out_dir: str | Path) -> list[Path]:
    """Draw the page's figures (the CAPTIONS) as PNG files into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    plt = pyplot()
    paths = []

    b = balance()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6))
    axes[0].bar(["rotors 1+2\nreaction", "rotor 3\nreaction", "tail tilt\nlever"],
                [b["eq1_front_nm"], b["eq1_tail_nm"], abs(b["tail_lever_yaw_nm"])],
                color=["tab:blue", "tab:orange", "tab:green"])
    axes[0].set_title("eq. (1): yaw (N·m)")
    axes[1].bar(["front pair", "tail"], [b["eq2_front_nm"], b["eq2_tail_nm"]])
    axes[1].set_title("eq. (2): pitch moments (N·m)")
    axes[2].bar(["lift", "m g"], [b["eq3_lift_n"], b["weight_n"]])
    axes[2].set_title("eq. (3): vertical (N)")
    for a in axes:
        a.grid(True, axis="y", alpha=0.3)
    paths.append(save(plt, fig, out / "balance.png"))

    for fname, inertia, spans in (("paper_z.png", MASS_KG, (2.5, 18.0)),
                                  ("paper_phi.png", IX, (18.0, 200.0))):
        fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
        for ax, span in zip(axes, spans, strict=True):
            t = np.linspace(0.0, span, 4001)
            kinds = [k for _, _, i, k, _ in PAPER_LOOPS if i == inertia] if span <= 18.0 \
                else ["PID"]
            for kind in kinds:
                y = paper_step(inertia, kind, t)
                ax.plot(t, np.clip(y, -1.0, 3.0), label=kind)
            if span > 18.0:
                for lvl in (1 - OSC_BAND, 1 + OSC_BAND):
                    ax.axhline(lvl, color="k", lw=0.5, ls=":")
            ax.set_ylim(-1.0, 3.0)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("output (clipped to −1…3)")
            ax.set_title(f"1/({inertia} s²), k = 1, 0–{span:g} s")
            ax.grid(True, alpha=0.3)
            ax.legend()
        paths.append(save(plt, fig, out / fname))

    st = tuned_steps()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, axis, scale, unit in ((axes[0], "roll", 180 / math.pi, "deg"),
                                  (axes[1], "altitude", 1.0, "m")):
        for c in ("pid", "lqr"):
            r = st[(axis, c)]
            ax.plot(r.time_s, r.response * scale, label=f"{c} (settles "
                    f"{r.metrics['settling_time_s']:.2f} s)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{axis} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend()
    paths.append(save(plt, fig, out / "tuned.png"))
    return paths
