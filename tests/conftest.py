"""Test-wide settings: single-threaded numerical libraries (these machines have 2 cores)."""

import os
import sys

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="session")
def _single_threaded_torch():
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    yield


@pytest.fixture(autouse=True, scope="session")
def _no_ray_left():
    """A Ray instance some test started in this process is shut down with the session (its processes with it)."""
    yield
    ray = sys.modules.get("ray")
    if ray is not None and getattr(ray, "is_initialized", lambda: False)():
        ray.shutdown()
