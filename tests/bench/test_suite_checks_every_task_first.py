"""``pf-gym suite`` finds a bad setting in a later task before the first task runs."""

from pathlib import Path

import pytest

from pf_gym import cli
from pf_gym.bench.suite import catalog

TASKS = Path(catalog.__file__).parent / "tasks"


def _bad_task(tmp_path, old: str, new: str) -> Path:
    text = (TASKS / "gravity-climb.toml").read_text()
    assert old in text
    path = tmp_path / "bad-climb.toml"
    path.write_text(text.replace('name = "gravity-climb"', 'name = "bad-climb"').replace(old, new))
    return path


@pytest.mark.parametrize(
    "old, new, message",
    [
        # a start 4.6 m from the path, outside the task's 0.3 m tube
        ("random_start = { radius = 0.05, max_angle = 0.1, theta = [0.0, 0.0] }", "p = [0.0, 0.0, 5.0]", "tube_radius"),
        # a random start wider than the tube
        ("radius = 0.05, max_angle", "radius = 2.0, max_angle", "radius"),
    ],
)
def test_a_bad_start_in_a_later_task_stops_the_suite_before_any_episode(tmp_path, capsys, old, new, message):
    bad = _bad_task(tmp_path, old, new)
    out = tmp_path / "out"
    argv = ["suite", "--tasks", f"paper-sine,{bad}", "--seeds", "1", "--max-time", "0.01", "--out", str(out), "--quiet"]
    assert cli.main(argv + ["--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "task 'bad-climb'" in err and message in err, err
    assert not (out / "paper-sine").exists()  # the first task never ran


def test_a_bad_parameter_for_a_later_task_stops_the_suite_first(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["suite", "--tasks", "paper-sine,gravity-climb", "--param", "gravity-climb:pose-following.profile=nonsense"]
    argv += ["--seeds", "1", "--max-time", "0.01", "--out", str(out), "--quiet", "--no-figures"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "task 'gravity-climb'" in err and "nonsense" in err
    assert not (out / "paper-sine").exists()
