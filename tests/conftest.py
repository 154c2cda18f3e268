"""Test-wide settings: single-threaded numerical libraries (these machines have 2 cores); the shared helpers.

The tests mirror the package: ``tests/<layer>/`` for ``algebra``, ``model``,
``envs``, ``baselines``, ``rl``, ``bench``, ``cli`` and the package as a whole
(``package``). One layer's tests run alone (``pytest tests/model``). Helper
modules shared by several layers (``_strategies``, ``_backend_helpers``) live
in ``tests/`` itself, which is put on ``sys.path`` here.
"""

import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402


def pytest_sessionstart(session):
    """With a cold kernel cache, fill it first with ``pf-gym compile`` (its parts in parallel processes), so that the
    test workers, the commands the tests start and Ray's worker processes load the kernels instead of each compiling
    them at once. Under pytest-xdist this runs in the controller, before the workers start."""
    if hasattr(session.config, "workerinput"):
        return
    from pf_gym.bench.run.runner import kernels_cached

    if not kernels_cached():
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pf_gym", "compile", "--quiet"], check=False)
        # before pytest's clock starts: say what it took, so that the session's time is not mistaken for the whole
        line = f"pf-gym compile: kernels ready in {time.perf_counter() - t0:.1f} s (not in pytest's time below)"
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line(line)
        else:
            print(line, flush=True)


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


#: test files that start Ray clusters: run on one worker under ``pytest -n N --dist loadgroup`` (pytest-xdist),
#: so that two local clusters never compete for the same ports, session folder and 2 cores
RAY_FILES = ("test_ray.py", "test_ray_cluster.py")


def pytest_collection_modifyitems(config, items):
    """The Ray tests form one xdist group. The Ray files, then the files that hold ``slow`` tests, are handed out
    first, so that the two workers end together on short tests instead of one finishing a long test alone. The
    sort moves whole files, in their order (a file's module-scoped fixtures are set up once)."""
    slow_files = set()
    for item in items:
        if item.path.name in RAY_FILES:
            item.add_marker(pytest.mark.xdist_group("ray"))
        if item.get_closest_marker("slow"):
            slow_files.add(item.path)
    items.sort(key=lambda item: 0 if item.path.name in RAY_FILES else 1 if item.path in slow_files else 2)
