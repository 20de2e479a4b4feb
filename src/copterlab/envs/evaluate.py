"""A policy judged by copterlab's own requirement checks (layer 9).

:func:`fly_policy` flies one episode of a :class:`copterlab.envs.single.CopterEnv`
with a policy (observation → action), logs the true state and the held reference at
every agent step, and evaluates the task's mission requirements on that log with the
function that judges ``fly_mission`` (:func:`copterlab.sim.flight.mission_outcome`):
hover altitude error, cross-track and yaw errors, touchdown speed, landing drift, tilt.
:func:`evaluation_env` builds the environment that flies the whole mission.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from copterlab.envs.single import CopterEnv
from copterlab.envs.task import make_task, mission_episode_s
from copterlab.sim.flight import loop_exit_status, mission_outcome
from copterlab.sim.layout import EV_SIZE, GR_SIZE, L_EV, L_GR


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
