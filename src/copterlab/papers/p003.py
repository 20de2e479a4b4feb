"""Paper 003: Soto, Lory, Velamuri, Young, "Comprehensive Design and Modeling of a
Quadcopter" (seeds/003_78ef56ffcb3db4cd.txt), against copterlab.

Claims: its rotation matrices (eqs. 3–4), its inertia (ER 4), its flight time (ER 3),
its LQR parameters (eq. 21) and the three performance requirements flown on
``quad-x-f450``.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from copterlab.airframe import Component, load_airframe, mass_properties
from copterlab.airframe.paper_inertia import soto_izz
from copterlab.budget import compute_budget
from copterlab.frames import euler_to_quat, euler_to_rotmat
from copterlab.linearize import linearize
from copterlab.missions import load_mission
from copterlab.missions.reference import REF_POS, REF_SIZE, hold_reference
from copterlab.papers.claims import Claim, within
from copterlab.papers.figs import pyplot, save
from copterlab.papers.sources import PAPERS
from copterlab.sim import build_controller, simulate_closed_loop
from copterlab.sim.flights.flight import fly_mission
from copterlab.trim import hover_trim

ID = "003"
TITLE, AUTHORS, SEED = PAPERS[ID].title, PAPERS[ID].authors, PAPERS[ID].seed
AIRFRAME = "quad-x-f450"

# The paper's printed numbers (ER 3, ER 4, eq. 21).
M_TOTAL_KG = 1.5  # "the projected weight of the quadcopter will be 1.5 kg"
M_MOTOR_KG = 0.046
ROD_M = 0.45  # F450 diameter; "the radius of the rotor will be half the length of the rod"
IXX_PRINTED = 0.01576
IZZ_PRINTED = 0.02041
FLIGHT_TIME_PRINTED_MIN = 4.29
BATTERY_AH = 6.0
MOTOR_MAX_A = 21.0
LQR_MASS_KG = 1.552
LQR_IXX = 0.00005
LQR_IZZ = 0.0001
DISTURBANCE_ROLL_DEG = 5.0  # initial roll for the LQR comparison (ours)
MISSIONS = ("hover", "circle", "path")

SUMMARY = (
    "The paper designs an F450-class quadcopter from off-the-shelf parts, derives its "
    "equations of motion, estimates its inertia and flight time, and reports that an LQR "
    "flew its three performance requirements (hover 2 min at 1 m; a 2 m circle at 0.5 m/s; "
    "a 5 m + 5 m path with a 90° yaw and a landing at ≤ 1 cm/s).",
    "Its equations of motion are standard, but two of its numbers are not: its Izz counts one "
    "of its two rods, so the planar model breaks the perpendicular-axis theorem, and its "
    "flight time divides the battery capacity by the motors' maximum current, which a "
    "hovering quadcopter never draws. Its LQR simulation used inertias about 300 times "
    "smaller than its own estimate; a controller designed with them is unstable on the "
    "vehicle. The three missions themselves are flown by copterlab's cascaded PID on "
    "quad-x-f450 (the paper's parts) and pass.",
)

CAPTIONS = {
    "inertia.png": "Moments of inertia (log scale): the paper's printed values, its own rod "
                   "and point-motor model computed by copterlab's component model, the "
                   "quad-x-f450 component model, and the values of its LQR simulation (eq. 21).",
    "flight_time.png": "Flight time: the paper's capacity / (4 × maximum current) against "
                       "copterlab's coupled motor–battery hover budget; and the currents each "
                       "assumes.",
    "lqr.png": "Roll after a 5° disturbance at hover on quad-x-f450: copterlab's LQR designed "
               "on the vehicle's own mass and inertia, and the same design on the paper's "
               "eq. 21 parameters (m = 1.552 kg, Ixx = Iyy = 5e-5, Izz = 1e-4 kg·m²).",
    "missions.png": "The three performance requirements flown on quad-x-f450 with the cascaded "
                    "PID (full nonlinear model): horizontal track and altitude, each with its "
                    "reference.",
}


# ---------------------------------------------------------------------------
def paper_parts() -> list[Component]:
    """The paper's inertia model (ER 4): two crossed rods of m_body/2 each, four point
    motors at r = l/2; m_body = total − motors = 1.316 kg."""
    m_body = M_TOTAL_KG - 4 * M_MOTOR_KG
    r = ROD_M / 2
    parts = [Component("rod", "rod x", m_body / 2, (0.0, 0.0, 0.0), length_m=ROD_M,
                       axis=(1.0, 0.0, 0.0)),
             Component("rod", "rod y", m_body / 2, (0.0, 0.0, 0.0), length_m=ROD_M,
                       axis=(0.0, 1.0, 0.0))]
    for x, y in ((r, 0.0), (-r, 0.0), (0.0, r), (0.0, -r)):
        parts.append(Component("point", "motor", M_MOTOR_KG, (x, y, 0.0)))
    return parts


def paper_model_inertia() -> np.ndarray:
    """Diagonal (Ixx, Iyy, Izz) of the paper's own model by the component model, kg·m²."""
    return np.diag(np.array(mass_properties(paper_parts()).inertia_kg_m2))


