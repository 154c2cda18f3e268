"""Train a residual policy (a bounded correction of a base controller) on ``pf_gym/Residual-v0`` with SB3.

    python experiments/train_residual.py --task model-mismatch --seed 0

Hyperparameters come from ``experiments/hyperparams_residual.yml`` (rl_zoo3's layout: env id -> settings);
command-line values override them; two keys of the YAML are the script's: ``zero_init: true`` zeroes the
policy's output layer (the untrained policy is the base controller exactly) and ``normalize`` (rl_zoo3's key)
wraps the training env in SB3's ``VecNormalize`` for the reward only (``vecnormalize.pkl`` is saved with the
run; the observation is not normalised, so evaluation needs no statistics). ``--task`` puts the env on a suite task's plant, disturbances and start
(:func:`pf_gym.bench.suite.theta.theta_env_kwargs`) and draws every training episode from the task's
**training** seeds (``episode_seeds``: each episode is the harness's episode of a training seed). The
episodes of ``n_envs`` rows run in one batch (:class:`pf_gym.rl.residual.ResidualBatch`). Every
``eval_freq`` steps the policy is scored (composite score, lower is better) on ``eval_episodes``
training seeds ``eval_seed, eval_seed + 1, …`` and the best one is kept: the selection never sees a
test seed. Everything is written to ``runs/<name>/``: ``model.zip`` (final), ``best_model.zip``,
``config.json`` (arguments, hyperparameters, env keywords, seeds, the selection, library versions,
CPU model and instruction set, the models' sha256, wall time) and ``evaluation.json`` (the
evaluation history).

Load a result as a controller with ``pf_gym.rl.load_controller("residual", PATH, env)``; compare it
with its base on a task's test seeds with ``experiments/eval_residual.py --model PATH``.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import asdict, dataclass, field

from pf_gym.rl.training import TrainArgs

HERE = os.path.dirname(os.path.abspath(__file__))


@dataclass
class Args(TrainArgs):
    """Train a residual policy on pf_gym/Residual-v0 with Stable-Baselines3."""

    timesteps: int | None = field(default=None, metadata={"help": "training steps (decisions); default from the YAML"})
    hyperparams: str | None = field(
        default=None, metadata={"help": "rl_zoo3-style YAML (default: hyperparams_residual.yml here)"}
    )
    eval_freq: int = field(default=50_000, metadata={"help": "steps between evaluations on training seeds"})
    eval_episodes: int = field(default=16, metadata={"help": "episodes per evaluation"})
    name: str | None = field(default=None, metadata={"help": "run name (default: residual_<task>_<seed>_<time>)"})
    vec: str = field(default="native", metadata={"help": "native (the episodes in one batch); the only choice"})
    task: str | None = field(
        default="model-mismatch",
        metadata={"help": "a suite task (pf-gym suite --list): its plant, disturbances, start and training seeds"},
    )
    eval_seed: int = field(default=900, metadata={"help": "first evaluation seed (must be a training seed of the task)"})

    def __post_init__(self):
        super().__post_init__()
        if self.vec != "native":
            raise ValueError(f"--vec: Residual-v0 trains on its native batch only, got {self.vec!r}")


def task_settings(task: str, eval_seed: int, eval_episodes: int) -> tuple[dict, dict]:
    """``(env keywords, seeds)`` of a suite task: its plant and start, and its training seeds for the episodes and the selection."""
    from pf_gym.bench.suite.catalog import load_task
    from pf_gym.bench.suite.theta import theta_env_kwargs

    t = load_task(task)
    train = t.train
    if not (train.first <= eval_seed and eval_seed + eval_episodes <= train.stop):
        raise ValueError(
            f"--eval-seed {eval_seed} .. {eval_seed + eval_episodes - 1} must lie in {task!r}'s training seeds "
            f"{train.first}..{train.stop - 1} (the selection may not see a test seed)"
        )
    kw = theta_env_kwargs(t)
    kw["episode_seeds"] = {"first": train.first, "count": train.count}
    seeds = {
        "task": task,
        "train_seeds": [train.first, train.stop - 1],
        "test_seeds": [t.test.first, t.test.stop - 1],
        "selection_seeds": [eval_seed, eval_seed + eval_episodes - 1],
    }
    return kw, seeds


def normalized(venv, spec, gamma: float):
    """``venv`` in SB3's ``VecNormalize`` when the YAML's ``normalize`` asks for it (rl_zoo3's key: ``true`` or a dict
    of ``VecNormalize`` keywords). Only the reward may be normalised: the harness controller feeds the policy the raw
    (already scaled and clipped) features, so ``norm_obs`` must be false."""
    if not spec:
        return venv
    kw = {"norm_obs": True, "norm_reward": True} if spec is True else dict(spec)
    if kw.get("norm_obs", True):
        raise ValueError("normalize: norm_obs must be false (the residual controller sees the raw features)")
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(venv, gamma=gamma, **kw)


def zero_last_layer(model) -> None:
    """Zero the weights and bias of the policy's output layer (the action mean): the untrained policy's deterministic
    correction is exactly 0, so it starts as the base controller, period for period."""
    import torch

    net = model.policy.action_net if hasattr(model.policy, "action_net") else model.policy.actor.mu
    with torch.no_grad():
        net.weight.zero_()
        net.bias.zero_()


def main(argv=None) -> str:
    import torch

    torch.set_num_threads(1)
    import pf_gym  # noqa: F401  (registers the env ids)
    from pf_gym import rl
    from pf_gym.rl import training
    from pf_gym.rl.residual import ResidualBatch, evaluate_residual
    from pf_gym.rl.vec_env import sb3_vec_env

    args = training.parse_dataclass(Args, argv)
    env_id = rl.RESIDUAL_ENV_ID
    hyper = training.load_hyperparams(args.hyperparams or os.path.join(HERE, "hyperparams_residual.yml"), args.algo, env_id)
    env_kwargs = dict(hyper.get("env_kwargs", {}))
    seeds: dict = {"task": None, "selection_seeds": [args.eval_seed, args.eval_seed + args.eval_episodes - 1]}
    if args.task is not None:
        task_kw, seeds = task_settings(args.task, args.eval_seed, args.eval_episodes)
        env_kwargs.update(task_kw)
    env_kwargs.update(training.parse_env_kwargs(args.env_kwargs))
    eval_kwargs = {**env_kwargs, **hyper.get("eval_env_kwargs", {})}
    total = args.timesteps or int(hyper["n_timesteps"])
    n_envs = args.n_envs or int(hyper.get("n_envs", 1))
    name = args.name or f"residual_{args.task or 'env'}_{args.seed}_{time.strftime('%Y%m%d-%H%M%S')}"
    out = os.path.join(args.run_dir, name)
    os.makedirs(out, exist_ok=True)

    probe = ResidualBatch(1, **env_kwargs)
    meta = {
        "kind": "residual",
        "algo": args.algo,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "policy_config": probe.policy_config(),
    }
    probe.close()
    if meta["policy_config"]["base"]["spec"] is None:
        raise ValueError("the base controller must be named by a spec string to be stored with the model")
    venv = sb3_vec_env(n_envs, args.seed, env_kwargs, core=ResidualBatch)
    script_keys = {"zero_init", "normalize"}
    venv = normalized(venv, hyper.get("normalize"), float(hyper.get("gamma", 0.99)))
    model_hyper = {k: v for k, v in hyper.items() if k not in script_keys}
    model = training.build_model(args.algo, venv, model_hyper, args.seed, os.path.join(out, "tb") if args.tensorboard else None)
    if hyper.get("zero_init", False):
        zero_last_layer(model)
    selection = range(args.eval_seed, args.eval_seed + args.eval_episodes)
    history: list = []
    callbacks = [
        training.seeded_eval_callback(
            lambda m: evaluate_residual(m, eval_kwargs, selection),
            args.eval_freq,
            os.path.join(out, "best_model.zip"),
            meta,
            history,
        )
    ]
    if args.progress:
        callbacks.append(training.progress_callback(total))
    print(f"training {args.algo} on {env_id} ({args.task}) for {total} steps ({n_envs} native rows) -> {out}", flush=True)
    t0 = time.time()
    model.learn(total_timesteps=total, callback=callbacks)
    wall = time.time() - t0
    if hasattr(venv, "save"):
        venv.save(os.path.join(out, "vecnormalize.pkl"))
    venv.close()
    command = "python " + " ".join([os.path.relpath(__file__)] + list(sys.argv[1:] if argv is None else argv))
    config = {
        "args": asdict(args),
        "command": command,
        "hyperparams": hyper,
        "env_kwargs": env_kwargs,
        "eval_env_kwargs": eval_kwargs,
        "policy_config": meta["policy_config"],
        "seeds": {
            **seeds,
            "model_seed": args.seed,
            "row_seeds": [args.seed, args.seed + n_envs - 1],
            "note": "row i's generator of episode seeds is seeded seed + i; every episode is one of the task's training seeds",
        },
        "n_envs": n_envs,
    }
    evaluate = lambda m: evaluate_residual(m, eval_kwargs, selection)  # noqa: E731
    config["selection_on"] = "training seeds only"
    training.finish_training(model, out, meta, evaluate, history, config, seeds["selection_seeds"], wall)
    return out


if __name__ == "__main__":
    main()
