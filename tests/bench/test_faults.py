"""Faults at the command line, tested as a user meets them: a bad ``--out``, signals sent to real processes,
results folders that must hold one run each, inputs that must fail before the first episode, file permissions.

The signal tests start ``python -m pf_gym`` in its own session with its output on pipes read by threads, send
a real SIGTERM / SIGHUP / SIGINT / SIGKILL once the progress bar moves, and bound every wait: a hang fails the
test. The pipes reach end-of-file only when every process holding them has exited, so "no orphan holds the
caller's stdout/stderr" is checked directly.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pf_gym.cli import main

BENCH = ["bench", "--scenario", "tracking-vs-following", "--max-time", "0.2", "--quiet"]
QUICK = [*BENCH, "--controllers", "progressive"]
#: a long run on both backends: 2000 random starts, about 10 s of simulated time each
LONG = ["montecarlo", "--starts", "2000", "--max-time", "120"]


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture
def no_episode(monkeypatch):
    """Fail the test if an episode batch starts."""
    import pf_gym.bench.run.runner as R

    def boom(*a, **k):
        raise AssertionError("an episode ran")

    monkeypatch.setattr(R, "run_batch", boom)


# --------------------------------------------------------------------------- 1: an unusable --out
def _unusable(case, tmp_path) -> Path:
    if case == "a file":
        (tmp_path / "f").write_text("x")
        return tmp_path / "f"
    if case == "below a file":
        (tmp_path / "f").write_text("x")
        return tmp_path / "f" / "out"
    if case == "kernel refuses":  # sysfs: no process, root or not, may create a folder there
        if not Path("/sys/kernel").is_dir():
            pytest.skip("no /sys")
        return Path("/sys/kernel/pf-gym-out")
    if case == "no permission":
        if os.geteuid() == 0:
            pytest.skip("root ignores file modes")
        d = tmp_path / "locked"
        d.mkdir()
        d.chmod(0o500)
        return d / "out"
    raise AssertionError(case)


@pytest.mark.parametrize("case", ["a file", "below a file", "kernel refuses", "no permission"])
def test_unusable_out_is_a_usage_error_before_any_episode(case, tmp_path, capsys, no_episode):
    out = _unusable(case, tmp_path)
    rc, stdout, err = run([*QUICK, "--out", out], capsys)
    assert rc == 2 and "pf-gym bench: error: --out:" in err and str(out) in err, err
    assert "Traceback" not in err and "results in" not in stdout


def test_an_unusable_default_folder_is_a_usage_error(tmp_path, capsys, monkeypatch, no_episode):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs").write_text("not a folder")
    rc, _, err = run(QUICK, capsys)
    assert rc == 2 and "the default output folder: 'runs' is a file" in err and "give --out" in err


def test_read_only_mount_is_a_usage_error(tmp_path):
    """A read-only file system (a tmpfs mounted read-only in a private mount namespace)."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare")
    mnt = tmp_path / "ro"
    mnt.mkdir()
    probe = subprocess.run(["unshare", "-rm", "true"], capture_output=True, timeout=20)
    if probe.returncode != 0:
        pytest.skip("no user namespaces here")
    cmd = " ".join(
        [f"mount -t tmpfs -o ro tmpfs {mnt} &&", "exec", sys.executable, "-m", "pf_gym", *QUICK, "--out", f"{mnt}/out"]
    )
    r = subprocess.run(["unshare", "-rm", "sh", "-c", cmd], capture_output=True, text=True, timeout=240)
    assert r.returncode == 2 and "--out: cannot create the folder" in r.stderr and "Read-only file system" in r.stderr, r.stderr


# --------------------------------------------------------------------------- 3: one run per folder
def _files(d: Path) -> dict:
    return {p.relative_to(d).as_posix(): p.stat().st_mtime_ns for p in d.rglob("*") if p.is_file()}


def test_a_used_out_is_refused_unless_force_and_force_leaves_only_the_new_run(tmp_path, capsys):
    out = tmp_path / "o"
    assert run([*QUICK, "--out", out], capsys)[0] == 0
    first = _files(out)
    assert {"results.json", "results.csv", "metrics.md", "figures/fig2_tracking_vs_following.png"} <= set(first)
    marker = json.loads((out / ".pf-gym-run.json").read_text())
    assert marker["state"] == "finished" and marker["exit_status"] == 0
    rc, _, err = run([*QUICK, "--out", out, "--no-figures"], capsys)
    assert rc == 2 and "--out:" in err and "is not empty" in err and "--force" in err
    assert _files(out) == first  # untouched
    rc, _, _ = run([*QUICK, "--out", out, "--no-figures", "--seed", "5", "--force"], capsys)
    assert rc == 0 and not (out / "figures").exists()  # nothing of the first run is left
    doc = json.loads((out / "results.json").read_text())
    assert [r["seed"] for r in doc["rows"]] == [5]


