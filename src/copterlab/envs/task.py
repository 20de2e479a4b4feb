"""The learning tasks: what is flown, what the agent commands, sees and earns (layer 9).

:func:`make_task` validates every argument of an environment and builds its
:class:`Task`: the mission run (:func:`copterlab.sim.flights.flight.mission_run`, the same
set-up ``fly_mission`` flies) with the command controller of the action mode
(:mod:`copterlab.control.command`), the action mapping, the observation scales, the
reward constants and the domain-randomisation table. Pure numpy: the gymnasium
classes (:mod:`copterlab.envs.single`, :mod:`copterlab.envs.vector`) and the SB3
adapter wrap the fleet of :mod:`copterlab.envs.fleet` built from it.

Tasks (the missions are copterlab's own, so a policy is judged by their requirement
checks, :func:`copterlab.envs.evaluate.fly_policy`):

* ``hover`` — the ``hover`` mission: from rest on the gear, climb to 1 m and hold;
* ``waypoints`` — the ``path`` mission: climb, 5 m ahead, yaw 90° left, 5 m ahead,
  land (its reference passes through the mission's points);
* ``land`` — from a 1 m hover, the ``path`` mission's landing (the 1 cm/s touchdown).

Action modes (every action is a vector in [-1, 1]; zero is the hover):

* ``throttles`` — one value a rotor, then one a servo, piecewise linear either side of
  the hover trim (0). Rotor: −1 → off, +1 → full (ESC throttle with propulsion data,
  commanded speed up to ``speed_max_rad_s`` without). Servo: −1 → ``angle_min_rad``,
  +1 → ``angle_max_rad``.
* ``rates`` — collective thrust ``m g (1 + a0)`` (N, the nominal mass; 0 … 2 m g) and
  body rates ``a1…a3 × rate_max_rad_s`` of the gains (6, 6, 3 rad/s by default) into
  copterlab's rate loop and allocation.
* ``attitude`` — the same thrust, roll and pitch ``a × tilt_max`` (35° by default),
  yaw ``a3 × π``, into copterlab's attitude and rate loops.

A finite action outside [-1, 1] is clipped to it; a non-finite one, or one of the wrong
shape, raises InputError naming ``action``.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

import numpy as np

from copterlab.airframe.model import IDX_OMEGA, IDX_POS, IDX_QUAT, IDX_ROTOR, IDX_VEL, Airframe
from copterlab.control.cascade import REF_POS, REF_VEL, REF_YAW
from copterlab.control.command import COMMAND_MODES, build_command_controller, command_size
from copterlab.errors import CopterlabError, InputError
from copterlab.frames import quat_to_rotmat_scalar
from copterlab.integrate import DEFAULT_DT
from copterlab.jit import kernel
from copterlab.sim.flights.flight import MissionRun, mission_run
from copterlab.sim.loop.batch_patch import OverrideTable, override_table
from copterlab.sim.loop.closed_loop import resting_altitude
from copterlab.sim.loop.layout import GuardLimits
from copterlab.sim.loop.paths import OP_ADD, OP_SCALE, TGT_C, TGT_P, TGT_W, patch_table
from copterlab.units import G0

TASKS = ("hover", "waypoints", "land")
ACTIONS = tuple(COMMAND_MODES)
DEFAULT_EPISODE_S = {"hover": 10.0, "waypoints": None, "land": None}  # None: the mission's
LAND_SETTLE_S = 2.0  # a mission that lands is flown this long past its planned end
DEFAULT_DT_CONTROL = 0.02  # s: the agent acts at 50 Hz; the inner loops run at the gains' rate
LAND_START_M = 1.0  # the land task starts hovering with the CoM this high

# observation scales: tanh(value / scale) keeps resolution near zero inside [-1, 1]
OBS_POS_M = 1.0  # position error
OBS_VEL_M_S = 2.0  # velocity error and the reference velocity
OBS_RATE_RAD_S = math.pi  # body rates
OBS_HEIGHT_M = 1.0  # height of the CoM above its resting altitude

# reward constants (docs/rl.md)
REWARD_POS_M = 0.5
REWARD_VEL_M_S = 1.0
REWARD_RATE_RAD_S = math.pi
GUARD_PENALTY = -10.0  # the step a guard (or a non-finite state) ends the episode
TOUCHDOWN_BONUS = 10.0  # × min(1, allowed / actual touchdown speed), the touchdown step


@dataclass
class Task:
    """A validated environment configuration (see :func:`make_task`)."""

    name: str
    airframe: Airframe
    action: str
    sensors: str
    run: MissionRun  # the nominal set-up: LoopSetup, compiled mission, guard limits
    dt_control: float
    steps_per_action: int  # physics steps per agent step
    episode_steps: int  # agent steps before truncation
    n_act: int
    cmd_lo: np.ndarray  # the physical command of action -1, 0 and +1, per component
    cmd_mid: np.ndarray
    cmd_hi: np.ndarray
    obs_names: tuple[str, ...]
    ground_alt_m: float
    touchdown_max_m_s: float | None
    randomize: tuple[tuple[str, tuple[str, float, float], float], ...]  # name, SPEC, base
    overrides: OverrideTable  # what the randomised names write (copterlab.sim.loop.batch_patch)

    @property
    def n_obs(self) -> int:
        """Length of the observation vector."""
        return len(self.obs_names)

    @property
    def episode_s(self) -> float:
        """The episode length before truncation (s)."""
        return self.episode_steps * self.dt_control

    def physical_command(self, actions: np.ndarray) -> np.ndarray:
        """Actions (n, n_act) in [-1, 1] → the commands the controller holds (n, n_act),
        piecewise linear through (−1, lo), (0, mid), (+1, hi)."""
        a = actions
        return np.where(a < 0.0, self.cmd_mid + a * (self.cmd_mid - self.cmd_lo),
                        self.cmd_mid + a * (self.cmd_hi - self.cmd_mid))


def check_actions(actions, n: int, n_act: int) -> np.ndarray:
    """Actions as an (n, n_act) float64 array clipped to [-1, 1]; InputError naming
    ``action`` for a wrong shape or a non-finite value."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"action: must be {n_act} numbers in [-1, 1]") from None
    if a.size != n * n_act:
        want = f"({n_act},)" if n == 1 else f"({n}, {n_act})"
        raise InputError(f"action: needs shape {want}, got {a.shape}")
    a = a.reshape(n, n_act)
    if not np.all(np.isfinite(a)):
        raise InputError("action: every value must be finite (values outside [-1, 1] are "
                         "clipped)")
    return np.clip(a, -1.0, 1.0)


