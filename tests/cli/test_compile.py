"""``pf-gym compile``: its parts together run every unit of work exactly once, balanced by cost; bad arguments exit 2
naming the option; with the kernels already cached it compiles nothing and says so in one line.

The real compilation from an empty cache runs at the start of every cold test session (``tests/conftest.py``), so it
is not repeated here."""

from __future__ import annotations

import pytest

import pf_gym.bench.run.runner as R
from pf_gym.cli import main


def _fake_units(calls):
    costs = {"a": 17.0, "b": 20.0, "c": 5.0, "d": 5.0, "e": 1.0}
    return [(k, c, (lambda progress, k=k: calls.append(k))) for k, c in costs.items()], costs


@pytest.mark.parametrize("parts", [1, 2, 3, 4, 7])
def test_the_parts_run_every_unit_exactly_once_and_balance_their_cost(monkeypatch, parts):
    calls: list = []
    units, costs = _fake_units(calls)
    monkeypatch.setattr(R, "_compile_units", lambda: units)
    done = [R.compile_kernels(k, parts) for k in range(parts)]
    assert sorted(calls) == sorted(costs) and sorted(sum(done, [])) == sorted(costs)
    loads = [sum(costs[u] for u in d) for d in done]
    # greedy largest-first: no part exceeds another by more than the largest unit it could have been given instead
    assert max(loads) - min(loads) <= max(costs.values())
    if parts == 2:
        assert sorted(loads) == [23.0, 25.0]  # {b, e, ...}: 20 + 5 and 17 + 5 + 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["compile", "--jobs", "0"], "--jobs: expected a positive integer"),
        (["compile", "--part", "2/2"], "--part: expected 0 <= K < N"),
        (["compile", "--part", "x"], "--part: expected K/N"),
    ],
)
def test_bad_arguments_exit_2_naming_the_option(argv, message, capsys):
    assert main(argv) == 2 and message in capsys.readouterr().err


def test_a_warm_cache_compiles_nothing(capsys):
    from pf_gym.algebra.compiled import announce_compiling  # noqa: F401 - the message a compile would print

    assert main(["compile", "--jobs", "1"]) == 0  # this session's kernels are cached (conftest): loaded, not compiled
    out, err = capsys.readouterr()
    assert "kernels ready in" in out and "compiling kernels" not in err
