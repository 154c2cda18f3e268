"""Shared helpers of the training scripts (``experiments/train_*.py``): hyperparameters,
vectorized envs, callbacks, argument parsing. Stable-Baselines3 is imported lazily."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pf_gym.algebra.compiled import machine_info  # noqa: F401 - also read from here (experiments/eval_residual.py)
from pf_gym.rl.models import RL_EXTRA_HINT, algo_class, require_sb3, save_model

#: the hyperparameter file of each algorithm in ``experiments/`` (rl_zoo3's layout: one file per algorithm)
HYPERPARAM_FILES = {"ppo": "hyperparams.yml", "sac": "hyperparams_sac.yml"}


def hyperparams_path(directory: str, algo: str) -> str:
    """The default hyperparameter file of ``algo`` in ``directory`` (:data:`HYPERPARAM_FILES`)."""
    if algo not in HYPERPARAM_FILES:
        raise ValueError(f"algo must be one of {sorted(HYPERPARAM_FILES)}, got {algo!r}")
    import os

    return os.path.join(directory, HYPERPARAM_FILES[algo])


def load_hyperparams(path: str, algo: str, env_id: str) -> dict:
    """The hyperparameters for ``env_id`` in a YAML file of rl_zoo3's layout (``env_id: {...}``, one algorithm per
    file), or of the nested layout ``algo: env_id: {...}``."""
    try:
        import yaml
    except ImportError as e:
        raise ImportError(f"reading hyperparameters needs PyYAML: {RL_EXTRA_HINT} ({e})") from None
    with open(path) as fh:
        table = yaml.safe_load(fh) or {}
    if algo in table and isinstance(table[algo], dict) and env_id not in table:
        table = table[algo]
    if env_id not in table:
        raise ValueError(f"{path!r} has no hyperparameters for env {env_id!r} (has {sorted(table)})")
    return dict(table[env_id])


def make_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict, vec: str = "dummy", wrapper=None):
    """``n_envs`` copies of ``env_id`` in a ``DummyVecEnv`` or ``SubprocVecEnv``, seeded ``seed + i``, monitored.

    ``vec="native"``: ``ThetaPolicy-v0``'s episodes in one batch (:func:`pf_gym.rl.vec_env.sb3_vec_env`,
    the same episodes as ``"dummy"`` bit for bit, without per-env Python); only for that env, without a wrapper.
    """
    require_sb3()
    if vec == "native":
        from pf_gym.rl.models import THETA_ENV_ID
        from pf_gym.rl.vec_env import sb3_vec_env

        if env_id != THETA_ENV_ID or wrapper is not None:
            raise ValueError(f"vec='native' is available for {THETA_ENV_ID} without a wrapper, got {env_id!r}")
        return sb3_vec_env(n_envs, seed, env_kwargs)
    from stable_baselines3.common.env_util import make_vec_env as _make
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec not in ("dummy", "subproc"):
        raise ValueError(f"vec must be 'dummy', 'subproc' or 'native', got {vec!r}")
    import functools

    import gymnasium as gym

    cls = DummyVecEnv if vec == "dummy" else SubprocVecEnv
    kwargs = {"start_method": "fork"} if vec == "subproc" else None
    # a factory rather than the id: SB3 would otherwise try render_mode="rgb_array" first
    return _make(
        functools.partial(gym.make, env_id),
        n_envs=n_envs,
        seed=seed,
        env_kwargs=env_kwargs,
        vec_env_cls=cls,
        vec_env_kwargs=kwargs,
        wrapper_class=wrapper,
    )


def progress_callback(total: int):
    """A tqdm progress bar over the training timesteps (SB3's own needs ``rich``)."""
    require_sb3()
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    class _Progress(BaseCallback):
        def _on_training_start(self):
            self.bar = tqdm(total=total, unit="step", dynamic_ncols=True, mininterval=1.0)

        def _on_step(self):
            self.bar.update(max(0, min(total, self.model.num_timesteps) - self.bar.n))
            buf = self.model.ep_info_buffer
            if buf and self.n_calls % 50 == 0:
                self.bar.set_postfix(
                    ep_return=f"{np.mean([e['r'] for e in buf]):.1f}", ep_len=f"{np.mean([e['l'] for e in buf]):.0f}"
                )
            return True

        def _on_training_end(self):
            self.bar.close()

    return _Progress()


def seeded_eval_callback(evaluate, eval_freq: int, save_path: str | None, meta: dict, log: list, verbose: int = 1):
    """Every ``eval_freq`` timesteps, ``evaluate(model) -> {"mean_score", ...}`` (lower is better).

    Appends ``{"timesteps", **result}`` to ``log``, saves the best model so far to
    ``save_path`` (with ``meta``) and records it in the SB3 logger.
    """
    require_sb3()
    from stable_baselines3.common.callbacks import BaseCallback

    class _SeededEval(BaseCallback):
        def __init__(self):
            super().__init__(verbose)
            self.best = math.inf
            self.last = 0

        def _on_step(self):
            if self.model.num_timesteps - self.last < eval_freq:
                return True
            self.last = self.model.num_timesteps
            res = evaluate(self.model)
            entry = {"timesteps": int(self.model.num_timesteps), **{k: v for k, v in res.items() if k != "scores"}}
            log.append(entry)
            self.logger.record("eval/mean_score", res["mean_score"])
            if res["mean_score"] < self.best:
                self.best = res["mean_score"]
                if save_path is not None:
                    save_model(self.model, save_path, dict(meta, best_timesteps=entry["timesteps"]))
            if self.verbose:
                print(
                    f"\n[eval] {entry['timesteps']} steps: score {res['mean_score']:.3f} ± {res['ci95']:.3f} "
                    f"(best {self.best:.3f})",
                    flush=True,
                )
            return True

    return _SeededEval()


def parse_dataclass(cls, argv=None, description: str | None = None):
    """Parse command-line ``argv`` into the dataclass ``cls`` (typed fields; ``metadata["help"]``).

    ``--field-name value`` per field; ``bool`` fields take ``--flag`` / ``--no-flag``;
    ``list`` fields take several values. Types are converted by the field's annotation.
    """
    import argparse
    import dataclasses
    import typing

    parser = argparse.ArgumentParser(description=description or cls.__doc__)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        opt = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        help_ = f.metadata.get("help", "")
        if default is not None and "default" not in help_:  # "default from the YAML" says it already
            help_ += f" (default: {default!r})"
        args = typing.get_args(tp)
        base = next((a for a in args if a is not type(None)), tp) if args and typing.get_origin(tp) is not list else tp
        if base is bool:
            parser.add_argument(opt, action=argparse.BooleanOptionalAction, default=default, help=help_)
        elif typing.get_origin(base) is list:
            parser.add_argument(opt, nargs="*", type=typing.get_args(base)[0], default=default, help=help_)
        else:
            parser.add_argument(opt, type=base, default=default, help=help_)
    return cls(**vars(parser.parse_args(argv)))


def parse_env_kwargs(items) -> dict:
    """``["key=value", ...]`` → dict, each value parsed as YAML (numbers, lists, dicts, booleans)."""
    import yaml

    out = {}
    for item in items or ():
        if "=" not in item:
            raise ValueError(f"env keyword must look like key=value, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def versions() -> dict:
    """Versions of the libraries a trained model depends on."""
    import platform

    import gymnasium
    import torch

    sb3 = require_sb3()
    from pf_gym import __version__

    return {
        "pf_gym": __version__,
        "stable_baselines3": sb3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def build_model(algo: str, env, hyper: dict, seed: int, tensorboard_log: str | None):
    """An SB3 model of ``algo`` from the YAML ``hyper`` (minus the script-level keys)."""
    cls = algo_class(algo)
    skip = {"n_timesteps", "n_envs", "env_kwargs", "eval_env_kwargs", "policy"}
    kwargs = {k: v for k, v in hyper.items() if k not in skip}
    if tensorboard_log is not None:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            raise ImportError("--tensorboard needs the tensorboard package: pip install tensorboard") from None
    return cls(
        hyper.get("policy", "MlpPolicy"), env, seed=seed, device="cpu", verbose=0, tensorboard_log=tensorboard_log, **kwargs
    )


@dataclass
class TrainArgs:
    """Arguments shared by the training scripts; each script subclasses it with its own defaults."""

    algo: str = field(default="ppo", metadata={"help": "ppo or sac"})
    timesteps: int | None = field(default=None, metadata={"help": "training steps; default from the YAML"})
    seed: int = field(default=0, metadata={"help": "seed of the model and of the training envs (seed + i)"})
    n_envs: int | None = field(default=None, metadata={"help": "vectorized envs; default from the YAML"})
    vec: str = field(
        default="dummy",
        metadata={"help": "dummy (one process), subproc (one process per env) or native (ThetaPolicy-v0: one batch)"},
    )
    hyperparams: str | None = field(
        default=None, metadata={"help": "rl_zoo3-style YAML (default: experiments/hyperparams.yml, _sac.yml for SAC)"}
    )
    env_kwargs: list[str] = field(default_factory=list, metadata={"help": "env keywords key=value (YAML values)"})
    eval_freq: int = field(default=25_000, metadata={"help": "steps between held-out evaluations"})
    eval_episodes: int = field(default=20, metadata={"help": "episodes per evaluation"})
    eval_seed: int = field(default=1_000_000, metadata={"help": "first held-out evaluation seed"})
    run_dir: str = field(default="runs", metadata={"help": "parent directory of the run"})
    name: str | None = field(default=None, metadata={"help": "run name (default: <kind>_<algo>_<seed>_<time>)"})
    tensorboard: bool = field(default=False, metadata={"help": "log to <run>/tb (needs tensorboard)"})
    progress: bool = field(default=True, metadata={"help": "show a progress bar"})

    def __post_init__(self):
        if self.algo not in ("ppo", "sac"):
            raise ValueError(f"--algo must be ppo or sac, got {self.algo!r}")
        if self.vec not in ("dummy", "subproc", "native"):
            raise ValueError(f"--vec must be dummy, subproc or native, got {self.vec!r}")
        for name in ("timesteps", "n_envs"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {v}")


def finish_training(model, out: str, meta: dict, evaluate, history: list, config: dict, eval_seeds, wall: float) -> tuple:
    """The end of every training script, in one place: save ``model.zip``, evaluate it (``evaluate(model)`` on the
    selection seeds, training seeds only), keep it as ``best_model.zip`` when it is the best of ``history``, and
    write ``config.json`` (``config`` plus the files' sha256 and size, the package versions and the machine: CPU
    model and instruction set) and ``evaluation.json`` (``eval_seeds`` and the history). Returns ``(final, best)``.
    """
    import json
    import os

    from pf_gym.rl.models import file_sha256

    save_model(model, os.path.join(out, "model.zip"), dict(meta, timesteps=int(model.num_timesteps)))
    final = evaluate(model)
    history.append({"timesteps": int(model.num_timesteps), "final": True, **{k: v for k, v in final.items() if k != "scores"}})
    if not os.path.exists(os.path.join(out, "best_model.zip")) or final["mean_score"] <= min(h["mean_score"] for h in history):
        save_model(model, os.path.join(out, "best_model.zip"), dict(meta, best_timesteps=int(model.num_timesteps)))
    best = min(history, key=lambda h: h["mean_score"])
    files = {}
    for f in ("model.zip", "best_model.zip"):
        p = os.path.join(out, f)
        files[f] = {"sha256": file_sha256(p), "bytes": os.path.getsize(p)}
    config = {
        **config,
        "timesteps": int(model.num_timesteps),
        "wall_time_s": round(wall, 1),
        "files": files,
        "selection": {"seeds": eval_seeds, "best_timesteps": best["timesteps"], "best_mean_score": best["mean_score"]},
        "versions": versions(),
        "machine": machine_info(),
    }
    with open(os.path.join(out, "config.json"), "w") as fh:
        json.dump(config, fh, indent=2, default=str)
    with open(os.path.join(out, "evaluation.json"), "w") as fh:
        json.dump({"eval_seeds": eval_seeds, "history": history}, fh, indent=2)
    print(
        f"done in {wall:.0f} s; final score {final['mean_score']:.3f} ± {final['ci95']:.3f}, "
        f"best {best['mean_score']:.3f} at {best['timesteps']} steps; saved in {out}"
    )
    return final, best