def printed_rz(psi: float) -> np.ndarray:
    """Eq. (3) as printed: R_z(ψ) = [[cψ, sψ, 0], [sψ, cψ, 0], [0, 0, 1]]."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def printed_r_b_in_i(phi: float, theta: float, psi: float) -> np.ndarray:
    """Eq. (4) as printed (the product R_z R_y R_x written out)."""
    sf, cf, st, ct, sp, cp = (math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
                              math.sin(psi), math.cos(psi))
    return np.array([
        [cp * ct, sf * st * cp - sp * cf, sf * sp + st * cf * cp],
        [sp * ct, sf * sp * st + cf * cp, -sf * cp + sp * st * cf],
        [-st, sf * ct, cf * ct]])


def _random_angles(n: int = 200, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-math.pi, math.pi, n),
                            rng.uniform(-1.4, 1.4, n), rng.uniform(-math.pi, math.pi, n)])


def rotation_errors() -> dict:
    """Max |entry| differences of eq. (4) against frames.euler_to_rotmat, and of eq. (3)
    against the true R_z, over random angles; det of the printed R_z."""
    ang = _random_angles()
    e4 = max(float(np.max(np.abs(printed_r_b_in_i(*a) - euler_to_rotmat(*a)))) for a in ang)
    e3 = max(float(np.max(np.abs(printed_rz(a[2]) - euler_to_rotmat(0.0, 0.0, a[2]))))
             for a in ang)
    dets = [float(np.linalg.det(printed_rz(a[2]))) for a in ang]
    return {"eq4_max_abs_diff": e4, "eq3_max_abs_diff": e3, "eq3_det_min": min(dets),
            "eq3_det_max": max(dets)}


@lru_cache(maxsize=1)
def airframe():
    """quad-x-f450, the vehicle copterlab flies for this paper (loaded once)."""
    return load_airframe(AIRFRAME)


@lru_cache(maxsize=1)
def budget():
    """copterlab's power and flight-time budget of quad-x-f450."""
    return compute_budget(airframe())


def lqr_model_airframe():
    """quad-x-f450 as the paper's LQR saw it: eq. (21) mass and inertia."""
    a = airframe()
    inertia = ((LQR_IXX, 0.0, 0.0), (0.0, LQR_IXX, 0.0), (0.0, 0.0, LQR_IZZ))
    return dataclasses.replace(a, mass=dataclasses.replace(a.mass, mass_kg=LQR_MASS_KG,
                                                           inertia_kg_m2=inertia))


def _lqr_closed_loop_eigs(ctrl) -> np.ndarray:
    """Eigenvalues of the real vehicle's hover linearization (with the LQR's integrators)
    closed by the packed LQR ``ctrl`` (designed on any model of it)."""
    from copterlab.control.lqr import LQ_HEADER, LQ_NZ

    a = airframe()
    nr, ns = a.n_rotors, a.n_servos
    m = nr + ns
    nz = int(ctrl.params[LQ_NZ])
    o = LQ_HEADER + nr + ns + m
    K = ctrl.params[o : o + m * nz].reshape(m, nz)
    lm = linearize(a, outputs=("z",), inputs="actuators")
    A, B = lm.A, lm.B
    n = A.shape[0]
    ci = np.zeros((4, n))
    ci[0:3, 0:3] = np.eye(3)
    ci[3, 8] = 1.0  # yaw component of the attitude error (the LQR's integrator layout)
    Aa = np.block([[A, np.zeros((n, 4))], [ci, np.zeros((4, 4))]])
    Ba = np.vstack([B, np.zeros((4, m))])
    return np.linalg.eigvals(Aa - Ba @ K)


