"""The vector environment (layer 9): N vehicles in one compiled call a step.

``gymnasium.make_vec("copterlab/Hover-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` builds :class:`CopterVectorEnv`. Its spaces
are the single environment's batched (``gymnasium.vector.utils.batch_space``), and it
follows gymnasium's next-step autoreset (``metadata["autoreset_mode"]``): the step
that ends a vehicle's episode returns its final observation with ``terminated`` or
``truncated`` set; the next step resets that vehicle (its action is ignored) and
returns its first observation, reward 0 and both flags False. ``reset(seed=s)`` seeds
vehicle i with ``s + i`` (as ``SyncVectorEnv`` seeds its environments), so vehicle
i equals ``CopterEnv`` reset with ``s + i`` and given the same actions, bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from copterlab.envs.fleet import Fleet
from copterlab.envs.notice import EnvCompiles
from copterlab.envs.single import task_spaces
from copterlab.envs.task import DEFAULT_DT_CONTROL, check_actions, make_task
from copterlab.errors import InputError


def vehicle_seeds(seed, n: int) -> list[int | None]:
    """Per-vehicle seeds of a vector reset: None → none, an int s → s, s + 1, …, a list
    of n → itself (``SyncVectorEnv``'s rule)."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise InputError(f"seed: a list of seeds needs one per vehicle ({n}), got {len(seeds)}")
    return seeds


def reset_mask(options: dict[str, Any] | None, n: int) -> np.ndarray:
    """The vehicles a reset resets: ``options["reset_mask"]`` (a bool array of n) or all."""
    if not options or "reset_mask" not in options:
        return np.ones(n, dtype=bool)
    m = options["reset_mask"]
    if not (isinstance(m, np.ndarray) and m.dtype == np.bool_ and m.shape == (n,)):
        raise InputError(f"options['reset_mask']: must be a numpy bool array of shape ({n},)")
    return m


class CopterVectorEnv(VectorEnv):
    """``num_envs`` vehicles of one copterlab task, stepped together; keyword arguments
    as :class:`copterlab.envs.single.CopterEnv`. Infos are arrays (with gymnasium's
    ``_key`` masks), the single environment's keys."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, task: str = "hover", num_envs: int = 1, *, airframe="tricopter",
                 sensors: str = "ideal", wind=None, dt_control: float = DEFAULT_DT_CONTROL,
                 episode_s: float | None = None, action: str = "rates",
                 randomize: dict | None = None, render_mode: str | None = None) -> None:
        self._compiles = EnvCompiles()  # says so when the kernels compile (a cold cache)
        with self._compiles():
            self.task = make_task(task, airframe=airframe, sensors=sensors, wind=wind,
                                  dt_control=dt_control, episode_s=episode_s,
                                  action=action, randomize=randomize)
            self.fleet = Fleet(self.task, num_envs)
        self.num_envs = self.fleet.n
        self.single_observation_space, self.single_action_space = task_spaces(self.task)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every vehicle (or ``options["reset_mask"]``'s); ``seed`` as
        :func:`vehicle_seeds`. Returns every vehicle's observation."""
        seeds = vehicle_seeds(seed, self.num_envs)
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        mask = reset_mask(options, self.num_envs)
        with self._compiles():
            for i in np.flatnonzero(mask):
                self._reset_one(int(i), seeds[i])
        self._autoreset[mask] = False
        return self.fleet.observations(), self._infos()

    def _reset_one(self, i: int, seed: int | None = None) -> None:
        self.fleet.reset_seeded(i, seed)
        self._started[i] = True

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     dict[str, Any]]:
        """One step of every vehicle (next-step autoreset, see the module docstring)."""
        if not np.all(self._started):
            raise InputError("step: call reset() before the first step")
        a = check_actions(actions, self.num_envs, self.task.n_act)
        again = np.flatnonzero(self._autoreset)
        for i in again:
            self._reset_one(int(i))
        active = ~self._autoreset if again.size else None
        if self._compiles.open:
            with self._compiles():
                r, te, tr = self.fleet.step(a, active)
            self._compiles.done()
        else:
            r, te, tr = self.fleet.step(a, active)
        self._autoreset = te | tr
        return self.fleet.observations(), r, te, tr, self._infos()

    def _infos(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in self.fleet.infos().items():
            out[k] = v
            out[f"_{k}"] = np.ones(self.num_envs, dtype=bool)
        return out
