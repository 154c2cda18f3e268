"""Velocity profiles ``θ_vd`` for the pose-parameter law (Theorem 2, eq. 11).

A profile is a small object with :meth:`~Profile.value` and
:meth:`~Profile.derivative`; ``depends_on`` says whether its argument is the
pose parameter ``θ`` (Theorem 2: ``U_θ = −kθ(θ̇ − θ_vd(θ)) + θ̇ θ_vd′(θ)``) or
the squared transverse distance ``δ = d⊥²`` (eq. 11:
``U_θ = −kθ(θ̇ − θ_vd(δ))``). Built-in profiles also give the compact
parameter row (the law row, layout ``LAW_*`` below) that the compiled controllers
and the harness's metrics evaluate (:meth:`~Profile.kernel_row`).

Presets (the numbers of the paper's authors' runs)::

    slow         θ_vd = 0.075/4                   (the paper rounds it to 0.019)
    fast         θ_vd = 0.075
    sinusoidal   θ_vd = 0.0375 + 0.01875 sin(8πθ)
    progressive  δ-profile, δ_max = 0.4²  }
    medium       δ-profile, δ_max = 0.2²  }  0.075 for δ ≤ 0.01², 0.01 for δ ≥ δ_max,
    conservative δ-profile, δ_max = 0.05² }  linear in δ between
"""

from __future__ import annotations

import abc
import math
from typing import Callable

import numba as nb
import numpy as np

from pf_gym._validate import finite_number as _finite
from pf_gym.algebra.compiled import NJIT, NJIT_NORC
from pf_gym.model.dynamics import THETA, THETA_DOT, X_P
from pf_gym.model.errors import transverse_sq

# --- the law row: the pose-parameter law as the compiled controllers evaluate it --------------
#: ``[mode, kind, a0, a1, a2, a3]``
LAW_MODE, LAW_KIND, LAW_A0, LAW_A1, LAW_A2, LAW_A3 = range(6)
LAW_WIDTH = 6
#: modes: a θ-profile (Theorem 2), a δ-profile (eq. 11), no θ̈ (the env's timing law), an external ``U_θ``
MODE_THETA, MODE_DISTANCE, MODE_CLOCK, MODE_EXTERNAL = 0, 1, 2, 3
#: kinds of built-in profile: constant ``a0``; ``a0 + a1 sin(a2 θ + a3)``; piecewise linear in δ
#: (``a1`` for δ ≤ ``a0``, ``a3`` for δ ≥ ``a2``, linear in between)
KIND_CONSTANT, KIND_SINE, KIND_PWL = 0, 1, 2


def law_row(mode: int, kind: int = 0, a0: float = 0.0, a1: float = 0.0, a2: float = 0.0, a3: float = 0.0) -> np.ndarray:
    """A law row (layout above)."""
    row = np.zeros(LAW_WIDTH)
    row[LAW_MODE], row[LAW_KIND] = mode, kind
    row[LAW_A0], row[LAW_A1], row[LAW_A2], row[LAW_A3] = a0, a1, a2, a3
    return row


@nb.njit(**NJIT_NORC)
def vd_of_row(law, theta, delta):
    """``θ_vd`` of a built-in profile's law row at ``θ`` (θ-profiles) or ``δ = d⊥²`` (δ-profiles)."""
    if int(law[LAW_MODE]) == MODE_DISTANCE:
        s = (delta - law[LAW_A0]) / (law[LAW_A2] - law[LAW_A0])
        s = min(1.0, max(0.0, s))
        return law[LAW_A1] + s * (law[LAW_A3] - law[LAW_A1])
    if int(law[LAW_KIND]) == KIND_CONSTANT:
        return law[LAW_A0]
    return law[LAW_A0] + law[LAW_A1] * math.sin(law[LAW_A2] * theta + law[LAW_A3])


@nb.njit(**NJIT_NORC)
def dvd_of_row(law, arg):
    """``dθ_vd/d(arg)`` of a built-in profile's law row (``arg`` = θ, or δ for a δ-profile)."""
    kind = int(law[LAW_KIND])
    if kind == KIND_CONSTANT:
        return 0.0
    if kind == KIND_PWL:
        if law[LAW_A0] < arg < law[LAW_A2]:
            return (law[LAW_A3] - law[LAW_A1]) / (law[LAW_A2] - law[LAW_A0])
        return 0.0
    return law[LAW_A1] * law[LAW_A2] * math.cos(law[LAW_A2] * arg + law[LAW_A3])


