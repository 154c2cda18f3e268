"""Controllers from spec strings: one function, :func:`resolve`, for the whole harness.

=============================  ==========================================================
spec                           controller
=============================  ==========================================================
``pose-following``             :func:`baselines.make` (also ``pose-tracking``, ``decoupled-pd``)
``sb3:PATH``                   a saved Stable-Baselines3 model acting on the full action
``learned-theta[:PATH]``       a learned θ-policy (PATH omitted: the model shipped with pf_gym)
an object with ``predict``     used as it is (SB3's policy interface)
=============================  ==========================================================

The learned kinds of spec are loaded by :func:`pf_gym.rl.load_controller`
(``stable-baselines3`` is an optional dependency: ``pip install pf_gym[rl]``).
"""

from __future__ import annotations

import baselines
from pf_gym import rl

LEARNED_KINDS = ("sb3", "learned-theta")


def valid_specs() -> list[str]:
    """The accepted spec forms, for error messages."""
    return sorted(baselines.REGISTRY) + ["sb3:PATH", "learned-theta", "learned-theta:PATH"]


def parse_spec(spec) -> tuple[str, str | None]:
    """``(kind, argument)`` of a spec string: ``("baseline", name)``, ``("sb3", path)`` or ``("learned-theta", path|None)``."""
    if not isinstance(spec, str):
        raise ValueError(f"controller spec must be a string, got {spec!r}; valid: {valid_specs()}")
    if spec in baselines.REGISTRY:
        return "baseline", spec
    kind, sep, arg = spec.partition(":")
    if kind == "learned-theta":
        return kind, (arg or None)
    if kind == "sb3" and sep and arg:
        return kind, arg
    raise ValueError(f"unknown controller {spec!r}; valid: {valid_specs()}")


def resolve(spec, env, **params):
    """The controller for ``spec`` in ``env`` (see the module docstring).

    ``params`` go to the baseline's constructor; learned models and user objects
    take none. Raises ``ValueError`` for an unknown spec (listing the valid ones)
    and when the learned-model support is not available.
    """
    if not isinstance(spec, str):
        if callable(getattr(spec, "predict", None)):
            if params:
                raise ValueError(f"a controller object takes no params, got {sorted(params)}")
            return spec
        raise ValueError(f"controller must be a spec string or an object with predict(), got {spec!r}")
    kind, arg = parse_spec(spec)
    if kind == "baseline":
        return baselines.make(arg, env, **params)
    if params:
        raise ValueError(f"controller {spec!r} takes no params, got {sorted(params)}")
    try:
        return rl.load_controller(kind, arg, env)
    except ImportError as e:
        raise ValueError(f"controller {spec!r} needs stable-baselines3 (pip install 'pf_gym[rl]'): {e}") from None


def profile_of(controller):
    """The velocity profile a controller follows (``None`` when it has none, e.g. pose-tracking)."""
    return getattr(controller, "profile", None)
