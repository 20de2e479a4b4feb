"""PPO (Stable-Baselines3) on the vectorised hover task, judged by copterlab's own
requirement checks.

    pip install 'copterlab[rl]' stable-baselines3
    python examples/rl_hover.py --steps 2000000 --envs 64 --log-std -1 --out rl-hover

Trains on ``copterlab/Hover-v0`` (the ``hover`` mission: from rest on the gear, climb to
1 m and hold; 10 s episodes) with the ``attitude`` action (collective thrust and
attitude into copterlab's attitude and rate loops), ``--envs`` vehicles stepped by one
compiled call through the SB3 adapter. Writes to ``--out``: ``curve.csv`` (the mean
return and length of the episodes finished in each rollout), ``result.json`` (the
learned policy and the hand-written PD baseline flown over the whole 2-minute mission
and judged by its requirements) and ``ppo_hover.zip`` (the model). docs/rl.md records a
run.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    """Train, save the curve and the model, judge the policy and the PD baseline."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2_000_000,
                    help="environment steps to train")
    ap.add_argument("--envs", type=int, default=64, help="vehicles in the vector env")
    ap.add_argument("--action", default="attitude", choices=["throttles", "rates", "attitude"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--log-std", type=float, default=-1.0,
                    help="initial log standard deviation of PPO's Gaussian actions (SB3's "
                         "default 0 did not learn in 330 k steps, docs/rl.md)")
    ap.add_argument("--out", default="rl-hover", help="output folder")
    args = ap.parse_args()
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import VecMonitor
    except ImportError:
        raise SystemExit("this example needs Stable-Baselines3: pip install "
                         "stable-baselines3") from None

    from copterlab.envs.evaluate import attitude_pd_policy, evaluation_env, fly_policy
    from copterlab.envs.sb3 import sb3_vec_env

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    venv = VecMonitor(sb3_vec_env("hover", args.envs, action=args.action))
    venv.seed(args.seed)

    rows: list[dict] = []
    t0 = time.perf_counter()

    class Curve(BaseCallback):
        """The finished episodes of each rollout: mean return and length."""

        def __init__(self):
            super().__init__()
            self.ret: list[float] = []
            self.len: list[int] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.ret.append(info["episode"]["r"])
                    self.len.append(info["episode"]["l"])
            return True

        def _on_rollout_end(self) -> None:
            if self.ret:
                rows.append({"timesteps": self.num_timesteps,
                             "wall_s": round(time.perf_counter() - t0, 1),
                             "episodes": len(self.ret),
                             "mean_return": float(np.mean(self.ret)),
                             "mean_length": float(np.mean(self.len))})
                r = rows[-1]
                print(f"{r['timesteps']:>9} steps  {r['wall_s']:>7.1f} s  return "
                      f"{r['mean_return']:7.1f}  length {r['mean_length']:5.1f}", flush=True)
            self.ret, self.len = [], []

    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=2048, n_epochs=5,
                learning_rate=3e-4, gamma=0.99, seed=args.seed, device="cpu", verbose=0,
                policy_kwargs={"log_std_init": args.log_std})
    model.learn(args.steps, callback=Curve())
    train_s = time.perf_counter() - t0
    model.save(out / "ppo_hover.zip")
    with open(out / "curve.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["timesteps"])
        w.writeheader()
        w.writerows(rows)

    result = {"steps": args.steps, "envs": args.envs, "action": args.action,
              "seed": args.seed, "log_std_init": args.log_std,
              "train_wall_s": round(train_s, 1)}
    env = evaluation_env("hover", action=args.action)
    learned = fly_policy(env, lambda o: model.predict(o, deterministic=True)[0], seed=0)
    result["ppo"] = learned.summary()
    if args.action == "attitude":
        result["pd_baseline"] = fly_policy(env, attitude_pd_policy(env.task), seed=0).summary()
    (out / "result.json").write_text(json.dumps(result, indent=2))
    for name in ("ppo", "pd_baseline"):
        if name in result:
            r = result[name]
            print(f"{name}: {r['exit_status']}, passed {r['passed']}, return "
                  f"{r['return']:.1f} over {r['sim_time_s']:.1f} s")
            for q in r["requirements"]:
                print(f"  {q['name']:32} {'pass' if q['passed'] else 'FAIL'}  {q['value']} "
                      f"(limit {q['limit']} {q['unit']})")


if __name__ == "__main__":
    main()
