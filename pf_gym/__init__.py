"""pf_gym: Gymnasium environments for pose-following with dual quaternions.

Importing the package registers the environment ids; nothing is compiled or
built until an environment is made.

Layers, bottom to top (a module imports only from its own layer or below):

* ``pf_gym.algebra`` -- quaternions, dual quaternions, their compiled tuple form;
* ``pf_gym.model`` -- references, dynamics, errors, disturbances, the plant, the score;
* ``pf_gym.envs`` -- the plant as Gymnasium envs (single and vector);
* ``baselines`` -- the hand-designed controllers;
* ``pf_gym.rl`` -- learned controllers, the θ-policy env, training helpers;
* ``pf_gym.bench`` -- the benchmark harness;
* ``pf_gym.cli`` -- the ``pf-gym`` command.

The names most users need are here, imported on first use (so ``import pf_gym``
stays light): the envs and their plant (:class:`PoseFollowingEnv`,
:class:`Plant`, :func:`plant_of`), references (:func:`make_reference`,
:class:`Reference`), :mod:`disturbances`, scenarios (:func:`load_scenario`,
:class:`Scenario`, :func:`run_scenario`), and controllers
(:func:`make_controller`, the :class:`Controller` protocol,
:class:`ControllerSpec`). Module paths that have moved keep working with a
``DeprecationWarning`` (:mod:`pf_gym._moved`).
"""

import importlib

from gymnasium.envs.registration import register

from pf_gym import _moved

__version__ = "0.1.0"

#: the public face: name -> module that defines it (imported on first use)
_EXPORTS = {
    "PoseFollowingEnv": "pf_gym.envs.pose_following",
    "PoseFollowingVectorEnv": "pf_gym.envs.vector",
    "Plant": "pf_gym.model.plant",
    "plant_of": "pf_gym.envs",
    "EpisodeRules": "pf_gym.envs.rules",
    "rules_of": "pf_gym.envs",
    "Reference": "pf_gym.model.references",
    "make_reference": "pf_gym.model.references",
    "disturbances": "pf_gym.model.disturbances",
    "Controller": "pf_gym.envs.protocol",
    "make_controller": "pf_gym.bench.run.controllers",
    "ControllerSpec": "pf_gym.bench.run.controllers",
    "Scenario": "pf_gym.bench.run.scenario",
    "load_scenario": "pf_gym.bench.run.scenario",
    "run_scenario": "pf_gym.bench.run.runner",
}
__all__ = ["__version__", *_EXPORTS]


def __getattr__(name):
    if name in _EXPORTS:
        module = importlib.import_module(_EXPORTS[name])
        value = module if module.__name__.endswith("." + name) else getattr(module, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pf_gym' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


_moved.install()

register(
    id="pf_gym/PoseFollowing-v0",
    entry_point="pf_gym.envs.pose_following:PoseFollowingEnv",
    vector_entry_point="pf_gym.envs.vector:PoseFollowingVectorEnv",
    # no max_episode_steps: the env's own max_time truncates, whatever dt
)

register(
    id="pf_gym/ThetaPolicy-v0",
    entry_point="pf_gym.rl.theta_policy:ThetaPolicyEnv",
)

register(
    id="pf_gym/Residual-v0",
    entry_point="pf_gym.rl.residual:ResidualEnv",
)
