"""Scenario starts: a ``[[starts]]`` table, validated, and its env reset options on a reference."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pf_gym.algebra import quat
from pf_gym.bench import tables
from pf_gym.envs.starts import RANDOM_START_KEYS
from pf_gym.model.references import Reference

START_KEYS = ("name", "p", "v", "w", "q", "theta", "theta_dot", "attitude_ypr_deg", "qe_scalar_sign", "random_start", "seeds")


@dataclass(frozen=True)
class Start:
    """One ``[[starts]]`` entry; :meth:`options` turns it into env reset options.

    ``spec["seeds"] = k`` (optional) runs the start with the first ``k`` seeds
    of the run only: a start whose episodes the seed does not change (no random
    part, in an env without random disturbances) needs one.
    """

    name: str
    spec: dict = field(default_factory=dict)

    def seeds(self, seed_list: list) -> list:
        """The seeds this start runs with, out of the run's ``seed_list``."""
        k = self.spec.get("seeds")
        return list(seed_list) if k is None else list(seed_list)[:k]

    def options(self, ref: Reference) -> dict:
        """Reset options (``p, v, q, w, theta, theta_dot, random_start``) on reference ``ref``."""
        s = self.spec
        opts = {k: s[k] for k in ("v", "w", "theta_dot", "random_start") if k in s}
        theta = s.get("theta")
        if "p" in s:
            opts["p"] = list(map(float, s["p"]))
            if theta is None:
                theta = float(ref.project(np.asarray(opts["p"]))[0])
        if theta is None and "random_start" not in s:
            theta = ref.theta0
        if theta is not None:
            if not ref.theta0 <= theta <= ref.thetaf:
                raise ValueError(f"start {self.name!r}: theta must lie in [{ref.theta0}, {ref.thetaf}], got {theta}")
            opts["theta"] = float(theta)
        q = None
        if "q" in s:
            q = quat.normalize(np.asarray(s["q"], dtype=float), f"start {self.name!r}: q")
        elif "attitude_ypr_deg" in s:
            yaw, pitch, roll = np.radians(s["attitude_ypr_deg"])
            r = quat.mul(
                quat.mul(quat.from_axis_angle([0, 0, 1], yaw), quat.from_axis_angle([0, 1, 0], pitch)),
                quat.from_axis_angle([1, 0, 0], roll),
            )
            q = quat.mul(ref.attitude(theta), r)
        if "qe_scalar_sign" in s:
            if theta is None:
                raise ValueError(f"start {self.name!r}: qe_scalar_sign needs a definite start (p or theta)")
            if q is None:
                q = ref.attitude(theta)
            if np.sign(qe_scalar(q, ref, theta)) != s["qe_scalar_sign"]:
                q = -q
        if q is not None:
            opts["q"] = [float(c) for c in q]
        return opts


def qe_scalar(q, ref: Reference, theta) -> float:
    """Scalar part of the rotation of ``q̂_e``: ``(q ∘ q_d*(θ))_w`` (decides λ in eq. 10)."""
    return float(quat.mul(np.asarray(q, dtype=float), quat.conj(ref.attitude(theta)))[..., 0])


def check_start(d: dict, where: str) -> Start:
    d = dict(tables.table(d, where))
    tables.unknown(d, START_KEYS, where)
    name = tables.name(d.pop("name", None), f"{where} name")
    for key, n in (("p", 3), ("v", 3), ("w", 3), ("q", 4), ("attitude_ypr_deg", 3)):
        if key in d:
            d[key] = tables.vector(d[key], n, f"{where} {key}")
    for key in ("theta", "theta_dot"):
        if key in d:
            d[key] = tables.vector([d[key]], 1, f"{where} {key}")[0]
    if "q" in d and "attitude_ypr_deg" in d:
        raise ValueError(f"{where}: give q or attitude_ypr_deg, not both")
    if "seeds" in d and (isinstance(d["seeds"], bool) or not isinstance(d["seeds"], int) or d["seeds"] < 1):
        raise ValueError(f"{where} seeds must be a positive integer (run this start with the first k seeds), got {d['seeds']!r}")
    if "qe_scalar_sign" in d and d["qe_scalar_sign"] not in (1, -1):
        raise ValueError(f"{where} qe_scalar_sign must be 1 or -1, got {d['qe_scalar_sign']!r}")
    if "random_start" in d:
        rs = d["random_start"]
        if rs is not True and not isinstance(rs, dict):
            raise ValueError(f"{where} random_start must be true or a table, got {rs!r}")
        if isinstance(rs, dict):
            tables.unknown(rs, RANDOM_START_KEYS, f"{where} random_start")
        if "attitude_ypr_deg" in d or "qe_scalar_sign" in d:
            raise ValueError(f"{where}: attitude_ypr_deg / qe_scalar_sign need an explicit start, not random_start")
    return Start(name, d)