@lru_cache(maxsize=1)
def lqr_runs() -> dict:
    """Both LQR designs flown on the real vehicle from hover with a roll disturbance."""
    a = airframe()
    trim = hover_trim(a)
    x0 = trim.state(altitude_m=1.0)
    x0[6:10] = euler_to_quat(math.radians(DISTURBANCE_ROLL_DEG), 0.0, 0.0)
    ref = np.zeros(REF_SIZE)
    ref[REF_POS + 2] = -1.0
    out = {}
    for key, model in (("vehicle", a), ("paper", lqr_model_airframe())):
        ctrl = build_controller(model, "lqr")
        res = simulate_closed_loop(a, hold_reference(ref), 10.0, controller=ctrl, x0=x0,
                                   u0=trim.inputs, log_every=10)
        out[key] = {"time_s": res.time_s, "roll_deg": np.degrees(res.euler_rad[:, 0]),
                    "status": res.status,
                    "max_real_eig": float(np.max(_lqr_closed_loop_eigs(ctrl).real))}
    return out


@lru_cache(maxsize=1)
def flights() -> dict:
    """Each of MISSIONS flown by quad-x-f450 with the default controller, by mission name."""
    a = airframe()
    return {m: fly_mission(a, load_mission(m)) for m in MISSIONS}


