"""PPO decisions per second on ``pf_gym/ThetaPolicy-v0``: SB3's ``DummyVecEnv`` of single envs vs the native batch.

    NUMBA_NUM_THREADS=1 python experiments/bench_ppo.py [--steps 6144] [--vecs dummy,native,dummy,native] [--yaml-rollout]

The PPO hyperparameters of ``experiments/hyperparams.yml`` with the rollout the
README's rates were measured with (``n_envs`` 8, ``n_steps`` = ``batch_size`` = 256), or with
``--yaml-rollout`` the YAML's own (``n_envs`` 16, ``n_steps`` 128, ``batch_size`` 512, 10 epochs),
on ThetaPolicy-v0's default keywords (the sine), one torch thread; each row trains ``--steps`` decisions after a warm-up of one
rollout (compilation, first resets). Rows are interleaved so that the load of
other processes spreads over both; the best of each kind is printed last.

Each row also says where its time went: the vector env's ``step`` (the simulation, the features, the
rewards), SB3's update (``train``: the epochs of minibatch gradient steps) and the rest of the rollout
(the policy's forward pass, the rollout buffer, the callbacks). ``without the env`` is the rate the same
PPO would reach with an env that cost nothing: the bound that SB3's side sets.
"""

from __future__ import annotations

import argparse
import os
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def timed(obj, name: str, spent: dict, key: str) -> None:
    """Wrap the method ``name`` of ``obj`` so that its wall time adds to ``spent[key]``."""
    f = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return f(*args, **kwargs)
        finally:
            spent[key] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6144, help="timed decisions per row (default %(default)s)")
    ap.add_argument("--vecs", default="dummy,native,dummy,native", help="vector envs to time, in order (default %(default)s)")
    ap.add_argument("--yaml-rollout", action="store_true", help="the YAML's n_envs, n_steps, batch_size (16, 128, 512)")
    ns = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    import pf_gym  # noqa: F401
    from pf_gym.rl import THETA_ENV_ID
    from pf_gym.rl.training import build_model, load_hyperparams, make_vec_env

    hyper = load_hyperparams(os.path.join(HERE, "hyperparams.yml"), "ppo", THETA_ENV_ID)
    if not ns.yaml_rollout:
        hyper = {**hyper, "n_envs": 8, "n_steps": 256, "batch_size": 256}  # the setting of the README's rates
    n_envs = int(hyper["n_envs"])
    best: dict = {}
    for vec in ns.vecs.split(","):
        venv = make_vec_env(THETA_ENV_ID, n_envs, 0, {}, vec=vec)
        model = build_model("ppo", venv, hyper, 0, None)
        model.learn(total_timesteps=int(hyper["n_steps"]) * n_envs)  # warm-up
        spent = {"env": 0.0, "update": 0.0}
        timed(venv, "step_wait", spent, "env")
        timed(model, "train", spent, "update")
        t0 = time.perf_counter()
        model.learn(total_timesteps=ns.steps, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
        rate = ns.steps / wall
        best[vec] = max(best.get(vec, 0.0), rate)
        rest = wall - spent["env"] - spent["update"]
        print(
            f"{vec:<7} n_envs={n_envs}  {rate:>8,.0f} decisions/s  (load average {os.getloadavg()[0]:.2f}); "
            f"env {100 * spent['env'] / wall:.0f} %, update {100 * spent['update'] / wall:.0f} %, "
            f"rollout's rest {100 * rest / wall:.0f} %; without the env {ns.steps / (wall - spent['env']):,.0f}/s",
            flush=True,
        )
        venv.close()
    print("best: " + ", ".join(f"{k} {v:,.0f}/s" for k, v in best.items()))
    if "dummy" in best and "native" in best:
        print(f"native / dummy = {best['native'] / best['dummy']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