def test_force_never_deletes_a_folder_pf_gym_did_not_write(tmp_path, capsys, no_episode):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    rc, _, err = run([*QUICK, "--out", out, "--force"], capsys)
    assert rc == 2 and "not a pf-gym results folder" in err and (out / "thesis.tex").read_text() == "precious"


def test_an_empty_out_is_used(tmp_path, capsys):
    out = tmp_path / "empty"
    out.mkdir()
    assert run([*QUICK, "--out", out, "--no-figures"], capsys)[0] == 0 and (out / "results.json").is_file()


def _popen(argv, cwd, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "pf_gym", *map(str, argv)],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **kw,
    )


def test_two_runs_started_in_the_same_second_get_their_own_folders(tmp_path):
    while time.time() % 1.0 > 0.3:  # start both early in a second: the old default had one-second resolution
        time.sleep(0.02)
    procs = [_popen([*QUICK, "--no-figures", "--seed", str(s)], tmp_path) for s in (1, 2)]
    outs = [p.communicate(timeout=240) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    folders = sorted((tmp_path / "runs").iterdir())
    assert len(folders) == 2
    seeds = sorted(json.loads((d / "results.json").read_text())["rows"][0]["seed"] for d in folders)
    assert seeds == [1, 2]


# --------------------------------------------------------------------------- 2, 4: signals on real processes
def _group_alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` still runs (zombies waiting for an init that reaps them do not count)."""
    if not Path("/proc/self/stat").exists():
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        return True
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


class Proc:
    """``python -m pf_gym ARGV`` in its own session; stdout/stderr read by threads until end-of-file."""

    def __init__(self, argv, cwd):
        self.p = _popen(argv, cwd)
        self.text = {"out": [], "err": []}
        self.readers = [
            threading.Thread(target=self._read, args=(self.p.stdout, "out"), daemon=True),
            threading.Thread(target=self._read, args=(self.p.stderr, "err"), daemon=True),
        ]
        for t in self.readers:
            t.start()

    def _read(self, f, key):
        for chunk in iter(lambda: f.read(1), ""):
            self.text[key].append(chunk)

    def out(self):
        return "".join(self.text["out"])

    def err(self):
        return "".join(self.text["err"])

    def wait_for_progress(self, timeout=240.0, beyond: int = 0):
        """Wait until the progress bar shows more than ``beyond`` simulated seconds done (polling, not a fixed sleep)."""
        t0 = time.monotonic()
        while max((int(n) for n in re.findall(r"\| *(\d+)/\d+ sim-s", self.err())), default=0) <= beyond:
            assert self.p.poll() is None, f"exited early ({self.p.returncode}): {self.err()[-2000:]}"
            assert time.monotonic() - t0 < timeout, "no progress"
            time.sleep(0.05)

    def progress(self) -> int:
        """The simulated seconds done, as the progress bar last showed them."""
        return max((int(n) for n in re.findall(r"\| *(\d+)/\d+ sim-s", self.err())), default=0)

    def finish(self, timeout=60.0):
        """The exit status; asserts that the pipes close (no process of the session holds them) and nothing is left."""
        rc = self.p.wait(timeout=timeout)
        for t in self.readers:
            t.join(timeout=15.0)
            assert not t.is_alive(), "a process still holds the caller's stdout/stderr after pf-gym exited"
        deadline = time.monotonic() + 5.0
        while _group_alive(self.p.pid):
            assert time.monotonic() < deadline, "processes of the run outlived it"
            time.sleep(0.1)
        return rc

    def kill(self):
        try:
            os.killpg(self.p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.fixture
def proc(tmp_path):
    started = []

    def start(argv):
        started.append(Proc(argv, tmp_path))
        return started[-1]

    yield start
    for p in started:
        p.kill()


def _saved(out: Path) -> dict:
    doc = json.loads((out / "results.json").read_text())
    assert doc["run"]["interrupted"] is True and doc["rows"]
    assert {r["status"] for r in doc["rows"]} <= {"converged", "timeout", "diverged", "interrupted"}
    return doc


@pytest.mark.parametrize(
    "sig, workers, status",
    [(signal.SIGTERM, 2, 143), (signal.SIGHUP, 2, 129), (signal.SIGTERM, 1, 143)],
    ids=["SIGTERM-workers", "SIGHUP-workers", "SIGTERM-single-process"],
)
@pytest.mark.slow  # a montecarlo command per signal, stopped mid-run
def test_a_stop_signal_saves_the_finished_episodes_says_where_and_leaves_no_process(sig, workers, status, tmp_path, proc):
    out = tmp_path / "run"
    p = proc([*LONG, "--workers", workers, "--out", out])
    p.wait_for_progress()
    p.wait_for_progress(beyond=p.progress())  # the run is stepping, its handlers in place: the bar moved again
    os.kill(p.p.pid, sig)  # the parent only, as `kill`, docker stop, a scheduler or a closed terminal do
    assert p.finish() == status, p.err()[-2000:]
    assert re.search(rf"\nstopped by {signal.Signals(sig).name}: .* in {re.escape(str(out))}\n", p.err()), p.err()[-500:]
    doc = _saved(out)
    assert doc["run"]["workers"] == workers
    assert json.loads((out / ".pf-gym-run.json").read_text())["state"] == "interrupted"


@pytest.mark.slow  # a montecarlo command with workers, stopped
def test_ctrl_c_to_the_whole_group_with_workers(tmp_path, proc):
    out = tmp_path / "run"
    p = proc([*LONG, "--workers", 2, "--out", out])
    p.wait_for_progress()
    p.wait_for_progress(beyond=p.progress())  # the run is stepping: the bar moved again
    os.killpg(p.p.pid, signal.SIGINT)  # a terminal's Ctrl-C reaches every process of the group
    assert p.finish() == 130, p.err()[-2000:]
    assert re.search(rf"\ninterrupted \(Ctrl-C\): .* in {re.escape(str(out))}\n", p.err()) and "Traceback" not in p.err()
    _saved(out)


def test_workers_die_with_their_parent(tmp_path, proc):
    p = proc([*LONG, "--workers", 2, "--out", tmp_path / "run"])
    p.wait_for_progress()
    os.kill(p.p.pid, signal.SIGKILL)  # no handler runs: the workers must go by themselves
    assert p.finish(timeout=30) == -signal.SIGKILL


def test_a_concurrent_run_cannot_take_a_folder_in_use(tmp_path, proc, capsys):
    out = tmp_path / "run"
    p = proc([*LONG, "--out", out])
    p.wait_for_progress()
    rc, _, err = run([*QUICK, "--out", out, "--force"], capsys)
    assert rc == 2 and f"is in use by a running pf-gym (process {p.p.pid})" in err
    p.kill()


DEFERRED = """
import os, signal, sys, time
from pf_gym.bench.run import signals

def write():
    with signals.deferred():
        open(os.path.join(sys.argv[1], "a"), "w").write("a")
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.3)
        open(os.path.join(sys.argv[1], "b"), "w").write("b")
    print("after the block")

if sys.argv[2] == "handled":
    with signals.handle_stops():
        try:
            write()
        except signals.Stopped as e:
            print("stopped", e.signum, signals.exit_status())
else:
    write()
"""


@pytest.mark.parametrize("mode", ["handled", "default"])
def test_a_signal_while_results_are_written_waits_for_the_last_file(mode, tmp_path):
    """Under pf-gym's handlers the held SIGTERM becomes ``Stopped`` after the block; with Python's default it kills after it."""
    r = subprocess.run([sys.executable, "-c", DEFERRED, str(tmp_path), mode], capture_output=True, text=True, timeout=60)
    assert (tmp_path / "a").read_text() == "a" and (tmp_path / "b").read_text() == "b"
    if mode == "handled":
        assert r.returncode == 0 and r.stdout.strip() == f"stopped {int(signal.SIGTERM)} 143", r.stderr
    else:
        assert r.returncode == -signal.SIGTERM and "after the block" not in r.stdout


# --------------------------------------------------------------------------- 10: an interrupted reproduce
def test_an_interrupted_reproduce_reports_claims_not_evaluated(tmp_path, capsys, monkeypatch):
    import pf_gym.bench.run.runner as R

    def ctrl_c(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(R, "run_batch", ctrl_c)
    out = tmp_path / "all"
    rc, stdout, err = run(["reproduce", "all", "--out", out, "--quiet", "--no-figures"], capsys)
    assert rc == 130 and f"the finished episodes and checks are saved in {out}" in err
    claims = json.loads((out / "claims.json").read_text())
    assert [c["id"] for c in claims] == ["1", "2", "3", "4", "5a", "5b", "5c", "6", "D1", "D2", "D3", "D4", "D5", "D6"]
    assert all(c["passed"] is None and c["interrupted"] for c in claims)
    assert "FAIL" not in stdout and stdout.count("not evaluated (interrupted)") >= 14
    assert "FAIL" not in (out / "claims.md").read_text()


def test_sigterm_during_the_design_checks_keeps_those_done(tmp_path, capsys, monkeypatch):
    from pf_gym.bench.paper import checks

    done = checks.check_tracking_convergence

    def d3_then_sigterm(*a, **k):  # a real SIGTERM to this process, delivered while D3 is running
        row = done(*a, **k)
        os.kill(os.getpid(), signal.SIGTERM)
        return row

    monkeypatch.setattr(checks, "check_tracking_convergence", d3_then_sigterm)
    out = tmp_path / "checks"
    rc, stdout, err = run(["reproduce", "checks", "--out", out, "--quiet"], capsys)
    assert rc == 143, err[-2000:]
    claims = json.loads((out / "claims.json").read_text())
    assert [c["id"] for c in claims] == ["D1", "D2", "D3", "D4", "D5", "D6"]
    assert [c["passed"] for c in claims[:2]] == [True, True]  # the checks done before the signal are kept
    assert all(c.get("interrupted") and c["passed"] is None for c in claims[3:])
    assert "FAIL" not in stdout and f"stopped by SIGTERM: the finished episodes and checks are saved in {out}" in err


# --------------------------------------------------------------------------- 9: nothing left to one episode
def test_every_episode_raising_is_an_error_even_with_keep_going(tmp_path, capsys):
    f = tmp_path / "bad_ctrl.py"
    f.write_text(
        "class Raises:\n    def __init__(self, env):\n        pass\n\n    def predict(self, obs, *a, **k):\n        raise RuntimeError('boom')\n"
    )
    rc, _, err = run(
        ["montecarlo", "--starts", "3", "--controller", f"{f}:Raises", "--out", tmp_path / "o", "--quiet", "--keep-going"], capsys
    )
    assert rc == 1 and "every episode raised" in err


def test_a_start_the_env_rejects_fails_before_any_episode(tmp_path, capsys, no_episode, monkeypatch):
    sc = tmp_path / "bad_start.toml"
    sc.write_text(
        'name = "s"\n[[starts]]\nname = "fast-start"\nv = [2000.0, 0.0, 0.0]\n'
        '[[variants]]\nname = "pf"\ncontroller = "pose-following"\n'
    )
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(["bench", "--scenario", sc, "--quiet"], capsys)
    assert rc == 2 and "start 'fast-start'" in err and "'v'" in err and "divergence limit" in err
    assert not list((tmp_path / "runs").iterdir())  # the default folder, made before the check, is not left behind
    rc, _, err = run(["montecarlo", "--starts", "4", "--radius", "5000", "--out", tmp_path / "m", "--quiet"], capsys)
    assert rc == 2 and "start 'random', seed 0" in err and "random_start['radius']" in err and "use a radius <=" in err


def test_a_scenario_file_that_is_not_utf8_is_named(tmp_path, capsys):
    sc = tmp_path / "latin1.toml"
    sc.write_bytes('name = "café"\n'.encode("latin-1"))
    rc, _, err = run(["bench", "--scenario", sc, "--out", tmp_path / "o", "--quiet"], capsys)
    assert rc == 2 and str(sc) in err and "not UTF-8" in err


def _model_copy(tmp_path, name, change):
    import zipfile

    from pf_gym.rl import shipped_model_path

    dst = tmp_path / name
    with zipfile.ZipFile(shipped_model_path()) as zin, zipfile.ZipFile(dst, "w") as zout:
        for n in zin.namelist():
            data = change(n, zin.read(n))
            if data is not None:
                zout.writestr(n, data)
    return dst


def _drop_meta(key):
    def change(n, data):
        if n != "data":
            return data
        d = json.loads(data)
        if key is None:
            d.pop("pf_gym_meta")
        else:
            d["pf_gym_meta"].pop(key)
        return json.dumps(d).encode()

    return change


@pytest.mark.parametrize(
    "kind, change, message",
    [
        ("learned-theta", lambda n, d: b"garbage" * 50 if n == "policy.pth" else d, "cannot load its weights"),
        ("learned-theta", _drop_meta(None), "has no pf_gym metadata"),
        ("learned-theta", _drop_meta("policy_config"), "its pf_gym metadata lacks ['policy_config']"),
        ("learned-theta", _drop_meta("algo"), "its pf_gym metadata lacks ['algo']"),
        ("sb3", lambda n, d: d, "holds a 'learned-theta' model, not a full-action one"),
    ],
    ids=["corrupt weights", "no metadata", "no policy config", "no algorithm", "wrong kind"],
)
def test_a_bad_model_fails_before_any_episode_naming_the_file(kind, change, message, tmp_path, capsys, no_episode):
    pytest.importorskip("stable_baselines3")
    model = _model_copy(tmp_path, "model.zip", change)
    rc, _, err = run([*BENCH, "--controllers", f"{kind}:{model}", "--out", tmp_path / "o"], capsys)
    assert rc == 2 and str(model) in err and message in err, err


# --------------------------------------------------------------------------- 13: permissions
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_result_files_respect_the_umask(umask, mode, tmp_path, capsys):
    old = os.umask(umask)
    try:
        rc, _, _ = run([*QUICK, "--out", tmp_path / "o"], capsys)
    finally:
        os.umask(old)
    files = [p for p in (tmp_path / "o").rglob("*") if p.is_file()]
    assert rc == 0 and len(files) >= 5
    assert {stat.S_IMODE(p.stat().st_mode) for p in files} == {mode}
    assert stat.S_IMODE((tmp_path / "o" / "figures").stat().st_mode) == mode | 0o111 & ~umask


# --------------------------------------------------------------------------- low: limits and names
def test_workers_are_capped_at_the_number_of_episodes(tmp_path, capsys):
    rc, _, err = run([*QUICK, "--workers", "64", "--seeds", "2", "--out", tmp_path / "o", "--no-figures"], capsys)
    assert rc == 0 and "--workers 64: using 2, the number of episodes" in err
    assert json.loads((tmp_path / "o" / "results.json").read_text())["run"]["workers"] == 2


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--seconds", "inf"], "--seconds must be a number in (0, 3600]"),
        (["--seconds", "nan"], "--seconds must be a number in (0, 3600]"),
        (["--reference", "moebius"], "--reference: unknown reference 'moebius'; valid names: ["),
        (["--profile", "warp"], "--profile: unknown profile 'warp'; valid names: ["),
        (["--json", "/nonexistent/dir/speed.json"], "--json: cannot write '/nonexistent/dir/speed.json'"),
    ],
)
def test_speed_refuses_bad_arguments_before_timing_anything(argv, message, capsys):
    def too_long(signum, frame):
        raise TimeoutError("pf-gym speed did not refuse its arguments within 60 s")

    old = signal.signal(signal.SIGALRM, too_long)  # --seconds inf used to time forever: fail, do not hang
    signal.alarm(60)
    try:
        rc, stdout, err = run(["speed", *argv], capsys)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert rc == 2 and message in err and "Pendulum" not in stdout


# --------------------------------------------------------------------------- papercuts
def test_version(capsys):
    import pf_gym

    rc, out, _ = run(["--version"], capsys)
    assert rc == 0 and out.strip() == f"pf-gym {pf_gym.__version__}"


def test_montecarlo_help_prints_one_percent_sign(capsys):
    rc, out, _ = run(["montecarlo", "--help"], capsys)
    assert rc == 0 and "95% Wilson" in " ".join(out.split()) and "%%" not in out


@pytest.mark.parametrize("script", ["train_theta_policy.py", "train_full_action.py"])
def test_training_script_help(script):
    pytest.importorskip("stable_baselines3")
    root = Path(__file__).resolve().parents[2]
    r = subprocess.run(
        [sys.executable, str(root / "experiments" / script), "--help"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and "--timesteps" in r.stdout, r.stderr
    assert "(default: None)" not in r.stdout and "default from the YAML" in r.stdout


def test_readme_says_which_commands_need_the_rl_extra():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    block = readme.split("Other commands", 1)[1].split("```", 2)
    intro, commands = block[0], block[1]
    assert "learned-theta" in intro and "sb3:PATH" in intro and '".[rl]"' in intro
    for line in commands.splitlines()[1:]:
        if line.strip() and line != "pf-gym --version":
            command, _, comment = line.partition("#")
            learned = "learned-theta" in command or "sb3:" in command
            assert comment.strip().startswith("needs [rl]" if learned else "core"), line


def test_first_run_says_it_compiles_before_the_progress_bar(tmp_path, capsys, monkeypatch):
    import pf_gym.algebra.compiled as compiled
    import pf_gym.bench.run.runner as R

    monkeypatch.setattr(R, "kernels_cached", lambda: False)
    monkeypatch.setattr(compiled, "_announced", False)  # said once per process: this test's process may have said it
    argv = [a for a in QUICK if a != "--quiet"]
    rc, _, err = run([*argv, "--out", tmp_path / "o", "--no-figures"], capsys)
    assert rc == 0 and "compiling kernels (first run only)…" in err
    assert err.index("compiling kernels") < err.index("sim-s")


def test_kernels_cached_tells_a_cold_cache(tmp_path, capsys):
    from pf_gym.bench.run.runner import kernels_cached

    assert run([*QUICK, "--out", tmp_path / "o", "--no-figures"], capsys)[0] == 0
    assert kernels_cached()  # this process has just compiled or loaded them
    code = "from pf_gym.bench.run.runner import kernels_cached; print(kernels_cached())"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-cache"), "PF_GYM_CACHE_DIR": str(tmp_path / "empty-cache")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.stdout.strip() == "False", r.stderr


def test_fig2_legends_name_the_window_shading_and_the_dashed_reference():
    from pf_gym.bench.paper.figures import comparison_plot
    from pf_gym.bench.run.runner import run_scenario
    from pf_gym.bench.run.scenario import load_scenario

    sc = load_scenario("tracking-vs-following")
    sc = sc.replace(max_time=0.5, variants=[v for v in sc.variants if v.name in ("tracking", "progressive")])
    fig = comparison_plot(run_scenario(sc, progress=False))
    legends = {a.get_title(): [t.get_text() for t in a.get_legend().get_texts()] if a.get_legend() else [] for a in fig.axes}
    theta_dot = next(v for k, v in legends.items() if k.startswith("θ̇(t)"))
    assert "inside the disturbance window" in theta_dot and "following, progressive" in theta_dot
    assert "disturbance window" in legends["transverse distance against arc length"]
    for title, labels in legends.items():
        if title.startswith("attitude quaternion"):
            assert {"reference", "disturbance window"} <= set(labels), title


def test_fig1a_draws_few_small_body_axis_triads_on_the_approach_only():
    from pf_gym.bench.paper import figures as F
    from pf_gym.bench.run.runner import run_scenario
    from pf_gym.bench.run.scenario import load_scenario

    sc = load_scenario("stability")
    sc = sc.replace(max_time=8.0, variants=[v for v in sc.variants if v.name == "fast"])
    res = run_scenario(sc, progress=False)
    fig = F.motions_plot(res, ["fast"])
    fig.canvas.draw()
    quivers = [c for c in fig.axes[0].collections if type(c).__name__ == "Line3DCollection"]
    assert len(quivers) == 3 * len(res.rows)  # x, y, z per motion
    shafts = [sum(np.ptp(np.asarray(seg), axis=0).max() > 0 for seg in q.get_segments()) for q in quivers]  # heads are empty
    assert set(shafts) == {F.TRIADS} and F.TRIADS <= 4 and F.TRIAD_LENGTH <= 0.2
    for r in res.rows:
        tr = res.trajectories[r["index"]]
        t_conv = r["time_converged"]
        assert t_conv is not None and tr["t"][F.triad_times(tr["t"], t_conv)].max() <= F.TRIAD_SPAN * t_conv


def test_a_closed_output_pipe_ends_the_command_quietly_with_status_141():
    # `pf-gym suite --list | head -0`: the reader is gone before the first line is written
    p = subprocess.Popen([sys.executable, "-m", "pf_gym", "suite", "--list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipeError" not in err and "Exception ignored" not in err, err


def test_a_full_disk_is_one_line_naming_the_file_not_a_traceback(tmp_path, capsys, monkeypatch):
    import errno
    import types

    from pf_gym.bench.run import files as io

    def full(src, dst):  # the disk fills up at the moment a result file is put in place
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(io, "os", types.SimpleNamespace(**{**vars(os), "replace": full}))  # io's writes only
    out = tmp_path / "run"
    rc = main([*QUICK, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1, err
    line = next(x for x in err.splitlines() if "cannot write" in x)
    assert f"cannot write {out}" in line and os.strerror(errno.ENOSPC) in line and "Traceback" not in err
    assert not list(tmp_path.rglob("*.tmp"))  # no temporary file left behind