@nb.njit(**NJIT)
def _vd_many(law, args, value, derivative):
    for i in range(args.shape[0]):
        value[i] = vd_of_row(law, args[i], args[i])
        derivative[i] = dvd_of_row(law, args[i])


@nb.njit(**NJIT_NORC)
def theta_law(x, r, law, ktheta, uext):
    """``U_θ`` of the law row at state ``x`` with the table evaluation ``r`` at its θ.

    Theorem 2 ``−kθ(θ̇ − θ_vd(θ)) + θ̇ θ_vd′(θ)`` for a θ-profile, eq. (11)
    ``−kθ(θ̇ − θ_vd(δ))`` for a δ-profile, 0 with the env's timing law, and
    ``uext`` (computed outside) for an external law.
    """
    mode = int(law[LAW_MODE])
    thd = x[THETA_DOT]
    if mode == MODE_THETA:
        th = x[THETA]
        return -ktheta * (thd - vd_of_row(law, th, 0.0)) + thd * dvd_of_row(law, th)
    if mode == MODE_DISTANCE:
        delta = transverse_sq((x[X_P], x[X_P + 1], x[X_P + 2]), r)
        return -ktheta * (thd - vd_of_row(law, 0.0, delta))
    if mode == MODE_CLOCK:
        return 0.0
    return uext


class Profile(abc.ABC):
    """Base class: ``value(arg)`` and ``derivative(arg)``, vectorized over numpy arrays."""

    depends_on = "theta"

    @abc.abstractmethod
    def value(self, arg):
        """``θ_vd`` at ``arg`` (θ, or δ for a distance profile)."""

    @abc.abstractmethod
    def derivative(self, arg):
        """``dθ_vd/d(arg)``."""

    def kernel_row(self) -> np.ndarray | None:
        """Parameters for the compiled controllers, or ``None`` (evaluate in Python)."""
        return None

    def __call__(self, arg):
        return self.value(arg)


class RowProfile(Profile):
    """A built-in profile: its law row (:meth:`kernel_row`) is the one definition of its values.

    :meth:`value` and :meth:`derivative` evaluate the row with the same compiled
    code as the controllers and the metrics (:func:`vd_of_row`, :func:`dvd_of_row`).
    """

    @abc.abstractmethod
    def kernel_row(self) -> np.ndarray:
        """The law row (:data:`LAW_WIDTH` floats, mode first) every evaluation of this profile reads."""

    def _eval(self, arg):
        a = np.asarray(arg, dtype=np.float64)
        flat = np.ascontiguousarray(a.reshape(-1))
        value, deriv = np.empty_like(flat), np.empty_like(flat)
        _vd_many(self.kernel_row(), flat, value, deriv)
        return value.reshape(a.shape), deriv.reshape(a.shape)

    def value(self, arg):
        return self._eval(arg)[0]

    def derivative(self, arg):
        return self._eval(arg)[1]


class Constant(RowProfile):
    """``θ_vd = v``."""

    def __init__(self, v: float):
        self.v = _finite(v, "profile value")
        if self.v <= 0:
            raise ValueError(f"profile value must be positive (Theorem 1 needs θ̇ > 0), got {v!r}")

    def kernel_row(self):
        return law_row(MODE_THETA, KIND_CONSTANT, self.v)

    def __repr__(self):
        return f"Constant({self.v})"


class Sinusoidal(RowProfile):
    """``θ_vd(θ) = offset + amplitude · sin(frequency · θ + phase)``."""

    def __init__(self, offset: float, amplitude: float, frequency: float, phase: float = 0.0):
        self.offset = _finite(offset, "offset")
        self.amplitude = _finite(amplitude, "amplitude")
        self.frequency = _finite(frequency, "frequency")
        self.phase = _finite(phase, "phase")
        if self.offset - abs(self.amplitude) <= 0:
            raise ValueError("offset must exceed |amplitude| so that θ_vd > 0 (Theorem 1 needs θ̇ > 0)")

    def kernel_row(self):
        return law_row(MODE_THETA, KIND_SINE, self.offset, self.amplitude, self.frequency, self.phase)

    def __repr__(self):
        return f"Sinusoidal({self.offset}, {self.amplitude}, {self.frequency}, {self.phase})"