# ---------------------------------------------------------------------------
def claims() -> list[Claim]:
    """The paper's claims against copterlab: rotation matrices (3)–(4), inertias, the
    flight-time formula, and its LQR's inertia and performance on the vehicle."""
    out: list[Claim] = []
    rot = rotation_errors()
    out.append(Claim(
        "rz_eq3", "Eq. (3): R_z(ψ) = [[cos ψ, sin ψ, 0], [sin ψ, cos ψ, 0], [0, 0, 1]].",
        "[[cψ, sψ, 0], [sψ, cψ, 0], [0, 0, 1]]",
        {"det_min": rot["eq3_det_min"], "det_max": rot["eq3_det_max"],
         "max_abs_diff_to_Rz": rot["eq3_max_abs_diff"]}, "",
        rot["eq3_det_min"] > 1.0 - 1e-12 and rot["eq3_max_abs_diff"] < 1e-12,
        "As printed both off-diagonal sines are positive, so the matrix is not a rotation "
        "(det = cos 2ψ, computed over 200 random angles); the true R_z has −sin ψ in row 1. "
        "A typo: eq. (4) is right."))
    out.append(Claim(
        "rotation_eq4", "Eq. (4): R_BinI = R_z R_y R_x, written out, maps body vectors to the "
        "inertial frame (ZYX roll, pitch, yaw).", "R_z R_y R_x (printed entries)",
        rot["eq4_max_abs_diff"], "", rot["eq4_max_abs_diff"] < 1e-12,
        "Largest entry difference between the printed matrix and copterlab's "
        "frames.euler_to_rotmat (R_wb, ZYX) over 200 random attitudes."))

    ixx, iyy, izz = paper_model_inertia()
    out.append(Claim(
        "ixx_iyy", "ER 4: Ixx = Iyy = (1/12)(m_body/2) l² + 2 m_motor r² = 0.01576 kg·m² "
        "(m_body = 1.316 kg, l = 0.45 m, m_motor = 0.046 kg, r = 0.225 m).",
        IXX_PRINTED, float(ixx), "kg·m²", within(IXX_PRINTED, ixx, abs_=5e-6),
        f"copterlab's component model of the paper's own parts (two rods of m_body/2, four "
        f"point motors) gives Ixx = {ixx:.6f}, Iyy = {iyy:.6f}: reproduced to the printed "
        "5 decimals."))
    formula_izz = soto_izz(M_TOTAL_KG - 4 * M_MOTOR_KG, ROD_M, M_MOTOR_KG, ROD_M / 2)
    out.append(Claim(
        "izz", "ER 4: Izz = (1/12)(m_body/2) l² + 4 m_motor r² = 0.02041 kg·m².",
        IZZ_PRINTED, float(izz), "kg·m²", within(IZZ_PRINTED, izz, abs_=5e-6),
        f"The model is planar, so Izz = Ixx + Iyy = {ixx + iyy:.5f} (perpendicular-axis "
        f"theorem; the component model gives {izz:.5f}). The paper's formula "
        f"({formula_izz:.5f}, its printed number) counts one rod about z where both rods "
        f"turn; the missing rod is {(M_TOTAL_KG - 4 * M_MOTOR_KG) / 2 * ROD_M**2 / 12:.5f}."))

    b = budget()
    simple = BATTERY_AH / (4 * MOTOR_MAX_A) * 60.0
    out.append(Claim(
        "flight_time_formula", "ER 3: flight time = Ah / (4 × A) = 6 Ah / (4 × 21 A) = "
        "0.07 h = 4.29 min.", FLIGHT_TIME_PRINTED_MIN, b.simple_flight_time_min, "min",
        within(FLIGHT_TIME_PRINTED_MIN, b.simple_flight_time_min, abs_=0.005),
        f"The arithmetic reproduces: copterlab's simple estimate (capacity over n × motor "
        f"rated current, from the quad-x-f450 preset's 6000 mAh and 21 A) is "
        f"{b.simple_flight_time_min:.4f} min (by hand {simple:.4f} min)."))
    out.append(Claim(
        "flight_time", "ER 3: the drone flies 4.29 min on its 6000 mAh battery (9 min at "
        "50 % output).", FLIGHT_TIME_PRINTED_MIN, b.flight_time_min, "min",
        within(FLIGHT_TIME_PRINTED_MIN, b.flight_time_min, rel=0.1),
        f"compute_budget('{AIRFRAME}'): hovering {b.mass_kg:.3f} kg takes "
        f"{b.hover_current_a:.1f} A from the pack ({b.hover_power_w:.0f} W, throttle "
        f"{b.hover_throttle:.3f}), not 4 × 21 = 84 A, so 80 % of the pack lasts "
        f"{b.flight_time_min:.1f} min. '50 % output doubles the flight time' does not apply "
        "either: hover thrust is fixed by the weight, and propeller power grows as "
        "thrust^1.5."))

    pi = np.array([ixx, iyy, izz])
    ratio = pi / np.array([LQR_IXX, LQR_IXX, LQR_IZZ])
    pre = np.diag(np.array(airframe().mass.inertia_kg_m2))
    out.append(Claim(
        "lqr_inertia", "Eq. (21): the LQR simulation uses m = 1.552 kg, Ixx = Iyy = 0.00005, "
        "Izz = 0.0001 kg·m².", [LQR_IXX, LQR_IXX, LQR_IZZ],
        {"paper_model_inertia": pi.tolist(), "ratio": ratio.tolist()}, "kg·m²", False,
        f"The paper's own inertia model (row ixx_iyy, izz; computed) is {ratio[0]:.0f} times "
        f"larger about x and y and {ratio[2]:.0f} times about z (its printed Izz gives "
        f"{IZZ_PRINTED / LQR_IZZ:.0f}); the component model of the real parts (quad-x-f450: "
        f"{pre[0]:.4f}, {pre[1]:.4f}, {pre[2]:.4f}) is {pre[0] / LQR_IXX:.0f} times larger. "
        f"Its mass 1.552 kg is not the 1.5 kg it projects either."))
    lq = lqr_runs()
    out.append(Claim(
        "lqr_on_vehicle", "Controller: an LQR on the linearised model with the eq. (21) "
        "parameters (Q, R by trial and error) flies the three tasks (Figs. 2–6).",
        "flies the tasks", {"max_real_eig_paper_design": lq["paper"]["max_real_eig"],
                            "max_real_eig_vehicle_design": lq["vehicle"]["max_real_eig"],
                            "max_roll_deg_paper_design":
                                float(np.max(np.abs(lq["paper"]["roll_deg"])))},
        "1/s, deg", lq["paper"]["max_real_eig"] < 0.0,
        "The paper gives neither Q nor R, so copterlab's LQR (Bryson's rule, integral action) "
        "is designed twice on quad-x-f450's hover linearization: with the vehicle's own mass "
        "and inertia, and with eq. (21)'s. Both are closed around the real vehicle's "
        "linearization (eigenvalues) and flown on the nonlinear model from a "
        f"{DISTURBANCE_ROLL_DEG:g}° roll at hover. With the paper's parameters the gains are "
        "about 300 times too weak in attitude: the closed loop is unstable and the vehicle "
        "rolls over; with the vehicle's own it recovers. The paper's simulation worked "
        "because its plant had the same too-small inertia."))

    for name, f in flights().items():
        reqs = {r.name: r.value for r in f.requirements}
        failed = [r.name for r in f.requirements if not r.passed]
        text = {"hover": "Performance requirement 1: hover 1 m above ground for 2 minutes.",
                "circle": "Performance requirement 2: a circle of radius 2 m at 1 m altitude "
                          "and 0.5 m/s for at least 1 minute.",
                "path": "Performance requirement 3: take off to 1 m, 5 m at 1 m/s, hover, yaw "
                        "90° left, 5 m, hover, land at no more than 1 cm/s."}[name]
        out.append(Claim(
            f"mission_{name}", text + " The paper reports it met.", "met",
            {"passed": f.passed, **reqs}, "m, m/s, deg (per requirement)", bool(f.passed),
            f"copterlab fly {name} --airframe {AIRFRAME}: the built-in mission on the full "
            "nonlinear model (motors, ESCs, LiPo, ground contact) with the cascaded PID, not "
            f"the paper's LQR; {len(f.requirements) - len(failed)} of {len(f.requirements)} "
            "requirement checks pass" + (f" (failed: {', '.join(failed)})" if failed else "")
            + f"; exit status {f.exit_status}."))
    return out


