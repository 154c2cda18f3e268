"""The composite score used to rank controllers (lower is better).

    score = completion_time + W_DEVIATION · ∫ d⊥ dt + FAILURE_PENALTY · failed

``completion_time`` is the time (s) at which θ reached θf (the episode's
``max_time`` if it never did), ``∫ d⊥ dt`` (m·s) the integral of the transverse
distance over the episode and ``failed`` is 1 when the episode diverged or did
not complete. With ``W_DEVIATION = 10 s/(m·s)`` a controller may spend one more
second on the path for every 0.1 m·s of deviation it avoids.
"""

from __future__ import annotations

import math

W_DEVIATION = 10.0
FAILURE_PENALTY = 100.0


def composite_score(completion_time: float, int_transverse_distance: float, failed: bool) -> float:
    """The composite score of one episode (see the module docstring)."""
    for name, v in (("completion_time", completion_time), ("int_transverse_distance", int_transverse_distance)):
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a non-negative finite number, got {v!r}")
    return float(completion_time) + W_DEVIATION * float(int_transverse_distance) + FAILURE_PENALTY * float(bool(failed))
