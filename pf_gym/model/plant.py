"""The plant as a controller may know it: a typed, frozen description of the nominal model.

A :class:`Plant` holds every model value of ``PoseFollowing-v0`` once, in
canonical form: the mass, the 3×3 inertia (its inverse computed once), the
control period and its RK4 substeps, the reference and the interpolation table
the kernels evaluate, the action bounds, the timing law and the time limit.
The env builds it from its keywords (:class:`pf_gym.envs.config.TaskConfig`)
and publishes it as ``env.unwrapped.plant`` (and ``vector_env.plant``);
controllers read it through :func:`pf_gym.envs.plant_of`, whatever wraps the env.

The values are *nominal*: a disturbance that randomizes the mass or inertia per
episode changes the simulated body, not this description.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pf_gym.model.dynamics import NU
from pf_gym.model.references.base import Reference
from pf_gym.model.references.table import ReferenceTable


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Plant:
    """Nominal model of the augmented rigid body (paper eq. 4) and its reference.

    Attributes
    ----------
    mass : float
        kg.
    inertia : ndarray (3, 3)
        Symmetric positive-definite inertia in the body frame, kg·m² (read-only).
    dt : float
        Control period (s): the action is held over it.
    substeps : int
        RK4 steps per control period.
    reference : Reference
        The geometric reference Γ (eq. 3).
    table : ReferenceTable
        The interpolation table of ``reference`` that the env's kernel evaluates;
        controllers should evaluate the reference through it too.
    action_high : ndarray (7,)
        Bounds ``|f_i| ≤ force_limit``, ``|τ_i| ≤ torque_limit``, ``|θ̈| ≤ theta_ddot_limit`` (read-only).
    timing_law : float or None
        ``T`` (s) when the env drives ``θ = θ_start + t/T`` (pose-tracking), else ``None``.
    max_time : float
        Episode time limit (s).
    theta_tolerance : float
        The episode ends when ``θ ≥ θf − theta_tolerance``.
    """

    mass: float
    inertia: np.ndarray
    dt: float
    substeps: int
    reference: Reference
    table: ReferenceTable
    action_high: np.ndarray
    timing_law: float | None = None
    max_time: float = 120.0
    theta_tolerance: float = 1e-3

    def __post_init__(self):
        object.__setattr__(self, "inertia", _frozen(self.inertia))
        object.__setattr__(self, "action_high", _frozen(self.action_high))
        if self.inertia.shape != (3, 3) or self.action_high.shape != (NU,):
            raise ValueError(
                f"Plant: inertia must be 3x3 and action_high ({NU},), got {self.inertia.shape}, {self.action_high.shape}"
            )

    @cached_property
    def inertia_inv(self) -> np.ndarray:
        """``J⁻¹`` (read-only), computed once."""
        return _frozen(np.linalg.inv(self.inertia))

    @property
    def action_low(self) -> np.ndarray:
        return -self.action_high

    @property
    def force_limit(self) -> float:
        return float(self.action_high[0])

    @property
    def torque_limit(self) -> float:
        return float(self.action_high[3])

    @property
    def theta_ddot_limit(self) -> float:
        return float(self.action_high[6])

    @property
    def theta0(self) -> float:
        return self.reference.theta0

    @property
    def thetaf(self) -> float:
        return self.reference.thetaf

    def __repr__(self) -> str:
        return (
            f"Plant(mass={self.mass:g}, inertia={self.inertia.tolist()}, dt={self.dt:g}, substeps={self.substeps}, "
            f"reference={self.reference.name!r}, timing_law={self.timing_law}, max_time={self.max_time:g})"
        )