# ---------------------------------------------------------------------------
def figures(out_dir: str | Path) -> list[Path]:
    """Draw the page's figures (the CAPTIONS) as PNG files into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    plt = pyplot()
    paths = []

    ixx, iyy, izz = paper_model_inertia()
    pre = np.diag(np.array(airframe().mass.inertia_kg_m2))
    groups = [("paper, printed", [IXX_PRINTED, IXX_PRINTED, IZZ_PRINTED]),
              ("paper's model, computed", [ixx, iyy, izz]),
              ("quad-x-f450 component model", list(pre)),
              ("paper's LQR (eq. 21)", [LQR_IXX, LQR_IXX, LQR_IZZ])]
    fig, ax = plt.subplots(figsize=(8, 4))
    w = 0.2
    for k, (label, vals) in enumerate(groups):
        ax.bar(np.arange(3) + (k - 1.5) * w, vals, w, label=label)
    ax.set_yscale("log")
    ax.set_xticks(range(3), ["Ixx", "Iyy", "Izz"])
    ax.set_ylabel("kg·m²")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    paths.append(save(plt, fig, out / "inertia.png"))

    b = budget()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.5))
    a1.bar(["paper (Ah / 4 I_max)", "copterlab budget"],
           [b.simple_flight_time_min, b.flight_time_min], color=["tab:red", "tab:blue"])
    a1.set_ylabel("flight time (min)")
    a2.bar(["paper: 4 × 21 A", "copterlab: hover"], [4 * MOTOR_MAX_A, b.hover_current_a],
           color=["tab:red", "tab:blue"])
    a2.set_ylabel("battery current (A)")
    for a in (a1, a2):
        a.grid(True, axis="y", alpha=0.3)
    paths.append(save(plt, fig, out / "flight_time.png"))

    lq = lqr_runs()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(lq["vehicle"]["time_s"], lq["vehicle"]["roll_deg"], label="LQR on the vehicle's "
            "m and I")
    ax.plot(lq["paper"]["time_s"], lq["paper"]["roll_deg"], label="LQR on eq. (21)'s m and I")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("roll (deg)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    paths.append(save(plt, fig, out / "lqr.png"))

    fl = flights()
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    for k, name in enumerate(MISSIONS):
        c = fl[name].result.columns()
        top, bot = axes[0, k], axes[1, k]
        top.plot(c["pos_e_m"], c["pos_n_m"], label="flown")
        top.plot(c["ref_pos_e_m"], c["ref_pos_n_m"], "k--", lw=0.8, label="reference")
        top.set_xlabel("east (m)")
        top.set_ylabel("north (m)")
        top.set_aspect("equal", adjustable="datalim")
        top.set_title(f"{name}: {'passed' if fl[name].passed else 'FAILED'}")
        bot.plot(c["time_s"], -c["pos_d_m"], label="altitude")
        bot.plot(c["time_s"], -c["ref_pos_d_m"], "k--", lw=0.8, label="reference")
        bot.set_xlabel("time (s)")
        bot.set_ylabel("altitude (m)")
        for a in (top, bot):
            a.grid(True, alpha=0.3)
        top.legend(fontsize=8)
    paths.append(save(plt, fig, out / "missions.png"))
    return paths