def _number(name: str, v, *, positive: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
        raise InputError(f"{name}: must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v) or (positive and v <= 0.0):
        raise InputError(f"{name}: must be a finite number > 0, got {v!r}")
    return v


def _airframe(airframe) -> Airframe:
    from copterlab.airframe import load_airframe

    if isinstance(airframe, Airframe):
        return airframe
    if not isinstance(airframe, str):
        raise InputError(f"airframe: a preset name, a .toml path or an Airframe, got "
                         f"{airframe!r}")
    try:
        return load_airframe(airframe)
    except CopterlabError as exc:
        raise InputError(f"airframe: {exc}") from None


def check_sensors(sensors):
    """The observation source of ``sensors``: None for ``"ideal"`` (observe the true
    state), else the board (:func:`copterlab.sim.loop.sensing.resolve_sensing`, the profile's
    default estimator) whose estimate the agent and the inner loops read. An unknown
    profile or a bad file: one InputError naming ``sensors``."""
    from copterlab.sim.loop.sensing import resolve_sensing

    if sensors == "ideal":
        return None
    if not isinstance(sensors, str):
        raise InputError(f"sensors: a sensor profile name or file, got {sensors!r}")
    try:
        return resolve_sensing(sensors, None)
    except CopterlabError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith("sensors") else f"sensors: {msg}") from None


def _wind(wind, mission):
    from copterlab.missions import WindSpec, parse_wind_spec

    if wind is None:
        return mission.wind
    if isinstance(wind, WindSpec):
        return wind
    if not isinstance(wind, str):
        raise InputError(f"wind: a --wind spec string or a WindSpec, got {wind!r}")
    try:
        return parse_wind_spec(wind)
    except CopterlabError as exc:
        raise InputError(f"wind: {exc}") from None


def task_mission(task: str):
    """The :class:`copterlab.missions.Mission` a task flies."""
    from copterlab.missions import Mission, load_mission

    if task == "hover":
        return load_mission("hover")
    path = load_mission("path")
    if task == "waypoints":
        return path
    return Mission(name="land", segments=(path.land,), requirements=path.requirements,
                   source=path.source + " (its landing: no more than 1 cm/s)",
                   description="From a 1 m hover, land vertically at no more than 1 cm/s",
                   start="air")


def _randomize(randomize, af: Airframe, run: MissionRun) -> tuple:
    """The randomisation entries (name, parsed SPEC, nominal) and their patch table."""
    from copterlab.sim.loop.paths import parameter_paths
    from copterlab.sim.studies.sweep import parse_spec

    if randomize is None:
        randomize = {}
    if not isinstance(randomize, dict):
        raise InputError("randomize: must be a dict of parameter name -> SPEC (±P%, "
                         "normal(mu,sigma), uniform(a,b))")
    table = patch_table(af, "pid")
    table.pop("wind.seed")  # every episode draws its own turbulence seed
    paths = parameter_paths(af)
    s = run.setup
    arrays = {TGT_P: s.P, TGT_C: s.C, TGT_W: s.W}
    entries = []
    for name, spec in randomize.items():
        if name not in table:
            close = difflib.get_close_matches(str(name), list(table), n=3, cutoff=0.5)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise InputError(f"randomize: unknown parameter {name!r} for {af.name}{hint}; "
                             "see copterlab.sim.loop.batch_patch.override_names")
        parsed = parse_spec(spec, repr(name), option="randomize")
        rule = table[name].rule
        t0, k0, o0 = table[name].entries[0]
        if name in paths:
            base = paths[name]
        elif o0 == OP_SCALE:
            base = 1.0
        elif o0 == OP_ADD:
            base = 0.0
        else:
            base = float(arrays[t0][k0])
        kind, a, b = parsed
        lo = base * (1 - a) if kind == "pct" else (base + a if kind == "uniform" else -math.inf)
        if (rule == "positive" and not lo > 0) or (rule == "nonnegative" and not lo >= 0):
            raise InputError(f"randomize[{name!r}]: {spec!r} can draw values "
                             f"{'<= 0' if rule == 'positive' else '< 0'} (nominal {base:g}); "
                             "use ±P% or a bounded uniform(a,b)")
        entries.append((str(name), parsed, base))
    return tuple(entries), override_table(af, [e[0] for e in entries], table=table)


def _action_table(af: Airframe, action: str, gains, u_trim: np.ndarray) -> tuple:
    """(lo, mid, hi) physical commands of the actions −1, 0, +1."""
    if action == "throttles":
        nr = af.n_rotors
        lo, mid, hi = np.zeros(af.n_inputs), np.zeros(af.n_inputs), np.zeros(af.n_inputs)
        for i, r in enumerate(af.rotors):
            hi[i] = 1.0 if af.has_propulsion else r.speed_max_rad_s
            mid[i] = min(max(float(u_trim[i]), 0.0), hi[i])
        for j, s in enumerate(af.servos):
            lo[nr + j], hi[nr + j] = s.angle_min_rad, s.angle_max_rad
            mid[nr + j] = min(max(float(u_trim[nr + j]), s.angle_min_rad), s.angle_max_rad)
        return lo, mid, hi
    w = af.mass_kg * G0
    axes = (np.asarray(gains.rate_max_rad_s, dtype=float) if action == "rates" else
            np.array([gains.tilt_max_rad, gains.tilt_max_rad, math.pi]))
    return (np.array([0.0, *(-axes)]), np.array([w, 0.0, 0.0, 0.0]),
            np.array([2.0 * w, *axes]))


def observation_names(af: Airframe, action: str) -> tuple[str, ...]:
    """The observation vector's components, in order (docs/rl.md)."""
    names = [f"pos_err_{a}" for a in "ned"] + [f"vel_err_{a}" for a in "ned"]
    names += [f"R_wb_{i}{j}" for i in range(3) for j in range(3)]
    names += [f"omega_{a}" for a in "pqr"]
    names += [f"rotor_speed_{i + 1}" for i in range(af.n_rotors)]
    names += [f"servo_{s.name}" for s in af.servos]
    names += [f"ref_vel_{a}" for a in "ned"] + ["yaw_err", "height"]
    names += [f"last_action_{k}" for k in range(command_size(af, action))]
    return tuple(names)


def make_task(task: str, *, airframe="tricopter", sensors: str = "ideal", wind=None,
              dt_control: float = DEFAULT_DT_CONTROL, episode_s: float | None = None,
              action: str = "rates", randomize: dict | None = None,
              dt: float = DEFAULT_DT) -> Task:
    """Validate an environment's arguments and build its :class:`Task`.

    ``task``: one of :data:`TASKS`; ``airframe``: a preset name, a .toml path or an
    Airframe; ``sensors``: ``"ideal"`` (observe the true state) or a sensor profile name
    or file (observe the board's estimate, which the rate and attitude loops read too;
    a board without position sensors cannot fly these tasks); ``wind``: a ``--wind`` spec or
    WindSpec (None: the mission's); ``dt_control``: the agent's step (s), a whole number
    of controller samples; ``episode_s``: truncation time (None: the task's default);
    ``action``: one of :data:`ACTIONS`; ``randomize``: parameter name → Monte Carlo SPEC
    drawn at every reset (the names of :func:`copterlab.sim.loop.batch_patch.override_names`
    except ``wind.seed``; the turbulence seed is drawn every episode anyway); ``dt``:
    the physics step (s). Every error is one InputError naming the argument."""
    from copterlab.control.config import controller_dt, load_gains
    from copterlab.trim import hover_trim

    if task not in TASKS:
        raise InputError(f"task: must be one of {', '.join(TASKS)}, got {task!r}")
    if action not in ACTIONS:
        raise InputError(f"action: must be one of {', '.join(ACTIONS)}, got {action!r}")
    af = _airframe(airframe)
    sensing = check_sensors(sensors)
    dt = _number("dt", dt)
    dt_control = _number("dt_control", dt_control)
    gains = load_gains(af)
    dt_c, every = controller_dt(gains, dt)
    n_phys = round(dt_control / dt)
    if n_phys < 1 or abs(n_phys * dt - dt_control) > 1e-9 * dt_control:
        raise InputError(f"dt_control: {dt_control:g} s is not a whole number of physics steps "
                         f"(dt = {dt:g} s)")
    if n_phys % every:
        raise InputError(f"dt_control: {dt_control:g} s is not a whole number of controller "
                         f"samples ({dt_c:g} s = {every} physics steps at {gains.rate_hz:g} Hz)")
    mission = task_mission(task)
    spec = _wind(wind, mission)
    if sensing is not None:
        from copterlab.sim.loop.sensing import check_mission_sensors

        check_mission_sensors(sensing, mission.name, argument="sensors:")
    ctrl = build_command_controller(af, action, dt=dt, gains=gains)
    run = mission_run(af, mission, controller=ctrl.kind, wind=spec, gains=gains, dt=dt,
                      limits=GuardLimits(), design_ctrl=ctrl, sensing=sensing,
                      air_start_m=LAND_START_M if task == "land" else None)
    if episode_s is None:
        episode_s = DEFAULT_EPISODE_S[task] or mission_episode_s(run)
    episode_s = _number("episode_s", episode_s)
    episode_steps = max(1, math.ceil(episode_s / dt_control - 1e-9))
    u_trim = hover_trim(af).inputs
    lo, mid, hi = _action_table(af, action, gains, u_trim)
    rnd = _randomize(randomize, af, run)
    land = mission.land
    return Task(name=task, airframe=af, action=action, sensors=sensors, run=run,
                dt_control=dt_control, steps_per_action=n_phys, episode_steps=episode_steps,
                n_act=lo.size, cmd_lo=lo, cmd_mid=mid, cmd_hi=hi,
                obs_names=observation_names(af, action),
                ground_alt_m=resting_altitude(af),
                touchdown_max_m_s=None if land is None else land.max_touchdown_m_s,
                randomize=rnd[0], overrides=rnd[1])


def mission_episode_s(run: MissionRun) -> float:
    """The episode that flies a whole mission: its planned duration, plus
    :data:`LAND_SETTLE_S` when it lands (the loop stops 1 s after the touchdown)."""
    return run.duration + (LAND_SETTLE_S if run.mission.land is not None else 0.0)


def observe(task: Task, x: np.ndarray, ref: np.ndarray, last_action: np.ndarray,
            wmax: np.ndarray, servo_mid: np.ndarray, servo_half: np.ndarray) -> np.ndarray:
    """Observations (n, n_obs) float32 in [-1, 1] from states ``x`` (n, n_x), the held
    references ``ref`` (n, REF_SIZE) and the last actions (n, n_act), in the order of
    :func:`observation_names`; a non-finite entry observes as 0 (±inf as ±1)."""
    out = np.empty((x.shape[0], task.n_obs), dtype=np.float32)
    # C-contiguous copies of the bundle's views: one compiled version of the kernel
    x, ref, last_action = (np.ascontiguousarray(a, dtype=float) for a in (x, ref, last_action))
    observe_rows(x, ref, last_action, task.airframe.n_rotors, task.airframe.n_servos, wmax,
                 servo_mid, servo_half, task.ground_alt_m, out)
    return out


def reward(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The per-step tracking reward (n,), in [0, 1]: ``exp(−‖p − p_ref‖ / 0.5 m) ·
    (1 − ½ tanh(‖v − v_ref‖ / 1 m/s)) · (1 − ½ tanh(‖ω_b‖ / π rad/s))`` (NaN for a
    non-finite state); the guard penalty and the touchdown bonus are the fleet's
    (docs/rl.md)."""
    out = np.empty(x.shape[0])
    reward_rows(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(ref, dtype=float),
                out)
    return out


# ``@kernel`` functions allocate nothing, raise nothing and call only other kernels
# (copterlab/jit.py).


@kernel
def _squash(v: float) -> float:
    """A value into [-1, 1]: NaN → 0, ±inf → ±1, else clipped."""
    if v != v:
        return 0.0
    return min(1.0, max(-1.0, v))


@kernel(python=True)
def observe_rows(X: np.ndarray, REF: np.ndarray, LA: np.ndarray, nr: int, ns: int,
                 wmax: np.ndarray, servo_mid: np.ndarray, servo_half: np.ndarray,
                 ground_alt: float, out: np.ndarray) -> None:
    """Row i of ``out`` (n, n_obs): the observation of state ``X[i]``, reference
    ``REF[i]`` and last action ``LA[i]`` (see :func:`observe`)."""
    for i in range(X.shape[0]):
        x = X[i]
        ref = REF[i]
        o = out[i]
        for c in range(3):
            o[c] = _squash(math.tanh((x[IDX_POS + c] - ref[REF_POS + c]) / OBS_POS_M))
            o[3 + c] = _squash(math.tanh((x[IDX_VEL + c] - ref[REF_VEL + c]) / OBS_VEL_M_S))
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_rotmat_scalar(
            x[IDX_QUAT], x[IDX_QUAT + 1], x[IDX_QUAT + 2], x[IDX_QUAT + 3])
        o[6] = _squash(r00)
        o[7] = _squash(r01)
        o[8] = _squash(r02)
        o[9] = _squash(r10)
        o[10] = _squash(r11)
        o[11] = _squash(r12)
        o[12] = _squash(r20)
        o[13] = _squash(r21)
        o[14] = _squash(r22)
        for c in range(3):
            o[15 + c] = _squash(math.tanh(x[IDX_OMEGA + c] / OBS_RATE_RAD_S))
        k = 18
        for r in range(nr):
            o[k + r] = _squash(2.0 * x[IDX_ROTOR + r] / wmax[r] - 1.0)
        k += nr
        for j in range(ns):
            o[k + j] = _squash((x[IDX_ROTOR + nr + j] - servo_mid[j]) / servo_half[j])
        k += ns
        for c in range(3):
            o[k + c] = _squash(math.tanh(ref[REF_VEL + c] / OBS_VEL_M_S))
        e = math.atan2(r10, r00) - ref[REF_YAW]
        e -= 2.0 * math.pi * math.floor((e + math.pi) / (2.0 * math.pi))  # into [-π, π)
        o[k + 3] = _squash(e / math.pi)
        o[k + 4] = _squash(math.tanh((-x[IDX_POS + 2] - ground_alt) / OBS_HEIGHT_M))
        k += 5
        for a in range(LA.shape[1]):
            o[k + a] = LA[i, a]


@kernel(python=True)
def reward_rows(X: np.ndarray, REF: np.ndarray, out: np.ndarray) -> None:
    """``out[i]``: the tracking reward of state ``X[i]`` against ``REF[i]`` (see
    :func:`reward`)."""
    for i in range(X.shape[0]):
        x = X[i]
        ref = REF[i]
        dp = 0.0
        dv = 0.0
        dw = 0.0
        for c in range(3):
            dp += (x[IDX_POS + c] - ref[REF_POS + c]) ** 2
            dv += (x[IDX_VEL + c] - ref[REF_VEL + c]) ** 2
            dw += x[IDX_OMEGA + c] ** 2
        out[i] = (math.exp(-math.sqrt(dp) / REWARD_POS_M)
                  * (1.0 - 0.5 * math.tanh(math.sqrt(dv) / REWARD_VEL_M_S))
                  * (1.0 - 0.5 * math.tanh(math.sqrt(dw) / REWARD_RATE_RAD_S)))
