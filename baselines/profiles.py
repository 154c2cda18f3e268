"""Velocity profiles ``θ_vd`` for the pose-parameter law (Theorem 2, eq. 11).

A profile is a small object with :meth:`~Profile.value` and
:meth:`~Profile.derivative`; ``depends_on`` says whether its argument is the
pose parameter ``θ`` (Theorem 2: ``U_θ = −kθ(θ̇ − θ_vd(θ)) + θ̇ θ_vd′(θ)``) or
the squared transverse distance ``δ = d⊥²`` (eq. 11:
``U_θ = −kθ(θ̇ − θ_vd(δ))``). Built-in profiles also give the compact
parameter row the compiled controllers evaluate (:meth:`~Profile.kernel_row`).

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
from typing import Callable

import numpy as np

from pf_gym._validate import finite_number as _finite

# kernel_row layout: [mode, kind, a0, a1, a2, a3]; mode 0 = θ-profile, 1 = δ-profile
KIND_CONSTANT, KIND_SINE, KIND_PWL = 0, 1, 2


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


class Constant(Profile):
    """``θ_vd = v``."""

    def __init__(self, v: float):
        self.v = _finite(v, "profile value")
        if self.v <= 0:
            raise ValueError(f"profile value must be positive (Theorem 1 needs θ̇ > 0), got {v!r}")

    def value(self, arg):
        return np.full(np.shape(arg), self.v)

    def derivative(self, arg):
        return np.zeros(np.shape(arg))

    def kernel_row(self):
        return np.array([0.0, KIND_CONSTANT, self.v, 0.0, 0.0, 0.0])

    def __repr__(self):
        return f"Constant({self.v})"


class Sinusoidal(Profile):
    """``θ_vd(θ) = offset + amplitude · sin(frequency · θ + phase)``."""

    def __init__(self, offset: float, amplitude: float, frequency: float, phase: float = 0.0):
        self.offset = _finite(offset, "offset")
        self.amplitude = _finite(amplitude, "amplitude")
        self.frequency = _finite(frequency, "frequency")
        self.phase = _finite(phase, "phase")
        if self.offset - abs(self.amplitude) <= 0:
            raise ValueError("offset must exceed |amplitude| so that θ_vd > 0 (Theorem 1 needs θ̇ > 0)")

    def value(self, arg):
        return self.offset + self.amplitude * np.sin(self.frequency * np.asarray(arg, dtype=float) + self.phase)

    def derivative(self, arg):
        return self.amplitude * self.frequency * np.cos(self.frequency * np.asarray(arg, dtype=float) + self.phase)

    def kernel_row(self):
        return np.array([0.0, KIND_SINE, self.offset, self.amplitude, self.frequency, self.phase])

    def __repr__(self):
        return f"Sinusoidal({self.offset}, {self.amplitude}, {self.frequency}, {self.phase})"


class DistanceProfile(Profile):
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

    def value(self, arg):
        d = np.asarray(arg, dtype=float)
        s = np.clip((d - self.delta_near) / (self.delta_far - self.delta_near), 0.0, 1.0)
        return self.v_near + s * (self.v_far - self.v_near)

    def derivative(self, arg):
        d = np.asarray(arg, dtype=float)
        inside = (d > self.delta_near) & (d < self.delta_far)
        return np.where(inside, (self.v_far - self.v_near) / (self.delta_far - self.delta_near), 0.0)

    def kernel_row(self):
        return np.array([1.0, KIND_PWL, self.delta_near, self.v_near, self.delta_far, self.v_far])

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