class DistanceProfile(RowProfile):
    """Piecewise-linear ``θ_vd(δ)`` in the squared transverse distance ``δ = d⊥²`` (eq. 11).

    ``v_near`` for ``δ ≤ delta_near``, ``v_far`` for ``δ ≥ delta_far``, linear in between.
    """

    depends_on = "distance"

    def __init__(self, delta_far: float, v_near: float = 0.075, v_far: float = 0.01, delta_near: float = 0.01**2):
        self.delta_near = _finite(delta_near, "delta_near")
        self.delta_far = _finite(delta_far, "delta_far")
        self.v_near = _finite(v_near, "v_near")
        self.v_far = _finite(v_far, "v_far")
        if not 0 <= self.delta_near < self.delta_far:
            raise ValueError(f"need 0 <= delta_near < delta_far, got delta_near={delta_near}, delta_far={delta_far}")
        if self.v_near <= 0 or self.v_far <= 0:
            raise ValueError("v_near and v_far must be positive (Theorem 1 needs θ̇ > 0)")

    def kernel_row(self):
        return law_row(MODE_DISTANCE, KIND_PWL, self.delta_near, self.v_near, self.delta_far, self.v_far)

    def __repr__(self):
        return (
            f"DistanceProfile(delta_far={self.delta_far}, v_near={self.v_near}, v_far={self.v_far}, delta_near={self.delta_near})"
        )


class CallableProfile(Profile):
    """A user function ``fn(arg) -> θ_vd`` (vectorized); derivative by central differences if not given."""

    def __init__(self, fn: Callable, derivative: Callable | None = None, depends_on: str = "theta", step: float = 1e-6):
        if not callable(fn):
            raise ValueError(f"profile must be callable, got {fn!r}")
        if depends_on not in ("theta", "distance"):
            raise ValueError(f"depends_on must be 'theta' or 'distance', got {depends_on!r}")
        self.fn = fn
        self._d = derivative
        self.depends_on = depends_on
        self.step = step

    def value(self, arg):
        v = np.asarray(self.fn(np.asarray(arg, dtype=float)), dtype=float)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"profile returned a non-finite value {v!r} at {arg!r}")
        return np.broadcast_to(v, np.shape(arg)).copy()

    def derivative(self, arg):
        if self._d is not None:
            return np.asarray(self._d(np.asarray(arg, dtype=float)), dtype=float)
        a = np.asarray(arg, dtype=float)
        return (self.value(a + self.step) - self.value(a - self.step)) / (2 * self.step)


#: the pace of a built-in given no ``profile`` when the env sets none (``pace``): the paper's study-2 pace
DEFAULT_PACE = "fast"

PRESETS = {
    "slow": lambda: Constant(0.075 / 4),
    "fast": lambda: Constant(0.075),
    "sinusoidal": lambda: Sinusoidal(0.0375, 0.01875, 8 * np.pi),
    "progressive": lambda: DistanceProfile(0.4**2),
    "medium": lambda: DistanceProfile(0.2**2),
    "conservative": lambda: DistanceProfile(0.05**2),
}


def make_profile(spec) -> Profile:
    """A profile from a preset name, a positive number (constant), a :class:`Profile` or a callable."""
    if isinstance(spec, Profile):
        return spec
    if isinstance(spec, str):
        if spec not in PRESETS:
            raise ValueError(f"unknown profile {spec!r}; expected one of {sorted(PRESETS)}, a number or a Profile")
        return PRESETS[spec]()
    if isinstance(spec, (int, float, np.floating)) and not isinstance(spec, bool):
        return Constant(spec)
    if callable(spec):
        return CallableProfile(spec)
    raise ValueError(f"profile must be a preset name {sorted(PRESETS)}, a number, a Profile or a callable, got {spec!r}")


def task_pace(env):
    """The task's pace (``pace`` of the env's :class:`~pf_gym.envs.rules.EpisodeRules`), or :data:`DEFAULT_PACE`.

    The built-in laws run at it when they are given no ``profile``; any controller can read the same setting
    (``pf_gym.envs.rules_of(env).pace``, also in ``env.unwrapped.config.settings()``). ``env`` may be an env, a
    wrapper, the native vector env or a ``SyncVectorEnv`` (its first sub-env); an object without rules (a bare
    :class:`~pf_gym.model.plant.Plant`) has no pace.
    """
    from pf_gym.envs import rules_of

    try:
        pace = rules_of(env).pace
    except ValueError:  # not an env of this package (a bare plant): no task, no pace
        return DEFAULT_PACE
    return DEFAULT_PACE if pace is None else pace
