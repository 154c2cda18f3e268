"""Calls run in a forked process beside a command (pf_gym.bench.run.backends.beside), and reproduce's use of it."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from pf_gym.bench.run.backends.beside import Beside, NotDone, available

pytestmark = pytest.mark.skipif(not available(), reason="needs fork and two CPUs")


def test_the_calls_values_come_back_in_any_order_and_a_call_that_raised_is_not_done():
    base = 10  # a closure: the fork inherits it

    def boom():
        raise RuntimeError("the controller exploded")

    b = Beside.start([("a", lambda: base + 1), ("bad", boom), ("c", lambda: {"rows": [base, 2.5]})])
    try:
        assert b.result("c") == {"rows": [10, 2.5]}
        assert b.result("a") == 11
        with pytest.raises(NotDone, match="RuntimeError: the controller exploded"):
            b.result("bad")
        with pytest.raises(KeyError):
            b.result("never asked for")
    finally:
        b.close()
    assert not b.proc.is_alive()


def test_a_process_that_dies_is_not_done_within_seconds_not_a_hang():
    b = Beside.start([("first", lambda: os.getpid()), ("slow", lambda: time.sleep(60))])
    try:
        pid = b.result("first")
        assert pid != os.getpid()
        os.kill(pid, signal.SIGKILL)
        t0 = time.monotonic()
        with pytest.raises(NotDone, match="ended"):
            b.result("slow")
        assert time.monotonic() - t0 < 5
    finally:
        b.close()


@pytest.mark.slow  # reproduce all twice (truncated studies)
def test_reproduce_all_gives_the_same_files_with_the_checks_and_figures_beside_as_in_one_process(tmp_path):
    from pf_gym.cli import main

    files = {}
    for mode, extra in (("beside", []), ("one", ["--workers", "1"])):
        out = tmp_path / mode
        main(["reproduce", "all", "--max-time", "0.4", "--out", str(out), "--quiet", *extra])
        claims = json.loads((out / "claims.json").read_text())
        files[mode] = {
            "claims": [{k: v for k, v in c.items() if k != "seconds"} for c in claims],
            **{str(p.relative_to(out)): p.read_bytes() for p in sorted(out.glob("*/figures/*.png"))},
        }
    assert len(files["one"]) == 5 and files["beside"].keys() == files["one"].keys()
    assert files["beside"] == files["one"]
