"""A policy judged by copterlab's own requirement checks (layer 9).

:func:`fly_policy` flies one episode of a :class:`copterlab.envs.single.CopterEnv`
with a policy (observation → action), logs the true state and the held reference at
every agent step, and evaluates the task's mission requirements on that log with the
function that judges ``fly_mission`` (:func:`copterlab.sim.flights.flight.mission_outcome`):
hover altitude error, cross-track and yaw errors, touchdown speed, landing drift, tilt.
:func:`evaluation_env` builds the environment that flies the whole mission;
:func:`attitude_pd_policy` is a hand-written baseline to compare a learned policy with.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from copterlab.envs.single import CopterEnv
from copterlab.envs.task import make_task, mission_episode_s
from copterlab.errors import InputError
from copterlab.sim.flights.flight import loop_exit_status, mission_outcome
from copterlab.sim.loop.layout import EV_SIZE, GR_SIZE, L_EV, L_GR


@dataclass
class PolicyFlight:
    """One evaluated episode: the log (every agent step, time first), the return, how
    it ended and the mission's requirement results."""

    time_s: np.ndarray
    states: np.ndarray
    ref: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    exit_status: str  # completed, failed requirements, crashed, flew away, ... (fly's)
    passed: bool
    requirements: list
    guard: dict | None
    events: dict = field(default_factory=dict)

    @property
    def episode_return(self) -> float:
        """The sum of the rewards."""
        return float(self.rewards.sum())

    def summary(self) -> dict:
        """A JSON-ready overview: return, steps, exit status, passed, each requirement."""
        return {"return": self.episode_return, "steps": int(self.rewards.size),
                "sim_time_s": float(self.time_s[-1]), "exit_status": self.exit_status,
                "passed": self.passed, "guard": self.guard, "events": self.events,
                "requirements": [r.to_dict() for r in self.requirements]}


def evaluation_env(task: str, **kwargs) -> CopterEnv:
    """A :class:`CopterEnv` whose episode is the task's whole mission
    (:func:`copterlab.envs.task.mission_episode_s`), the other arguments as given."""
    probe = make_task(task, **{k: v for k, v in kwargs.items() if k != "episode_s"})
    return CopterEnv(task, **{**kwargs, "episode_s": mission_episode_s(probe.run)})


def fly_policy(env: CopterEnv, policy: Callable[[np.ndarray], np.ndarray], *,
               seed: int | None = None) -> PolicyFlight:
    """Fly one episode of ``env`` with ``policy`` (observation → action) from
    ``reset(seed=seed)``, and judge it by the mission's requirements."""
    run = env.task.run
    obs, info = env.reset(seed=seed)
    T, X, R, A, RW = [info["time_s"]], [env.true_state()], [env.reference()], [], []
    done = False
    while not done:
        a = np.asarray(policy(obs), dtype=np.float64).reshape(env.task.n_act)
        obs, r, te, tr, info = env.step(a)
        T.append(info["time_s"])
        X.append(env.true_state())
        R.append(env.reference())
        A.append(np.clip(a, -1.0, 1.0))
        RW.append(r)
        done = te or tr
    t, states, ref = np.array(T), np.array(X), np.array(R)
    bundle = env.fleet.B[0]
    L = env.fleet.L
    gr = bundle[int(L[L_GR]) : int(L[L_GR]) + GR_SIZE]
    status, guard = loop_exit_status(run, int(info["status"]), gr, float(t[-1]))
    reqs, passed, status, ev, _, _ = mission_outcome(
        run, time_s=t, states=states, ref=ref,
        events=bundle[int(L[L_EV]) : int(L[L_EV]) + EV_SIZE], status=status)
    return PolicyFlight(t, states, ref, np.array(A).reshape(-1, env.task.n_act), np.array(RW),
                        status, passed, reqs, guard, ev)


def attitude_pd_policy(task, *, kp_m: tuple[float, float, float] = (1.5, 1.5, 4.0),
                       kd_m: tuple[float, float, float] = (2.0, 2.0, 4.0)
                       ) -> Callable[[np.ndarray], np.ndarray]:
    """A hand-written baseline for the ``attitude`` action: PD on the observed position
    and velocity errors (gains in 1/s² and 1/s, north, east, down) → a desired
    acceleration → collective thrust, roll and pitch (small-angle, in the heading
    frame), yaw held on the reference. It reads only the observation (inverting its
    tanh scales), so it checks the observation and action conventions end to end."""
    from copterlab.envs.task import OBS_POS_M, OBS_VEL_M_S
    from copterlab.units import G0

    if task.action != "attitude":
        raise InputError(f"action: the PD baseline commands attitude, the task has "
                         f"{task.action!r}")
    names = task.obs_names
    i_yaw = names.index("yaw_err")
    kp, kd = np.asarray(kp_m, dtype=float), np.asarray(kd_m, dtype=float)
    tilt = float(task.cmd_hi[1])

    def policy(obs: np.ndarray) -> np.ndarray:
        o = np.clip(np.asarray(obs, dtype=float), -0.999999, 0.999999)
        acc = -kp * np.arctanh(o[0:3]) * OBS_POS_M - kd * np.arctanh(o[3:6]) * OBS_VEL_M_S
        yaw = math.atan2(o[9], o[6])  # R_wb[1, 0], R_wb[0, 0]
        c, s = math.cos(yaw), math.sin(yaw)
        forward, right = c * acc[0] + s * acc[1], -s * acc[0] + c * acc[1]
        ref_yaw = math.remainder(yaw - o[i_yaw] * math.pi, 2.0 * math.pi)
        return np.array([-acc[2] / G0, right / G0 / tilt, -forward / G0 / tilt,
                         ref_yaw / math.pi])

    return policy
