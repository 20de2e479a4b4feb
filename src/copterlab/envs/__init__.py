"""Reinforcement-learning environments on copterlab's compiled closed loop (layer 9).

Importing this package registers three gymnasium ids, each with a single-vehicle
``entry_point`` (:class:`copterlab.envs.single.CopterEnv`) and a
``vector_entry_point`` (:class:`copterlab.envs.vector.CopterVectorEnv`, N vehicles a
compiled call):

* ``copterlab/Hover-v0`` — the ``hover`` mission (climb to 1 m from the gear, hold);
* ``copterlab/Waypoints-v0`` — the ``path`` mission's points (two 5 m legs, a 90° yaw,
  the landing);
* ``copterlab/Land-v0`` — from a 1 m hover, the 1 cm/s touchdown.

::

    import gymnasium as gym
    import copterlab.envs  # registers the ids

    env = gym.make("copterlab/Hover-v0", action="rates")
    envs = gym.make_vec("copterlab/Hover-v0", num_envs=1024,
                        vectorization_mode="vector_entry_point")

Stable-Baselines3 trains on the fleet directly through :func:`copterlab.envs.sb3.sb3_vec_env`.
gymnasium is the optional extra ``copterlab[rl]``. Arguments, spaces, rewards:
docs/rl.md.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError:  # pragma: no cover - depends on the environment
    raise ModuleNotFoundError("copterlab.envs needs gymnasium: pip install 'copterlab[rl]'",
                              name="gymnasium") from None

from copterlab.envs.single import CopterEnv
from copterlab.envs.task import ACTIONS, TASKS, make_task
from copterlab.envs.vector import CopterVectorEnv

ENV_IDS = {"copterlab/Hover-v0": "hover", "copterlab/Waypoints-v0": "waypoints",
           "copterlab/Land-v0": "land"}


def register_envs() -> None:
    """Register the ids of :data:`ENV_IDS` with gymnasium (once; importing this package
    calls it)."""
    for env_id, task in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(id=env_id, entry_point="copterlab.envs.single:CopterEnv",
                           vector_entry_point="copterlab.envs.vector:CopterVectorEnv",
                           kwargs={"task": task})


register_envs()

__all__ = ["ACTIONS", "ENV_IDS", "TASKS", "CopterEnv", "CopterVectorEnv", "make_task",
           "register_envs"]
