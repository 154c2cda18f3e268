"""The time-optimal bound of a task, per episode, and the check that no arrival beats it.

:func:`pf_gym.model.time_optimal.time_optimal` gives the least time in which a
body can traverse the reference *exactly* from rest, under the plant's actuator
limits. A task's episodes may meet another plant than the nominal one, so the
bound is computed on the most favourable plant the task can draw (every
relaxation keeps it a lower bound):

* with ``model_mismatch`` or ``mass_randomization``, the lightest mass of its
  range (the feasible accelerations ``‖a − g‖``-sets of ``|f| ≤ F`` scale as
  ``F / m`` about ``g``, so the lightest body's contain every other's) and no
  rotational constraints (the inertia is random);
* otherwise the nominal plant with the translational and rotational limits.

Dropped (as in :mod:`pf_gym.model.time_optimal`): the action delay, the
divergence bounds and the disturbances -- a tailwind can push a body faster
than any bound that ignores it, so an arrival somewhat under the bound is not
by itself a fault; far under it (:data:`MARGIN`) means a controller that does
not traverse the path or a task whose bound is wrong. Each episode is compared
with the bound from its own start parameter θ (exact traversal from rest
there; a body that starts off the path must in addition reach it).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from pf_gym.bench.run.scenario import Scenario, cached_reference
from pf_gym.envs.config import TaskConfig
from pf_gym.model import disturbances as dist
from pf_gym.model.time_optimal import time_optimal

#: an arrival more than this fraction under its bound fails the check
MARGIN = 0.10
#: disturbances that draw the episode's mass and inertia
_RANDOM_MODEL = (dist.SPECS["model_mismatch"], dist.SPECS["mass_randomization"])


@dataclass
class TaskBound:
    """The bound of one task's plant (module docstring), evaluated from any start θ and cached.

    ``time`` is the bound from rest at the reference's ``θ0`` (``None`` with
    ``reason`` if toppra finds no traversal); ``constraints`` the limits used;
    ``notes`` how the plant was made favourable.
    """

    plant: object
    rotational: bool
    theta0: float
    notes: tuple = ()
    time: float | None = None
    constraints: tuple = ()
    reason: str = ""
    #: where the episode's θ counts as at its end (the task's rules; ``None``: the env's default)
    theta_end: float | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    def at(self, theta_start) -> float | None:
        """The bound (s) of an episode that starts at rest at ``theta_start`` (``None`` if there is none)."""
        if theta_start is None or not math.isfinite(theta_start):
            return None
        th = max(float(theta_start), self.theta0)
        if th not in self._cache:
            try:
                prof = time_optimal(self.plant, theta_start=th, theta_end=self.theta_end, rotational=self.rotational)
                self._cache[th] = prof.total_time
                if not self.constraints:
                    self.constraints = prof.constraints
            except ValueError as e:
                self._cache[th] = None
                self.reason = self.reason or str(e)
        return self._cache[th]

    def record(self) -> dict:
        """JSON data: the bound from θ0, the constraints used, the notes, the reason when there is none."""
        return {
            "time_optimal_bound": self.time,
            "constraints": list(self.constraints),
            "notes": list(self.notes),
            **({"reason": self.reason} if self.time is None else {}),
        }


def task_bound(scenario: Scenario) -> TaskBound:
    """The :class:`TaskBound` of a scenario's ``[env]`` (the task's plant, without any variant's overrides)."""
    kw = dict(scenario.env)
    kw["reference"] = cached_reference(kw.get("reference", "spatial"))
    cfg = TaskConfig(**kw)
    plant, rotational, notes = cfg.plant, True, []
    random = [d for d in cfg.disturbances if isinstance(d, _RANDOM_MODEL)]
    if random:
        lo = min(float(d.mass_range[0]) for d in random)
        plant = dataclasses.replace(plant, mass=plant.mass * min(lo, 1.0)) if lo < 1.0 else plant
        rotational = False
        notes.append(
            f"mass {plant.mass:g} kg, the lightest the task draws; no torque limits (the inertia is random)"
            if lo < 1.0
            else "no torque limits (the inertia is random)"
        )
    notes.append("dropped: action delay, divergence bounds, disturbances")
    tb = TaskBound(plant, rotational, float(plant.reference.theta0), tuple(notes), theta_end=cfg.rules.theta_end(plant.reference))
    tb.time = tb.at(tb.theta0)
    return tb


def episode_bounds(bound: TaskBound, rows: list) -> list:
    """Per row, the bound from its ``start_theta`` (``None`` for rows without one, e.g. errors)."""
    return [bound.at(r.get("start_theta")) for r in rows]


def arrival_ratio(row: dict, bound) -> float | None:
    """``completion_time / bound`` of an arrived episode, else ``None``."""
    t = row.get("completion_time")
    if not row.get("arrived") or t is None or not bound:
        return None
    return float(t) / float(bound)


def check_bounds(rows: list, bounds: list, margin: float = MARGIN) -> dict:
    """Whether every arrived episode took at least ``(1 − margin)`` × its bound.

    Returns ``{"checked", "min_ratio", "violations": [{"variant", "start", "seed", "ratio"}], "passed"}``.
    """
    ratios = [(r, arrival_ratio(r, b)) for r, b in zip(rows, bounds)]
    ratios = [(r, q) for r, q in ratios if q is not None]
    bad = [
        {"variant": r.get("variant"), "start": r.get("start"), "seed": r.get("seed"), "ratio": q}
        for r, q in ratios
        if q < 1.0 - margin
    ]
    return {
        "checked": len(ratios),
        "min_ratio": min((q for _, q in ratios), default=None),
        "margin": margin,
        "violations": bad,
        "passed": not bad,
    }
