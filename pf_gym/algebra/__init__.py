"""Algebra, the bottom layer: quaternions and dual quaternions.

* :mod:`pf_gym.algebra.quat`, :mod:`pf_gym.algebra.dq` -- numpy functions on ``(..., 4)`` / ``(..., 8)`` arrays;
* :mod:`pf_gym.algebra.compiled` -- the same operations as compiled tuple functions for the per-step kernels.
"""
