"""A closed output pipe (``pf-gym … | head -1``) stops the run with 141 and is never an episode's error."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHATTY = textwrap.dedent(
    """
    import baselines


    class Chatty:
        # prints a line on every step, as a debugging user would
        def __init__(self, env, **params):
            self.inner = baselines.make("pose-following", env)

        def reset(self):
            self.inner.reset()

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            print("step", flush=True)
            return self.inner.predict(obs, state, episode_start, deterministic)
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_closed_stdout_stops_the_run_with_141_and_records_no_error(tmp_path, workers):
    (tmp_path / "chatty.py").write_text(CHATTY)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "pf_gym", "bench", "--scenario", "stability", "--controllers", "chatty.py:Chatty"]
    cmd += ["--max-time", "5", "--out", str(out), "--workers", str(workers), "--quiet", "--no-figures"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()  # two workers may interleave their "step" and "\n" writes on the shared pipe
    assert first.endswith(b"\n") and first[:-1].replace(b"step", b"") == b"" and first.startswith(b"step"), first
    proc.stdout.close()  # as `| head -1` does
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 141, err.decode()
    res = json.loads((out / "results.json").read_text())
    assert res["errors"] == [] and res["run"]["errors"] == 0
    assert res["run"]["interrupted"] is True
    statuses = {r["status"] for r in res["rows"]}
    assert statuses <= {"completed", "interrupted"} and "interrupted" in statuses
    assert all(r["status"] != "error" and "BrokenPipe" not in (r["failure"] or "") for r in res["rows"])
    assert b"Traceback" not in err


def test_a_controllers_own_broken_pipe_is_its_error(tmp_path):
    # a BrokenPipeError from a pipe the controller itself opened is the controller's error, not a stop
    from pf_gym.bench.run import signals

    r, w = os.pipe()
    os.close(r)
    try:
        with pytest.raises(BrokenPipeError) as info:
            os.write(w, b"x")
    finally:
        os.close(w)
    signals.stop_if_output_closed(info.value)  # stdout and stderr are fine: returns, no Stopped
    signals.stop_if_output_closed(ValueError("other"))
